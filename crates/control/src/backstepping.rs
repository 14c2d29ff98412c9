//! Standard backstepping on the raw measurements: the paper's comparison.
//! No observers, no fault or disturbance estimate, no auxiliary system.
//!
//!     x1 = y,  x2 = w (or R(y)^-1 times the differentiated y without a gyro)
//!     x1_d  = the reference of the session's yaw mode (yaw_reference.rs)
//!     e1 = wrap(x1 - x1_d)
//!     alpha = R(x1)^-1 ( -Ke1 e1 + x1_d' )
//!     e2 = x2 - alpha
//!     u  = G^-1 ( -Ke2 e2 - R^T e1 + alpha' )      G = (V/V_trim)^2 N, not adapted
//!
//! alpha' comes from the same second-order differentiator as the rates.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::angles::{euler_kinematics_and_inverse, wrap_vector};
use crate::command_filter::Differentiator;
use crate::config::BacksteppingConfig;
use crate::controller::{Law, saved_whole};
use crate::model::airspeed_scale;
use crate::saturation::saturate;
use crate::step::{Estimates, StepInput, StepOutput};
use crate::yaw_reference::YawReference;

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct BacksteppingState {
    attitude: Differentiator,
    reference: Differentiator,
    alpha: Differentiator,
    yaw: YawReference,
}

impl Law for BacksteppingState {
    type Config = BacksteppingConfig;
    saved_whole!();

    fn initial(_: &BacksteppingConfig) -> Self {
        Self::default()
    }

    fn advance(&mut self, cfg: &BacksteppingConfig, input: &StepInput) -> StepOutput {
        let dt = input.dt;
        let bw = cfg.derivative_filter_bandwidth;
        let x1 = input.attitude;
        let euler_rates = self.attitude.update(&x1, bw, dt, true);
        let (r, r_inv) = euler_kinematics_and_inverse(x1[0], x1[1]);
        let x2 = input.gyro.unwrap_or_else(|| r_inv * euler_rates);
        let (reference, reference_rates) = self.yaw.apply(cfg.yaw_mode, input, cfg.trim_airspeed);
        let ref_rate = self.reference.rates_of(&reference, reference_rates, bw, dt);
        let tracking_error = wrap_vector(x1 - reference);
        let alpha = r_inv * (-cfg.ke1.vector().component_mul(&tracking_error) + ref_rate);
        let alpha_dot = self.alpha.update(&alpha, bw, dt, false);
        let e2 = x2 - alpha;
        let g = cfg.effectiveness.matrix() * airspeed_scale(input.airspeed, cfg.trim_airspeed);
        let v = -cfg.ke2.vector().component_mul(&e2) - r.transpose() * tracking_error + alpha_dot;
        let u = g
            .try_inverse()
            .map_or(Vector3::repeat(f64::NAN), |inv| inv * v);
        let (command, saturated) = saturate(&cfg.surfaces, &u);
        StepOutput {
            command,
            unsaturated: u,
            saturated,
            estimates: Estimates::measured(x1, x2, g),
            fault_observable: false,
            tracking_error,
            reference,
        }
    }
}
