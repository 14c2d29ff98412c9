//! The paper's composite controller: RBFNN state observer, gyro-referenced
//! fault observer, disturbance observers, auxiliary anti-windup system,
//! command-filtered backstepping and an adaptive full-matrix G_hat.
//!
//! Each step first propagates every estimate over the past `dt` with the
//! command that acted over it (sat(u) of the previous step, zero-order hold),
//! then computes the new command (certainty equivalence):
//!
//!     e1     = wrap(x1_hat - x1_d) - zeta1
//!     alpha0 = g1^-1 [ -Ke1 e1 - A1 W1^T phi - d1_hat - C1 ytil + x1_d' - tau1 zeta1 ]
//!     theta_a alpha' + alpha = alpha0
//!     e2     = x2_hat - alpha - zeta2
//!     u      = G_hat^-1 [ -Ke2 e2 - g1^T e1 - A2 W2^T phi - d2_hat - C2 ytil
//!                         - L (w - x2_hat) + alpha' - tau2 zeta2 ]
//!
//! which gives `e1' = -Ke1 e1 + g1 e2 + g1 (alpha - alpha0)` and
//! `e2' = -Ke2 e2 - g1^T e1` on the observer model, with the saturation
//! excess carried by zeta (see auxiliary.rs).

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use super::angles::{euler_kinematics, euler_kinematics_inverse, wrap_angle, wrap_vector};
use super::auxiliary::Auxiliary;
use super::command_filter::{Differentiator, FirstOrderFilter};
use super::config::{
    CompositeConfig, KinematicsConfig, KinematicsMode, SensorRange, SurfaceLimits,
};
use super::disturbance_observer::DisturbanceObserver;
use super::effectiveness::{Effectiveness, airspeed_scale};
use super::fault_observer::FaultObserver;
use super::rbf::{Adaptation, RbfNetworks};
use super::state_observer::{ObserverDrive, StateObserver, axes};
use super::{Estimates, StepInput, StepOutput};

/// g1 and its inverse at the attitude estimate.
pub fn kinematics(cfg: &KinematicsConfig, x1: &Vector3<f64>) -> (Matrix3<f64>, Matrix3<f64>) {
    match cfg.mode {
        KinematicsMode::Euler => (
            euler_kinematics(x1[0], x1[1]),
            euler_kinematics_inverse(x1[0], x1[1]),
        ),
        KinematicsMode::Constant => {
            let b = axes(&cfg.b1);
            (
                Matrix3::from_diagonal(&b),
                Matrix3::from_diagonal(&b.map(|v| 1.0 / v)),
            )
        }
    }
}

/// Clips u to the surface limits; returns (sat(u), clipped flags).
pub fn saturate(limits: &SurfaceLimits, u: &Vector3<f64>) -> (Vector3<f64>, [bool; 3]) {
    let r = [limits.aileron, limits.elevator, limits.rudder];
    let sat = Vector3::from_fn(|i, _| u[i].clamp(r[i].min, r[i].max));
    (sat, [sat[0] != u[0], sat[1] != u[1], sat[2] != u[2]])
}

/// Per channel: true while the measurement is inside the sensor range (a
/// clipped sensor reports its bound exactly).
pub fn in_range(range: &SensorRange, y: &Vector3<f64>) -> [bool; 3] {
    let check = |r: Option<super::config::Range>, v: f64| r.is_none_or(|r| v > r.min && v < r.max);
    [
        check(range.roll, y[0]),
        check(range.pitch, y[1]),
        check(range.yaw, y[2]),
    ]
}

/// The injection error `ytil = y - s_hat - x1_hat` (yaw wrapped). A clipped
/// channel says only that the true value is beyond its bound: it corrects
/// the estimate one-sidedly, when the estimate is on the wrong side of the
/// bound, and not at all otherwise (the estimate is then predicted only).
///
/// With a gyro the prediction is accurate while clipped and the frozen fault
/// estimate would bias the bound, so a clipped channel is gated off entirely
/// (`one_sided = false`); without one, prediction alone drifts and the
/// one-sided bound is all there is.
pub fn innovation(
    range: &SensorRange,
    y: &Vector3<f64>,
    s_hat: &Vector3<f64>,
    x1_hat: &Vector3<f64>,
    one_sided: bool,
) -> Vector3<f64> {
    let ranges = [range.roll, range.pitch, range.yaw];
    Vector3::from_fn(|i, _| {
        let e = wrap_angle(y[i] - s_hat[i] - x1_hat[i]);
        match ranges[i] {
            Some(r) if y[i] >= r.max => {
                if one_sided {
                    e.max(0.0)
                } else {
                    0.0
                }
            }
            Some(r) if y[i] <= r.min => {
                if one_sided {
                    e.min(0.0)
                } else {
                    0.0
                }
            }
            _ => e,
        }
    })
}

/// Everything the composite controller remembers between steps.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CompositeState {
    pub initialised: bool,
    pub observer: StateObserver,
    pub networks: RbfNetworks,
    pub fault: FaultObserver,
    pub kinematic_do: DisturbanceObserver,
    pub dynamic_do: DisturbanceObserver,
    pub auxiliary: Auxiliary,
    pub alpha: FirstOrderFilter,
    pub reference: Differentiator,
    pub effectiveness: Effectiveness,
    /// The previous step's command, its saturated value, e2 and NN outputs
    /// (A-weighted): what acted over the interval now being propagated.
    pub u: Vector3<f64>,
    pub sat_u: Vector3<f64>,
    pub e2: Vector3<f64>,
    pub nn1: Vector3<f64>,
    pub nn2: Vector3<f64>,
}

impl CompositeState {
    pub fn new(cfg: &CompositeConfig) -> Self {
        Self {
            initialised: false,
            observer: StateObserver::default(),
            networks: RbfNetworks::default(),
            fault: FaultObserver::default(),
            kinematic_do: DisturbanceObserver::default(),
            dynamic_do: DisturbanceObserver::default(),
            auxiliary: Auxiliary::default(),
            alpha: FirstOrderFilter::default(),
            reference: Differentiator::default(),
            effectiveness: Effectiveness::new(&cfg.effectiveness),
            u: Vector3::zeros(),
            sat_u: Vector3::zeros(),
            e2: Vector3::zeros(),
            nn1: Vector3::zeros(),
            nn2: Vector3::zeros(),
        }
    }

    /// Advances the state by one step and returns the output. The caller
    /// validates the input and commits the state only if the output is finite.
    pub fn advance(&mut self, cfg: &CompositeConfig, input: &StepInput) -> StepOutput {
        let dt = input.dt;
        let y = input.attitude;
        let gyro = input.gyro.as_ref();
        let scale = airspeed_scale(input.airspeed, cfg.effectiveness.trim_airspeed);
        let gate = in_range(&cfg.sensor_range, &y);

        if !self.initialised {
            self.observer.x1_hat = wrap_vector(y);
            self.observer.x2_hat = input.gyro.unwrap_or_else(Vector3::zeros);
            self.initialised = true;
        }

        // Without a gyro the observer is the only rate source and needs its
        // own, faster injection gains (see `StateObserverConfig::c1_no_gyro`).
        let observer_cfg = cfg.observer.effective(gyro.is_some());

        // Propagate every estimate over the past interval.
        let fault_observable = self.fault.update(&cfg.fault, &y, gyro, &gate, dt);
        let s_hat = self.fault.estimate;
        let x1_prev = self.observer.x1_hat;
        let x2_prev = self.observer.x2_hat;
        let ytil = innovation(&cfg.sensor_range, &y, &s_hat, &x1_prev, gyro.is_none());
        let (g1_prev, _) = kinematics(&cfg.kinematics, &x1_prev);
        let g_prev = self.effectiveness.current(scale);
        let control = g_prev * self.sat_u;
        let d1_prev = self.kinematic_do.estimate;
        let d2_prev = self.dynamic_do.estimate;
        let drive = ObserverDrive {
            g1: &g1_prev,
            nn1: &self.nn1,
            nn2: &self.nn2,
            d1_hat: &d1_prev,
            d2_hat: &d2_prev,
            control: &control,
            ytil: &ytil,
            gyro,
        };
        self.observer.update(&observer_cfg, &drive, dt);
        let x1_hat = self.observer.x1_hat;
        let x2_hat = self.observer.x2_hat;

        if cfg.disturbance.kinematic_enabled {
            // The measured attitude where the sensor is in range, the estimate where it clips.
            let x1_meas = Vector3::from_fn(|i, _| {
                if gate[i] {
                    wrap_angle(y[i] - s_hat[i])
                } else {
                    x1_hat[i]
                }
            });
            let m1 = g1_prev * x2_prev + self.nn1;
            self.kinematic_do
                .update(&axes(&cfg.disturbance.k1), &x1_meas, &m1, dt, true);
        }
        let m2 = control + self.nn2;
        // Without a gyro the observer and this NDO form s^3 + C1 s^2 + C2 s + K2 C2
        // per axis, stable only if K2 < C1 (Routh): the gain is capped at C1 / 2 then.
        let k2 = axes(&cfg.disturbance.k2);
        let k2 = if gyro.is_some() {
            k2
        } else {
            k2.zip_map(&axes(&observer_cfg.c1), |k, c| k.min(0.5 * c))
        };
        self.dynamic_do.update(&k2, &x2_hat, &m2, dt, false);

        self.effectiveness
            .adapt(&cfg.effectiveness, &self.e2, &self.sat_u, scale, dt);
        self.auxiliary
            .update(&cfg.auxiliary, &g1_prev, &g_prev, &self.u, &self.sat_u, dt);

        // The NN terms at the new estimates, adapted on this step's errors.
        let rate_err = gyro.map_or(ytil, |w| w - x2_prev);
        let a1 = axes(&cfg.observer.a1);
        let a2 = axes(&cfg.observer.a2);
        let adaptation = Adaptation {
            err1: &ytil,
            err2: &rate_err,
            use1: a1 != Vector3::zeros(),
            use2: a2 != Vector3::zeros(),
        };
        let (w1_phi, w2_phi) =
            self.networks
                .adapt_and_evaluate(&cfg.rbf, &x1_hat, &x2_hat, &adaptation, dt);
        let nn1 = a1.component_mul(&w1_phi);
        let nn2 = a2.component_mul(&w2_phi);

        // Reference rates: given, or from the differentiator.
        let reference = input.reference;
        let ref_rate = match input.reference_rates {
            Some(rates) => {
                self.reference.set(&reference, &rates);
                rates
            }
            None => self.reference.update(
                &reference,
                cfg.tracking.reference_filter_bandwidth,
                dt,
                true,
            ),
        };

        // Command-filtered backstepping.
        let zeta1 = self.auxiliary.zeta1;
        let zeta2 = self.auxiliary.zeta2;
        let d1_hat = self.kinematic_do.estimate;
        let d2_hat = self.dynamic_do.estimate;
        let c1 = axes(&observer_cfg.c1);
        let c2 = axes(&observer_cfg.c2);
        let tracking_error = wrap_vector(x1_hat - reference);
        let e1 = tracking_error - zeta1;
        let (g1, g1_inv) = kinematics(&cfg.kinematics, &x1_hat);
        let alpha0 = g1_inv
            * (-axes(&cfg.tracking.ke1).component_mul(&e1)
                - nn1
                - d1_hat
                - c1.component_mul(&ytil)
                + ref_rate
                - axes(&cfg.auxiliary.tau1).component_mul(&zeta1));
        let (alpha, alpha_dot) = self
            .alpha
            .update(&alpha0, cfg.tracking.filter_time_constant, dt);
        let e2 = x2_hat - alpha - zeta2;
        let gyro_term = gyro.map_or(Vector3::zeros(), |w| {
            axes(&cfg.observer.gyro_gain).component_mul(&(w - x2_hat))
        });
        let v = -axes(&cfg.tracking.ke2).component_mul(&e2)
            - g1.transpose() * e1
            - nn2
            - d2_hat
            - c2.component_mul(&ytil)
            - gyro_term
            + alpha_dot
            - axes(&cfg.auxiliary.tau2).component_mul(&zeta2);
        let g_hat = self.effectiveness.current(scale);
        // Projection keeps G_hat invertible; a NaN here is caught by the caller's finiteness check.
        let u = g_hat
            .try_inverse()
            .map_or(Vector3::repeat(f64::NAN), |inv| inv * v);
        let (sat_u, saturated) = saturate(&cfg.surfaces, &u);

        self.u = u;
        self.sat_u = sat_u;
        self.e2 = e2;
        self.nn1 = nn1;
        self.nn2 = nn2;

        StepOutput {
            command: sat_u,
            unsaturated: u,
            saturated,
            estimates: Estimates {
                attitude: x1_hat,
                rates: x2_hat,
                sensor_fault: s_hat,
                // The lumped residuals: NN term plus observer (they cannot be told apart).
                kinematic_disturbance: d1_hat + nn1,
                dynamic_disturbance: d2_hat + nn2,
                zeta1,
                zeta2,
                effectiveness: g_hat,
            },
            fault_observable,
            tracking_error,
        }
    }
}
