//! Incremental nonlinear dynamic inversion (INDI) on the gyro's angular
//! acceleration (Sieberling, Chu and Mulder 2010; Smeur, Chu and de Croon
//! 2016; Grondman et al. 2018 on fixed wings). Around the last applied
//! command, `omega' = omega'_0 + G (u - u_0)`: everything but G (the
//! airframe's damping, stiffness, the gusts) is inside the measured
//! `omega'_0`, so only G needs a model.
//!
//!     omega_f, omega'_f = LP(gyro)          second-order low-pass (low_pass.rs)
//!     u_f               = LP(sat(u_prev))   the same filter: synchronisation
//!     x_r               = reference - h_x   (PCH-hedged; yaw of the session's yaw mode)
//!     omega_c = R(y)^-1 ( x_r' - Ka wrap(y - x_r) ) - h_w
//!     nu      = Kr (omega_c - gyro)
//!     u       = u_f + G^-1 (nu - omega'_f)            G = (V/V_trim)^2 N
//!
//! Pseudo-control hedging (Johnson and Calise): the acceleration asked for
//! but not delivered, `a_h = G (u - sat(u))`, moves the references by what
//! the vehicle could not do, leaking at the loops' own bandwidths so that
//! they return once the surfaces are free:
//!
//!     h_w' = a_h - Kr h_w        h_x' = R(y) h_w - Ka h_x
//!
//! The increment itself cannot wind up: it starts from the filtered
//! *applied* command. The hedges are reported as zeta1 (h_x) and zeta2 (h_w).

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::angles::{euler_kinematics_and_inverse, wrap_vector};
use crate::command_filter::Differentiator;
use crate::config::IndiConfig;
use crate::controller::{Law, saved_whole};
use crate::low_pass::LowPass;
use crate::model::airspeed_scale;
use crate::saturation::saturate;
use crate::step::{Estimates, StepInput, StepOutput};
use crate::yaw_reference::YawReference;

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct IndiState {
    gyro: LowPass,
    command: LowPass,
    reference: Differentiator,
    yaw: YawReference,
    /// sat(u) of the previous step: what acted on the vehicle since.
    applied: Vector3<f64>,
    /// PCH hedges of the attitude (rad) and rate (rad/s) references.
    hedge_attitude: Vector3<f64>,
    hedge_rate: Vector3<f64>,
}

/// `x' = a - k x` over `dt` with `a` held (exact), per axis.
fn leak(x: &Vector3<f64>, a: &Vector3<f64>, k: &Vector3<f64>, dt: f64) -> Vector3<f64> {
    Vector3::from_fn(|i, _| {
        let decay = (-k[i] * dt).exp();
        x[i] * decay + a[i] * (1.0 - decay) / k[i]
    })
}

impl Law for IndiState {
    type Config = IndiConfig;
    saved_whole!();

    fn initial(_: &IndiConfig) -> Self {
        Self::default()
    }

    fn advance(&mut self, cfg: &IndiConfig, input: &StepInput) -> StepOutput {
        let dt = input.dt;
        let y = input.attitude;
        // `validate_input` refuses a step without gyro rates; a NaN here
        // would only make the step fail its finiteness check.
        let gyro = input.gyro.unwrap_or(Vector3::repeat(f64::NAN));
        let w = cfg.filter.bandwidth.vector();
        let zeta = cfg.filter.damping;
        let (omega_f, omega_dot_f) = self.gyro.update(&gyro, &w, zeta, dt);
        let (u_f, _) = self.command.update(&self.applied, &w, zeta, dt);

        let (reference, reference_rates) = self.yaw.apply(cfg.yaw_mode, input, cfg.trim_airspeed);
        let ref_rate = self.reference.rates_of(
            &reference,
            reference_rates,
            cfg.reference_filter_bandwidth,
            dt,
        );
        let ka = cfg.attitude_gain.vector();
        let kr = cfg.rate_gain.vector();
        let hedged = wrap_vector(y - (reference - self.hedge_attitude));
        let euler_rate = ref_rate - ka.component_mul(&hedged);
        let (r, r_inv) = euler_kinematics_and_inverse(y[0], y[1]);
        let omega_c = r_inv * euler_rate - self.hedge_rate;
        let nu = kr.component_mul(&(omega_c - omega_f));

        let g = cfg.effectiveness.matrix() * airspeed_scale(input.airspeed, cfg.trim_airspeed);
        let u = g.try_inverse().map_or(Vector3::repeat(f64::NAN), |inv| {
            u_f + inv * (nu - omega_dot_f)
        });
        let (command, saturated) = saturate(&cfg.surfaces, &u);

        let shortfall = g * (u - command);
        let rate_kinematic = r * self.hedge_rate;
        self.hedge_rate = leak(&self.hedge_rate, &shortfall, &kr, dt);
        self.hedge_attitude = leak(&self.hedge_attitude, &rate_kinematic, &ka, dt);
        self.applied = command;

        let mut estimates = Estimates::measured(y, gyro, g);
        estimates.zeta1 = self.hedge_attitude;
        estimates.zeta2 = self.hedge_rate;
        StepOutput {
            command,
            unsaturated: u,
            saturated,
            estimates,
            fault_observable: false,
            tracking_error: wrap_vector(y - reference),
            reference,
        }
    }
}
