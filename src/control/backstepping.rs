//! Standard backstepping on the raw measurements: the paper's comparison.
//! No observers, no fault or disturbance estimate, no auxiliary system.
//!
//!     x1 = y,  x2 = w (or R(y)^-1 times the differentiated y without a gyro)
//!     e1 = wrap(x1 - x1_d)
//!     alpha = R(x1)^-1 ( -Ke1 e1 + x1_d' )
//!     e2 = x2 - alpha
//!     u  = G^-1 ( -Ke2 e2 - R^T e1 + alpha' )      G = (V/V_trim)^2 N, not adapted
//!
//! alpha' comes from the same second-order differentiator as the rates.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use super::angles::{euler_kinematics, euler_kinematics_inverse, wrap_vector};
use super::command_filter::Differentiator;
use super::composite::saturate;
use super::config::BacksteppingConfig;
use super::effectiveness::{airspeed_scale, nominal_matrix};
use super::state_observer::axes;
use super::{Estimates, StepInput, StepOutput};

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct BacksteppingState {
    pub attitude: Differentiator,
    pub reference: Differentiator,
    pub alpha: Differentiator,
}

impl BacksteppingState {
    pub fn advance(&mut self, cfg: &BacksteppingConfig, input: &StepInput) -> StepOutput {
        let dt = input.dt;
        let bw = cfg.derivative_filter_bandwidth;
        let x1 = input.attitude;
        let euler_rates = self.attitude.update(&x1, bw, dt, true);
        let r_inv = euler_kinematics_inverse(x1[0], x1[1]);
        let x2 = input.gyro.unwrap_or_else(|| r_inv * euler_rates);
        let ref_rate = match input.reference_rates {
            Some(rates) => {
                self.reference.set(&input.reference, &rates);
                rates
            }
            None => self.reference.update(&input.reference, bw, dt, true),
        };
        let tracking_error = wrap_vector(x1 - input.reference);
        let alpha = r_inv * (-axes(&cfg.ke1).component_mul(&tracking_error) + ref_rate);
        let alpha_dot = self.alpha.update(&alpha, bw, dt, false);
        let e2 = x2 - alpha;
        let g =
            nominal_matrix(&cfg.effectiveness) * airspeed_scale(input.airspeed, cfg.trim_airspeed);
        let v = -axes(&cfg.ke2).component_mul(&e2)
            - euler_kinematics(x1[0], x1[1]).transpose() * tracking_error
            + alpha_dot;
        let u = g
            .try_inverse()
            .map_or(Vector3::repeat(f64::NAN), |inv| inv * v);
        let (command, saturated) = saturate(&cfg.surfaces, &u);
        StepOutput {
            command,
            unsaturated: u,
            saturated,
            estimates: Estimates {
                attitude: x1,
                rates: x2,
                sensor_fault: Vector3::zeros(),
                kinematic_disturbance: Vector3::zeros(),
                dynamic_disturbance: Vector3::zeros(),
                zeta1: Vector3::zeros(),
                zeta2: Vector3::zeros(),
                effectiveness: g,
            },
            fault_observable: false,
            tracking_error,
        }
    }
}
