//! What a controller is given and what it answers at each step.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

/// What a controller is given at each step. Angles in rad, rates in rad/s.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepInput {
    /// Time since the previous step, s (varies from step to step).
    pub dt: f64,
    /// Attitude measurement y = sat_Y(x1 + s): possibly faulty and clipped.
    pub attitude: Vector3<f64>,
    /// Rate-gyro body rates (p, q, r), if the vehicle has them.
    pub gyro: Option<Vector3<f64>>,
    /// True airspeed, m/s, if known (scales the control effectiveness).
    pub airspeed: Option<f64>,
    /// Reference attitude x1_d.
    pub reference: Vector3<f64>,
    /// Reference Euler-angle rates x1_d'; differentiated by a filter when absent.
    pub reference_rates: Option<Vector3<f64>>,
}

/// Everything a controller estimates. Baselines fill what they have
/// (measurement as attitude, measured or differentiated rates) and zeros elsewhere.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Estimates {
    pub attitude: Vector3<f64>,
    pub rates: Vector3<f64>,
    pub sensor_fault: Vector3<f64>,
    /// d1_hat, rad/s (lumped residual of the kinematic channel).
    pub kinematic_disturbance: Vector3<f64>,
    /// d2_hat, rad/s^2 (lumped residual of the dynamic channel).
    pub dynamic_disturbance: Vector3<f64>,
    pub zeta1: Vector3<f64>,
    pub zeta2: Vector3<f64>,
    /// G_hat, rows p q r, columns aileron elevator rudder.
    pub effectiveness: Matrix3<f64>,
}

impl Estimates {
    /// What a controller without observers reports: its attitude and rate
    /// sources, its effectiveness model, zeros for what it does not estimate.
    pub(crate) fn measured(
        attitude: Vector3<f64>,
        rates: Vector3<f64>,
        effectiveness: Matrix3<f64>,
    ) -> Self {
        Self {
            attitude,
            rates,
            sensor_fault: Vector3::zeros(),
            kinematic_disturbance: Vector3::zeros(),
            dynamic_disturbance: Vector3::zeros(),
            zeta1: Vector3::zeros(),
            zeta2: Vector3::zeros(),
            effectiveness,
        }
    }

    fn is_finite(&self) -> bool {
        [
            self.attitude,
            self.rates,
            self.sensor_fault,
            self.kinematic_disturbance,
            self.dynamic_disturbance,
            self.zeta1,
            self.zeta2,
        ]
        .iter()
        .all(|v| v.iter().all(|x| x.is_finite()))
            && self.effectiveness.iter().all(|v| v.is_finite())
    }
}

/// What a controller answers at each step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepOutput {
    /// sat(u): the command to apply (aileron, elevator, rudder), rad.
    pub command: Vector3<f64>,
    /// u before saturation, rad.
    pub unsaturated: Vector3<f64>,
    /// Per surface: true when the command was clipped.
    pub saturated: [bool; 3],
    pub estimates: Estimates,
    /// Whether the sensor-fault estimate is observable for this session
    /// (needs a rate gyro; see docs/controller.md).
    pub fault_observable: bool,
    /// wrap(attitude estimate - reference), rad.
    pub tracking_error: Vector3<f64>,
    /// The reference tracked, rad: the given one, with the turn of the
    /// commanded bank added to yaw in `coordinated` yaw mode.
    pub reference: Vector3<f64>,
}

impl StepOutput {
    /// Every number finite: the condition for committing a step.
    pub(crate) fn is_finite(&self) -> bool {
        self.command
            .iter()
            .chain(self.unsaturated.iter())
            .chain(self.tracking_error.iter())
            .chain(self.reference.iter())
            .all(|v| v.is_finite())
            && self.estimates.is_finite()
    }
}
