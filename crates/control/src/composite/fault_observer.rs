//! Sensor-fault (drift) observer, referenced to the rate gyro.
//!
//! A bias on the only attitude measurement is structurally unobservable:
//! `(x1 + delta, s - delta)` gives the same output. A drift that starts after
//! a healthy period is observable when body rates are measured: the
//! gyro-propagated attitude
//!
//!     a' = R(a) w,   a(t0) = y(t0) - s_hat(t0)                 (Heun steps)
//!
//! is a reference independent of the attitude sensor (its starting point is
//! the running mean of `y - s_hat - a` over a healthy period of
//! `reference_window` seconds, so one noisy sample does not bias it), so the residual
//! `r = wrap(y - a)` is the drift plus noise. Per channel i,
//!
//!     s_hat_i' = rate_i (r_i - s_hat_i) + eta_i tanh((r_i - s_hat_i) / eps_i) - iota_i s_hat_i
//!
//! (the paper's leakage iota and robust term eta tanh(./eps), on the
//! residual error). While channel i is clipped the measurement says nothing
//! beyond the bound, so `s_hat_i` is frozen; it resumes when the channel is
//! back in range (`a` keeps integrating the gyro meanwhile). Without a gyro
//! the estimate is frozen and reported unobservable; the reference restarts
//! from the corrected measurement when the gyro returns.
//!
//! A gyro bias `b` would make `a` drift by `R b` a second, which the residual
//! reads as a sensor drift growing without bound. With `estimate_gyro_bias`
//! the session's first healthy period also fits it: a second `a` is
//! propagated with the raw gyro beside the averaged reference and, with
//! `Phi(t) = int R dt` (`R` at the measured attitude), every in-range sample
//! gives one row of the least-squares problem
//!
//!     r(t) = y - s_hat - a = c - Phi(t) b                  (c: a's starting error)
//!
//! The fitted bias is used only when one of its
//! components stands out of the noise, `|b_i| > FIT_SIGMAS sigma_i`, with
//! `sigma_i` what the stated sensor noise leaves in it: then `a` restarts at
//! its fitted value `a + c - Phi b` and `b` comes off every gyro sample from
//! then on; else the bias is taken as zero and the reference is the averaged
//! one, exactly as without the fit. A bias and a drift that ramps from the
//! start are indistinguishable (both are `y - a` growing), so `b` is fitted
//! once, in the first period, which must be healthy; later restarts only
//! re-average the starting point.

use nalgebra::{Matrix3, SVector, Vector3};
use serde::{Deserialize, Serialize};

use crate::angles::{euler_kinematics, wrap_angle};
use crate::config::FaultObserverConfig;
use crate::symmetric::Symmetric;

/// A fitted bias is used when a component exceeds this many of its
/// standard deviations: a gyro without a bias then stays unfitted on all
/// but a few runs in 10,000 per axis.
pub const FIT_SIGMAS: f64 = 4.0;

/// The sensor noise the fit's significance is judged against: the
/// attitude's standard deviation (rad) and the gyro's (rad/s, per sample).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorNoise {
    pub attitude: f64,
    pub gyro: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FaultObserver {
    /// s_hat, rad.
    pub estimate: Vector3<f64>,
    /// Gyro-propagated attitude a, rad.
    pub reference: Vector3<f64>,
    /// Gyro sample of the previous step (for the Heun step).
    pub last_gyro: Vector3<f64>,
    /// Whether `reference` is live (a gyro was given at the previous step).
    pub referenced: bool,
    /// Time left in the healthy period, s, and the samples averaged so far.
    pub window_left: f64,
    pub window_samples: f64,
    /// The gyro's bias, rad/s: fitted over the first healthy period with
    /// `estimate_gyro_bias`, else zero.
    #[serde(default)]
    pub gyro_bias: Vector3<f64>,
    /// Whether the first healthy period has been fitted (`gyro_bias` is final).
    #[serde(default)]
    pub bias_fitted: bool,
    /// During that period: the attitude propagated for the fit, `Phi = int
    /// R dt`, the attitude `R` was last taken at, and the normal equations of
    /// the fit in (c, b).
    #[serde(default)]
    pub fit_reference: Vector3<f64>,
    #[serde(default)]
    pub integral: Matrix3<f64>,
    #[serde(default)]
    pub last_attitude: Vector3<f64>,
    #[serde(default)]
    pub normal: Symmetric<6, 21>,
    #[serde(default)]
    pub moment: SVector<f64, 6>,
}

impl Default for FaultObserver {
    fn default() -> Self {
        Self {
            estimate: Vector3::zeros(),
            reference: Vector3::zeros(),
            last_gyro: Vector3::zeros(),
            referenced: false,
            window_left: 0.0,
            window_samples: 0.0,
            gyro_bias: Vector3::zeros(),
            bias_fitted: false,
            fit_reference: Vector3::zeros(),
            integral: Matrix3::zeros(),
            last_attitude: Vector3::zeros(),
            normal: Symmetric::zeros(),
            moment: SVector::zeros(),
        }
    }
}

fn heun(a: &Vector3<f64>, w0: &Vector3<f64>, w1: &Vector3<f64>, dt: f64) -> Vector3<f64> {
    let k1 = euler_kinematics(a[0], a[1]) * w0;
    let pred = a + k1 * dt;
    let k2 = euler_kinematics(pred[0], pred[1]) * w1;
    let mut next = a + (k1 + k2) * (0.5 * dt);
    next[2] = wrap_angle(next[2]);
    next
}

impl FaultObserver {
    /// Advances the observer by `dt` with the measurement `y`; `in_range[i]`
    /// is false while channel i is clipped; `noise` is what the sensors are
    /// stated to carry. Returns whether the fault is observable at this step.
    pub fn update(
        &mut self,
        cfg: &FaultObserverConfig,
        y: &Vector3<f64>,
        gyro: Option<&Vector3<f64>>,
        in_range: &[bool; 3],
        noise: &SensorNoise,
        dt: f64,
    ) -> bool {
        let Some(w) = gyro else {
            self.referenced = false;
            return false;
        };
        // A fit already done is kept (a false one cannot be told from a drift).
        let fitting = cfg.estimate_gyro_bias && !self.bias_fitted;
        if !self.referenced {
            self.reference = Vector3::from_fn(|i, _| wrap_angle(y[i] - self.estimate[i]));
            self.last_gyro = *w;
            self.referenced = true;
            self.window_left = cfg.reference_window;
            self.window_samples = 1.0;
            if fitting {
                self.fit_reference = self.reference;
                self.last_attitude = self.measured(y, in_range);
                self.integral = Matrix3::zeros();
                self.normal = Symmetric::zeros();
                self.moment = SVector::zeros();
                self.accumulate(y, in_range);
            }
            return true;
        }
        if fitting && self.window_left > 0.0 {
            // While fitting, the kinematics are taken at the measured
            // attitude, not at `a`: at `a` they would turn its growing
            // bias error into one more error term, of the body rates' size.
            // Trapezoidal, both ends measured: an end-point rule's error
            // on a manoeuvre in the period would be fitted as a bias.
            let at = self.measured(y, in_range);
            let before = euler_kinematics(self.last_attitude[0], self.last_attitude[1]);
            let after = euler_kinematics(at[0], at[1]);
            self.fit_reference += (before * self.last_gyro + after * w) * (0.5 * dt);
            self.fit_reference[2] = wrap_angle(self.fit_reference[2]);
            self.integral += (before + after) * (0.5 * dt);
            self.last_attitude = at;
        }
        let b = self.gyro_bias;
        self.reference = heun(&self.reference, &(self.last_gyro - b), &(w - b), dt);
        self.last_gyro = *w;
        if self.window_left > 0.0 {
            // Healthy period: the running mean of (y - s_hat - a) corrects
            // the reference's starting point; the fault estimate is held.
            self.window_left -= dt;
            self.window_samples += 1.0;
            for i in 0..3 {
                if in_range[i] {
                    self.reference[i] += wrap_angle(y[i] - self.estimate[i] - self.reference[i])
                        / self.window_samples;
                }
            }
            self.reference[2] = wrap_angle(self.reference[2]);
            if fitting {
                self.accumulate(y, in_range);
                if self.window_left <= 0.0 {
                    self.fit(cfg.reference_window, noise, dt);
                }
            }
            return true;
        }
        let iota = [cfg.iota.roll, cfg.iota.pitch, cfg.iota.yaw];
        let gains = [
            (cfg.rate.roll, cfg.eta.roll, cfg.epsilon.roll),
            (cfg.rate.pitch, cfg.eta.pitch, cfg.epsilon.pitch),
            (cfg.rate.yaw, cfg.eta.yaw, cfg.epsilon.yaw),
        ];
        for i in 0..3 {
            if !in_range[i] {
                continue;
            }
            let (k, eta, eps) = gains[i];
            let err = wrap_angle(y[i] - self.reference[i] - self.estimate[i]);
            // The linear part is discretised exactly so any dt keeps it stable.
            let s = self.estimate[i];
            self.estimate[i] =
                s + (1.0 - (-k * dt).exp()) * err + dt * (eta * (err / eps).tanh() - iota[i] * s);
        }
        true
    }

    /// The attitude the kinematics are taken at while fitting: the
    /// corrected measurement, or `a` on a clipped channel.
    fn measured(&self, y: &Vector3<f64>, in_range: &[bool; 3]) -> Vector3<f64> {
        Vector3::from_fn(|i, _| {
            if in_range[i] {
                y[i] - self.estimate[i]
            } else {
                self.reference[i]
            }
        })
    }

    /// One row `r_i = c_i - Phi_i b` per in-range channel.
    fn accumulate(&mut self, y: &Vector3<f64>, in_range: &[bool; 3]) {
        let mut normal = self.normal.matrix();
        for i in 0..3 {
            if !in_range[i] {
                continue;
            }
            let r = wrap_angle(y[i] - self.estimate[i] - self.fit_reference[i]);
            let mut h = SVector::<f64, 6>::zeros();
            h[i] = 1.0;
            for j in 0..3 {
                h[3 + j] = -self.integral[(i, j)];
            }
            normal += h * h.transpose();
            self.moment += h * r;
        }
        self.normal = Symmetric::from_matrix(&normal);
    }

    /// Solves the fit at the end of a period of `window` s at control
    /// period `dt`. A channel in range for less than half the period fits no
    /// bias (too few rows to tell it from the starting point). The bias is
    /// used only if it stands out of the noise (module docs); its standard
    /// deviation per component is the attitude noise's through the normal
    /// equations plus the gyro noise's, integrated over the period (the
    /// slope fitted to a random walk: `sigma_w^2 1.2 dt / window`).
    fn fit(&mut self, window: f64, noise: &SensorNoise, dt: f64) {
        self.bias_fitted = true;
        let (mut normal, mut moment) = (self.normal.matrix(), self.moment);
        let rows = Vector3::from_fn(|i, _| normal[(i, i)]);
        let fitted: [bool; 3] = std::array::from_fn(|i| rows[i] >= 0.5 * self.window_samples);
        for i in (0..3).filter(|&i| !fitted[i]) {
            for k in [i, 3 + i] {
                normal.row_mut(k).fill(0.0);
                normal.column_mut(k).fill(0.0);
                normal[(k, k)] = 1.0;
                moment[k] = 0.0;
            }
        }
        let Some(cholesky) = normal.cholesky() else {
            return;
        };
        let x = cholesky.solve(&moment);
        let inverse = cholesky.inverse();
        let walk = noise.gyro.powi(2) * 1.2 * dt / window;
        let stands_out = (0..3).any(|i| {
            let sigma = (noise.attitude.powi(2) * inverse[(3 + i, 3 + i)] + walk).sqrt();
            fitted[i] && x[3 + i].abs() > FIT_SIGMAS * sigma
        });
        if !stands_out || !x.iter().all(|v| v.is_finite()) {
            return;
        }
        let bias = Vector3::new(x[3], x[4], x[5]);
        let drift = self.integral * bias;
        // A channel without enough rows keeps the averaged start.
        let start = Vector3::from_fn(|i, _| {
            if fitted[i] {
                self.fit_reference[i] + x[i]
            } else {
                self.reference[i]
            }
        });
        self.reference = start - drift;
        self.reference[2] = wrap_angle(self.reference[2]);
        self.gyro_bias = bias;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const DT: f64 = 0.01;
    /// The paper scenario's sensors.
    const NOISE: SensorNoise = SensorNoise {
        attitude: 0.05 * crate::angles::DEG,
        gyro: 0.002,
    };

    /// A manoeuvre through the healthy period and beyond: the true attitude
    /// at `t` and the body rates that fly it.
    fn truth(t: f64) -> (Vector3<f64>, Vector3<f64>) {
        let x = Vector3::new(
            0.1 + 0.05 * t + 0.03 * (3.0 * t).sin(),
            0.05 - 0.02 * t + 0.02 * (2.0 * t).cos(),
            0.3 + 0.03 * t,
        );
        let x_dot = Vector3::new(
            0.05 + 0.09 * (3.0 * t).cos(),
            -0.02 - 0.04 * (2.0 * t).sin(),
            0.03,
        );
        let rates = euler_kinematics(x[0], x[1]).try_inverse().unwrap() * x_dot;
        (x, rates)
    }

    /// Flies `seconds` of the manoeuvre with a biased gyro; returns the observer.
    fn fly(estimate: bool, bias: Vector3<f64>, seconds: f64) -> FaultObserver {
        let mut cfg = crate::presets::composite_default().fault;
        cfg.estimate_gyro_bias = estimate;
        let mut f = FaultObserver::default();
        for k in 0..=(seconds / DT).round() as usize {
            let (x, w) = truth(k as f64 * DT);
            f.update(&cfg, &x, Some(&(w + bias)), &[true; 3], &NOISE, DT);
        }
        f
    }

    #[test]
    fn a_gyro_bias_is_fitted_through_a_manoeuvre_and_reads_as_no_drift() {
        let bias = Vector3::new(0.02, -0.01, 0.005);
        let f = fly(true, bias, 20.0);
        assert!(f.bias_fitted);
        assert!(
            (f.gyro_bias - bias).amax() < 1e-5,
            "fitted {:?}, true {bias:?}",
            f.gyro_bias
        );
        // 18 s after the fit the healthy sensor still reads as healthy.
        assert!(f.estimate.amax() < 1e-4, "fault estimate {:?}", f.estimate);
    }

    #[test]
    fn a_gyro_without_a_bias_leaves_everything_as_without_the_fit() {
        let (with, without) = (
            fly(true, Vector3::zeros(), 20.0),
            fly(false, Vector3::zeros(), 20.0),
        );
        assert!(with.bias_fitted);
        assert_eq!(with.gyro_bias, Vector3::zeros());
        assert_eq!(with.reference, without.reference);
        assert_eq!(with.estimate, without.estimate);
    }

    #[test]
    fn without_the_fit_a_gyro_bias_reads_as_a_growing_drift() {
        let bias = Vector3::new(0.02, -0.01, 0.005);
        let early = fly(false, bias, 5.0).estimate;
        let late = fly(false, bias, 20.0).estimate;
        assert!(late.amax() > 0.2, "fault estimate {late:?}");
        assert!(late.amax() > 3.0 * early.amax(), "{early:?} -> {late:?}");
    }

    #[test]
    fn the_fit_is_made_once_and_kept_through_a_gyro_outage() {
        let mut cfg = crate::presets::composite_default().fault;
        cfg.estimate_gyro_bias = true;
        let bias = Vector3::new(0.01, 0.0, -0.01);
        let mut f = FaultObserver::default();
        let (x, _) = truth(0.0);
        for _ in 0..300 {
            f.update(&cfg, &x, Some(&bias), &[true; 3], &NOISE, DT);
        }
        let fitted = f.gyro_bias;
        assert!((fitted - bias).amax() < 1e-6);
        assert!(!f.update(&cfg, &x, None, &[true; 3], &NOISE, DT));
        // Back with a gyro: a new healthy period averages the starting point
        // again, but a drift now could pass for a bias, so the fit stays.
        let drift = Vector3::new(0.001, 0.0, 0.0);
        for k in 0..300 {
            let y = x + drift * (k as f64 * DT);
            f.update(&cfg, &y, Some(&bias), &[true; 3], &NOISE, DT);
        }
        assert_eq!(f.gyro_bias, fitted);
    }

    #[test]
    fn a_channel_clipped_through_the_period_fits_the_others_alone() {
        let mut cfg = crate::presets::composite_default().fault;
        cfg.estimate_gyro_bias = true;
        let mut f = FaultObserver::default();
        let y = Vector3::new(0.0, 0.05, 0.3);
        let bias = Vector3::new(0.01, -0.02, 0.01);
        for _ in 0..300 {
            f.update(&cfg, &y, Some(&bias), &[false, true, true], &NOISE, DT);
        }
        assert!(f.bias_fitted);
        assert_eq!(f.gyro_bias[0], 0.0, "roll had no rows: {:?}", f.gyro_bias);
        assert!((f.gyro_bias.remove_row(0) - bias.remove_row(0)).amax() < 1e-6);
        assert!(f.reference.iter().all(|v| v.is_finite()));
    }
}
