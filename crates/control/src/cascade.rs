//! The cascade PX4 flies a fixed-wing aircraft with: the heading-to-bank
//! loop of its navigation controller (FwLateralLongitudinalControl,
//! AirspeedDirectionController), the attitude loop with turn coordination
//! (fw_att_control) and the rate loop (fw_rate_control, lib/rate_control),
//! in normalised surface units [-1, 1] mapped onto the surface limits.
//! `docs/controller.md` maps every parameter onto PX4's and lists what is
//! left out.
//!
//!     V       = clamp(V_measured, FW_AIRSPD_STALL, FW_AIRSPD_MAX)   (V_trim without a reading;
//!               the band as fractions of V_trim)
//!     e_psi   = wrap(psi_d - psi)   (psi_d of the session's yaw mode, yaw_reference.rs)
//!     phi_sp  = clamp(phi_d + atan(V sin(e_psi) / (g T_head)), +-FW_R_LIM)
//!                                   (sin(e_psi) held at +-1 beyond 90 deg; coordinated
//!                                   yaw mode only: in track mode the heading is a
//!                                   nose-off-path demand no PX4 loop flies)
//!     phi_dot_sp   = wrap(phi_sp - phi) / FW_R_TC
//!     theta_dot_sp = (theta_d - theta) / FW_P_TC
//!     psi_dot_sp   = tan(phi_c) cos(theta) g / V,  phi_c = phi clamped to +-min(80 deg, |phi_sp|)
//!     p_sp = phi_dot - sin(theta) psi_dot                         clamped to +-FW_R_RMAX
//!     q_sp = cos(phi) theta_dot + cos(theta) sin(phi) psi_dot     clamped to +-FW_P_RMAX
//!     r_sp = -sin(phi) theta_dot + cos(phi) cos(theta) psi_dot    clamped to +-FW_Y_RMAX
//!     s    = V_trim / V
//!     n    = (P e + I) s^2 + FF s omega_sp,   e = omega_sp - omega,  clipped to [-1, 1]
//!     I'   = i_factor I_gain e,  i_factor = max(0, 1 - (e / 400 deg/s)^2)
//!            (|I| <= IMAX; frozen while n is saturated in the direction of e)
//!     surface = sign * n * (max if sign * n >= 0 else -min)
//!
//! Reference rates are not used (PX4's attitude loop has none).

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::angles::{euler_kinematics_inverse, wrap_angle};
use crate::command_filter::Differentiator;
use crate::config::{CascadeConfig, RateLoopAxis, YawMode};
use crate::controller::{Law, saved_whole};
use crate::step::{Estimates, StepInput, StepOutput};
use crate::yaw_reference::{GRAVITY, YawReference, coordinated_turn_rate};

/// The rate error at which PX4's rate loop stops integrating (i_factor 0).
const INTEGRATION_CUTOFF: f64 = 400.0 * std::f64::consts::PI / 180.0;

/// The bank the heading loop asks for, rad: PX4's lateral acceleration
/// `K V sin(e)` (its heading controller, saturating past 90 deg of error)
/// as a bank, `atan(a / g)`, with `K = 1 / time_constant`.
fn heading_bank(error: f64, airspeed: f64, time_constant: f64) -> f64 {
    if time_constant <= 0.0 {
        return 0.0;
    }
    let along = if error.abs() > std::f64::consts::FRAC_PI_2 {
        error.signum()
    } else {
        error.sin()
    };
    (airspeed * along / time_constant / GRAVITY).atan()
}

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
    saved_whole!();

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
        let v = input.airspeed.unwrap_or(cfg.trim_airspeed).clamp(
            cfg.min_airspeed_ratio * cfg.trim_airspeed,
            cfg.max_airspeed_ratio * cfg.trim_airspeed,
        );

        let (reference, _) = self.yaw.apply(cfg.yaw_mode, input, cfg.trim_airspeed);
        // Only a heading that turns with the bank is flown by banking: in
        // track mode the yaw reference points the nose off a held path,
        // which no loop of PX4's does.
        let bank = match cfg.yaw_mode {
            YawMode::Coordinated => heading_bank(
                wrap_angle(reference[2] - y[2]),
                v,
                cfg.heading_time_constant,
            ),
            YawMode::Track => 0.0,
        };
        let roll_sp = (reference[0] + bank).clamp(-cfg.max_bank, cfg.max_bank);
        let phi_dot = wrap_angle(roll_sp - phi) / cfg.roll_time_constant;
        let theta_dot = wrap_angle(reference[1] - theta) / cfg.pitch_time_constant;
        // PX4's turn coordination, from the measured bank, no steeper than
        // the bank asked for.
        let phi_c = phi.clamp(-roll_sp.abs(), roll_sp.abs());
        let psi_dot = coordinated_turn_rate(phi_c, v) * theta.cos();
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
                let i_factor = (1.0 - (e / INTEGRATION_CUTOFF).powi(2)).max(0.0);
                self.integrator[i] = (self.integrator[i] + i_factor * gains.i * e * dt)
                    .clamp(-gains.imax, gains.imax);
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Axes;
    use crate::angles::DEG;
    use crate::presets::cascade_default;

    fn input(phi: f64, p: f64, reference: Vector3<f64>) -> StepInput {
        StepInput {
            dt: 0.01,
            attitude: Vector3::new(phi, 0.0, 0.0),
            gyro: Some(Vector3::new(p, 0.0, 0.0)),
            airspeed: Some(25.0),
            reference,
            reference_rates: None,
        }
    }

    /// A 0.2 rad roll step on a linear roll axis `p' = L delta_a - p / tau`
    /// (L = 20 1/s^2, roll damping tau = 0.25 s, so that FW_RR_FF's
    /// feed-forward is about right), airspeed at trim (s = 1): the first two commands worked out
    /// by hand from PX4's equations with its default gains (FW_R_TC 0.4,
    /// FW_RR_P 0.05, FW_RR_I 0.1, FW_RR_FF 0.5, aileron limit 25 deg), then
    /// the step's settling.
    #[test]
    fn a_roll_step_on_a_linear_plant_matches_px4_worked_by_hand() {
        let mut cfg = cascade_default();
        cfg.control_signs = Axes::splat(1.0);
        let mut law = CascadeState::initial(&cfg);
        let step = Vector3::new(0.2, 0.0, 0.0);
        let (l, damping, dt, max) = (20.0, 0.25, 0.01, 25.0 * DEG);

        // Step 1, level and still: rate set-point 0.2 / 0.4 = 0.5 rad/s; no
        // turn coordination (the measured bank 0 bounds it); e = 0.5;
        // i_factor = 1 - (0.5 / (400 deg/s))^2; I = i_factor 0.1 0.5 0.01;
        // n = 0.05 0.5 + I + 0.5 0.5.
        let i_factor = 1.0 - (0.5f64 / (400.0 * DEG)).powi(2);
        let i1 = i_factor * 0.1 * 0.5 * 0.01;
        let n1 = 0.05 * 0.5 + i1 + 0.5 * 0.5;
        let out = law.advance(&cfg, &input(0.0, 0.0, step));
        assert!(
            (out.command.x - n1 * max).abs() < 1e-15,
            "{}",
            out.command.x
        );
        assert_eq!((out.command.y, out.command.z), (0.0, 0.0));

        // The plant over one step (explicit Euler) from rest: p1 = L delta dt, phi1 = p1 dt.
        let p1 = l * n1 * max * dt;
        let phi1 = p1 * dt;
        // Step 2: rate set-point (0.2 - phi1) / 0.4, less sin(0) psi_dot; the
        // turn coordination is tan(phi1) g / 25 on r, which yaw feeds forward.
        let sp2 = (0.2 - phi1) / 0.4;
        let e2 = sp2 - p1;
        let i2 = i1 + (1.0 - (e2 / (400.0 * DEG)).powi(2)) * 0.1 * e2 * 0.01;
        let n2 = 0.05 * e2 + i2 + 0.5 * sp2;
        let r2 = phi1.tan() * GRAVITY / 25.0;
        let yaw2 = 0.05 * r2 + 0.1 * r2 * 0.01 * (1.0 - (r2 / (400.0 * DEG)).powi(2)) + 0.3 * r2;
        let out = law.advance(&cfg, &input(phi1, p1, step));
        assert!(
            (out.command.x - n2 * max).abs() < 1e-14,
            "{}",
            out.command.x
        );
        assert!(
            (out.command.z - yaw2 * 30.0 * DEG).abs() < 1e-12,
            "{}",
            out.command.z
        );

        // Flown on for 4 s, the roll settles on the step.
        let (mut phi, mut p) = (phi1, p1);
        for _ in 0..400 {
            let out = law.advance(&cfg, &input(phi, p, step));
            p += (l * out.command.x - p / damping) * dt;
            phi += p * dt;
        }
        assert!((phi - 0.2).abs() < 0.002, "{phi}");
    }

    #[test]
    fn the_heading_loop_banks_like_px4s_lateral_acceleration() {
        let t = cascade_default().heading_time_constant;
        // 10 deg of heading error at 25 m/s: a = K V sin(e), bank atan(a / g).
        let bank = heading_bank(10.0 * DEG, 25.0, t);
        let expected = (25.0 * (10.0 * DEG).sin() / t / GRAVITY).atan();
        assert!((bank - expected).abs() < 1e-15);
        // Past 90 deg the demand saturates at K V; none without the loop.
        assert_eq!(heading_bank(2.0, 25.0, t), heading_bank(1.6, 25.0, t));
        assert_eq!(heading_bank(-2.0, 25.0, t), -heading_bank(2.0, 25.0, t));
        assert_eq!(heading_bank(0.5, 25.0, 0.0), 0.0);

        // Flown: coordinated mode banks towards the heading, bounded by
        // FW_R_LIM (20 deg here: the saturated demand at 25 m/s asks for
        // atan(25 / (2.5 g)) = 45.6 deg); track mode does not.
        let mut cfg = cascade_default();
        cfg.control_signs = Axes::splat(1.0);
        cfg.yaw_mode = YawMode::Coordinated;
        cfg.max_bank = 20.0 * DEG;
        let mut law = CascadeState::initial(&cfg);
        let out = law.advance(&cfg, &input(0.0, 0.0, Vector3::new(0.0, 0.0, 3.0)));
        assert!(out.command.x > 0.0, "{}", out.command.x);
        // FW_R_LIM / FW_R_TC = 0.87 rad/s, inside FW_R_RMAX (70 deg/s).
        let p_sp = cfg.max_bank / cfg.roll_time_constant;
        assert!(p_sp < 70.0 * DEG);
        let i = (1.0 - (p_sp / (400.0 * DEG)).powi(2)) * 0.1 * p_sp * 0.01;
        let n = 0.05 * p_sp + i + 0.5 * p_sp;
        assert!((out.command.x - n * 25.0 * DEG).abs() < 1e-12);
        cfg.yaw_mode = YawMode::Track;
        let mut law = CascadeState::initial(&cfg);
        let out = law.advance(&cfg, &input(0.0, 0.0, Vector3::new(0.0, 0.0, 3.0)));
        assert_eq!(out.command.x, 0.0);
    }

    #[test]
    fn a_bank_limit_or_airspeed_band_out_of_range_names_its_field() {
        use crate::ControllerConfig;
        let fields = |mutate: fn(&mut CascadeConfig)| {
            let mut cfg = cascade_default();
            mutate(&mut cfg);
            ControllerConfig::Cascade(cfg)
                .validate()
                .into_iter()
                .map(|v| v.field)
                .collect::<Vec<_>>()
        };
        assert!(fields(|_| {}).is_empty());
        assert_eq!(fields(|c| c.max_bank = 2.0), ["max_bank"]);
        assert_eq!(fields(|c| c.max_bank = f64::NAN), ["max_bank"]);
        assert_eq!(
            fields(|c| c.min_airspeed_ratio = 0.0),
            ["min_airspeed_ratio"]
        );
        assert_eq!(
            fields(|c| c.min_airspeed_ratio = 1.5),
            ["min_airspeed_ratio"]
        );
        assert_eq!(
            fields(|c| c.max_airspeed_ratio = 0.9),
            ["max_airspeed_ratio"]
        );
        assert_eq!(
            fields(|c| c.max_airspeed_ratio = f64::INFINITY),
            ["max_airspeed_ratio"]
        );
        assert_eq!(
            fields(|c| c.max_airspeed_ratio = f64::NAN),
            ["max_airspeed_ratio"]
        );
        assert_eq!(
            fields(|c| c.heading_time_constant = -1.0),
            ["heading_time_constant"]
        );
    }
}
