//! A PX4-like cascade (fw_att_control + fw_rate_control): attitude P loop,
//! turn coordination, Euler-rate to body-rate conversion, rate clamps, and a
//! rate PI + feed-forward loop with airspeed scaling, in normalised surface
//! units [-1, 1] mapped onto the surface limits.
//!
//!     phi_dot_sp   = wrap(phi_d - phi) / FW_R_TC
//!     theta_dot_sp = (theta_d - theta) / FW_P_TC
//!     psi_dot_sp   = tan(phi) cos(theta) g / V  (+ wrap(psi_d - psi) / T_yaw if T_yaw > 0,
//!                    psi_d of the session's yaw mode, yaw_reference.rs)
//!     p_sp = phi_dot - sin(theta) psi_dot
//!     q_sp = cos(phi) theta_dot + cos(theta) sin(phi) psi_dot
//!     r_sp = -sin(phi) theta_dot + cos(phi) cos(theta) psi_dot     each clamped to max_rates
//!     s    = V_trim / V
//!     n    = (P e + I) s^2 + FF s omega_sp,   e = omega_sp - omega,  clipped to [-1, 1]
//!     I'   = I_gain e  (|I| <= IMAX; frozen while n is saturated in the direction of e)
//!     surface = sign * n * (max if sign * n >= 0 else -min)
//!
//! Reference rates are not used (PX4's attitude loop has none).

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::angles::{euler_kinematics_inverse, wrap_angle};
use crate::command_filter::Differentiator;
use crate::config::{CascadeConfig, RateLoopAxis};
use crate::controller::Law;
use crate::step::{Estimates, StepInput, StepOutput};
use crate::yaw_reference::{YawReference, coordinated_turn_rate};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CascadeState {
    attitude: Differentiator,
    yaw: YawReference,
    integrator: Vector3<f64>,
    /// The previous normalised output (before clipping), for anti-windup.
    last_output: Vector3<f64>,
}

impl Default for CascadeState {
    fn default() -> Self {
        Self {
            attitude: Differentiator::default(),
            yaw: YawReference::default(),
            integrator: Vector3::zeros(),
            last_output: Vector3::zeros(),
        }
    }
}

impl Law for CascadeState {
    type Config = CascadeConfig;

    fn initial(_: &CascadeConfig) -> Self {
        Self::default()
    }

    fn advance(&mut self, cfg: &CascadeConfig, input: &StepInput) -> StepOutput {
        let dt = input.dt;
        let y = input.attitude;
        let (phi, theta) = (y[0], y[1]);
        let euler_rates = self
            .attitude
            .update(&y, cfg.derivative_filter_bandwidth, dt, true);
        let omega = input
            .gyro
            .unwrap_or_else(|| euler_kinematics_inverse(phi, theta) * euler_rates);
        let v = input.airspeed.unwrap_or(cfg.trim_airspeed);

        let (reference, _) = self.yaw.apply(cfg.yaw_mode, input, cfg.trim_airspeed);
        let phi_dot = wrap_angle(reference[0] - phi) / cfg.roll_time_constant;
        let theta_dot = wrap_angle(reference[1] - theta) / cfg.pitch_time_constant;
        // PX4's turn coordination, from the measured bank.
        let mut psi_dot = coordinated_turn_rate(phi, v) * theta.cos();
        if cfg.yaw_time_constant > 0.0 {
            psi_dot += wrap_angle(reference[2] - y[2]) / cfg.yaw_time_constant;
        }
        let (sp, cp) = phi.sin_cos();
        let (st, ct) = theta.sin_cos();
        let max_rates = cfg.max_rates.vector();
        let sp_raw = Vector3::new(
            phi_dot - st * psi_dot,
            cp * theta_dot + ct * sp * psi_dot,
            -sp * theta_dot + cp * ct * psi_dot,
        );
        let omega_sp = Vector3::from_fn(|i, _| sp_raw[i].clamp(-max_rates[i], max_rates[i]));

        let scaler = cfg.trim_airspeed / v;
        let loops: [&RateLoopAxis; 3] = [&cfg.roll, &cfg.pitch, &cfg.yaw];
        let signs = cfg.control_signs.vector();
        let limits = [
            cfg.surfaces.aileron,
            cfg.surfaces.elevator,
            cfg.surfaces.rudder,
        ];
        let mut command = Vector3::zeros();
        let mut unsaturated = Vector3::zeros();
        let mut saturated = [false; 3];
        for i in 0..3 {
            let gains = loops[i];
            let e = omega_sp[i] - omega[i];
            // Anti-windup: no integration further into a saturated output.
            let last = self.last_output[i];
            let pushing_out = (last >= 1.0 && e > 0.0) || (last <= -1.0 && e < 0.0);
            if !pushing_out {
                self.integrator[i] =
                    (self.integrator[i] + gains.i * e * dt).clamp(-gains.imax, gains.imax);
            }
            let n = (gains.p * e + self.integrator[i]) * scaler * scaler
                + gains.ff * scaler * omega_sp[i];
            self.last_output[i] = n;
            let to_surface = |n: f64| {
                let d = signs[i] * n;
                if d >= 0.0 {
                    d * limits[i].max
                } else {
                    -d * limits[i].min
                }
            };
            unsaturated[i] = to_surface(n);
            command[i] = to_surface(n.clamp(-1.0, 1.0));
            saturated[i] = n.abs() > 1.0;
        }
        StepOutput {
            command,
            unsaturated,
            saturated,
            estimates: Estimates::measured(y, omega, nalgebra::Matrix3::zeros()),
            fault_observable: false,
            tracking_error: Vector3::from_fn(|i, _| wrap_angle(y[i] - reference[i])),
            reference,
        }
    }
}
