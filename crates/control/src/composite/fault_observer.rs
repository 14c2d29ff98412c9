//! Sensor-fault (drift) observer, referenced to the rate gyro.
//!
//! A bias on the only attitude measurement is unobservable in level flight:
//! `(x1 + delta, s - delta)` gives the same output (a manoeuvre shows its
//! roll and pitch parts through the kinematics: `gyro_bias_fit.rs`). A drift that starts after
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
//! the session's first healthy period also fits it, with the offset the
//! sensor may already carry (`gyro_bias_fit.rs`). A bias or an offset is
//! used only when it stands out of the noise, `FIT_SIGMAS`; when neither
//! does, the reference is the averaged one, exactly as without the fit. A
//! bias and a drift that ramps from the start are indistinguishable (both
//! are `y - a` growing), so `b` is fitted once, in the first period; later
//! restarts only re-average the starting point.
//!
//! A fault that begins inside a healthy period would be averaged into the
//! starting point and, with the fit, bent into a bias that grows without
//! bound (a step of 8, -6, 10 deg read as a bias of degrees a second). So
//! every sample of a period is first checked against the period so far: its
//! residual from the prediction (the running mean, or the fit while
//! fitting) past `OUTLIER_SIGMAS` of what the noise and the prediction's own
//! uncertainty allow is held out; `HOLD_SAMPLES` held out in a row on a
//! channel mean the sensor changed. Past half the period the period ends
//! there, on the samples before the change, so the fault observer sees the
//! whole fault; earlier, too little precedes it to fit on (a fit of a few
//! samples extrapolates its noise: a sensor three times noisier than stated
//! then trips the check and the fit read a bias of 6 deg/s), so the period
//! starts again at the change, which is then taken as the sensor's own
//! state, as a fault present from the start is (`MAX_RESTARTS` at most).

use nalgebra::{Matrix3, Matrix3x2, SMatrix, SVector, Vector2, Vector3};
use serde::{Deserialize, Serialize};

use crate::angles::{euler_kinematics, wrap_angle};
use crate::config::FaultObserverConfig;
use crate::symmetric::Symmetric;

/// A fitted bias or offset is used when a component exceeds this many of
/// its standard deviations: a gyro without a bias then stays unfitted on all
/// but a few runs in 10,000 per axis.
pub const FIT_SIGMAS: f64 = 4.0;

/// A sample of a healthy period further than this many standard deviations
/// from the period's prediction is held out (a healthy sensor's sample is
/// past 6 sigma about once in 500 million).
pub const OUTLIER_SIGMAS: f64 = 6.0;

/// This many samples held out in a row on one channel end the healthy
/// period: the sensor changed (even at three times the stated noise, five
/// 2-sigma samples in a row come about once in 10,000 periods).
pub const HOLD_SAMPLES: u8 = 5;

/// A session's healthy periods start again at most this many times for a
/// change early in them; after that they are not checked (a sensor much
/// noisier than stated must not keep the fault observer from starting).
pub const MAX_RESTARTS: u8 = 3;

/// The sensor noise the fit's significance is judged against: the
/// attitude's standard deviation (rad) and the gyro's (rad/s, per sample).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SensorNoise {
    pub attitude: f64,
    pub gyro: f64,
}

/// The least attitude noise the healthy period and the fit judge by, rad
/// (0.05 deg): the fit's own kinematics (the trapezoid on the gyro's samples
/// at the control rate) are good to about this over a period in turbulence,
/// and that error is not white, so an exact sensor, stated noiseless, with
/// residuals as small, would make whatever a weak regressor absorbs of it
/// stand out. (JSBSim's sensors are exact, stated 0.0004 deg: from the first
/// 2 s of trimmed flight in turbulence the Concorde's fit resolved a pitch
/// offset of 3.3 deg to 0.04 deg, the c172x's one of 0.66 deg to 0.1 deg,
/// and both were flown into.)
pub(super) const FIT_NOISE_FLOOR: f64 = 0.05 * std::f64::consts::PI / 180.0;

impl SensorNoise {
    /// The noise as the healthy period and the fit take it: the attitude's
    /// at least `FIT_NOISE_FLOOR`.
    fn judged(&self) -> Self {
        Self {
            attitude: self.attitude.max(FIT_NOISE_FLOOR),
            ..*self
        }
    }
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
    /// During that period (`gyro_bias_fit.rs`): the attitude propagated for
    /// the fit, `Phi = int R dt`, the attitude `R` was last taken at, and
    /// the normal equations of the fit in (c, b); then `Psi`, the offset's
    /// rows of the normal equations and its moment.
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
    #[serde(default)]
    pub offset_integral: Matrix3x2<f64>,
    #[serde(default)]
    pub offset_cross: SMatrix<f64, 6, 2>,
    #[serde(default)]
    pub offset_normal: Symmetric<2, 3>,
    #[serde(default)]
    pub offset_moment: Vector2<f64>,
    /// The sum of the fit's squared residuals, for the noise it shows.
    #[serde(default)]
    pub residual_sum: f64,
    /// Samples held out in a row per channel in the healthy period, and
    /// the periods started again for a change early in them.
    #[serde(default)]
    pub held: [u8; 3],
    #[serde(default)]
    pub restarts: u8,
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
            offset_integral: Matrix3x2::zeros(),
            offset_cross: SMatrix::zeros(),
            offset_normal: Symmetric::zeros(),
            offset_moment: Vector2::zeros(),
            residual_sum: 0.0,
            held: [0; 3],
            restarts: 0,
        }
    }
}

/// Whether a residual `z` of variance `var` is past `OUTLIER_SIGMAS`.
pub(super) fn outlier(z: f64, var: f64) -> bool {
    z * z > OUTLIER_SIGMAS.powi(2) * var
}

pub(super) fn heun(
    a: &Vector3<f64>,
    w0: &Vector3<f64>,
    w1: &Vector3<f64>,
    dt: f64,
) -> Vector3<f64> {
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
        let noise = &noise.judged();
        let Some(w) = gyro else {
            self.referenced = false;
            return false;
        };
        // A fit already done is kept (a false one cannot be told from a drift).
        let fitting = cfg.estimate_gyro_bias && !self.bias_fitted;
        if !self.referenced {
            self.start_period(cfg, y, w, in_range, fitting);
            return true;
        }
        // In a healthy period a sample unlike the period so far is held
        // out, and a change that persists ends the period (module docs).
        let b = self.gyro_bias;
        let propagated = heun(&self.reference, &(self.last_gyro - b), &(w - b), dt);
        let mut usable = *in_range;
        let mut changed = false;
        // The mean predicts only a gyro whose bias is known: with the fit
        // off, a bias makes the mean lag the samples by `b t / 2`, past the
        // check within the period for a bias of 0.4 deg/s.
        let predictable = fitting || self.bias_fitted;
        if self.window_left > 0.0 && self.restarts < MAX_RESTARTS && predictable {
            // The prediction: the fit so far while fitting, else the mean;
            // none (nothing checked, nothing counted) when the fit cannot
            // be solved yet.
            let walk = noise.gyro.powi(2) * dt * dt * self.window_samples;
            let outliers = if fitting {
                self.fit_outliers(y, w, in_range, noise, walk, dt)
            } else {
                Some(self.mean_outliers(y, &propagated, in_range, noise, walk))
            };
            if let Some(outliers) = outliers {
                for i in 0..3 {
                    if outliers[i] {
                        usable[i] = false;
                        self.held[i] = self.held[i].saturating_add(1);
                        changed |= self.held[i] >= HOLD_SAMPLES;
                    } else {
                        self.held[i] = 0;
                    }
                }
            }
        }
        let elapsed = cfg.reference_window - self.window_left + dt;
        if changed && elapsed < 0.5 * cfg.reference_window {
            // Too little before the change to fit on: the period starts
            // again from here, the change taken as the sensor's state.
            self.restarts += 1;
            self.start_period(cfg, y, w, in_range, fitting);
            return true;
        }
        let in_range = &usable;
        if fitting && self.window_left > 0.0 {
            // While fitting, the kinematics are taken at the measured
            // attitude, not at `a`: at `a` they would turn its growing
            // bias error into one more error term, of the body rates' size.
            // Trapezoidal, both ends measured: an end-point rule's error
            // on a manoeuvre in the period would be fitted as a bias.
            self.advance_fit(y, w, in_range, dt);
        }
        self.reference = propagated;
        self.last_gyro = *w;
        if self.window_left > 0.0 {
            // Healthy period: the running mean of (y - s_hat - a) corrects
            // the reference's starting point; the fault estimate is held.
            self.window_left = if changed { 0.0 } else { self.window_left - dt };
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
                    let period = if changed {
                        elapsed
                    } else {
                        cfg.reference_window
                    };
                    self.fit(period, noise, dt);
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

    /// Starts a healthy period at this sample: the reference at the
    /// corrected measurement and, while fitting, the fit from nothing.
    fn start_period(
        &mut self,
        cfg: &FaultObserverConfig,
        y: &Vector3<f64>,
        w: &Vector3<f64>,
        in_range: &[bool; 3],
        fitting: bool,
    ) {
        self.reference = Vector3::from_fn(|i, _| wrap_angle(y[i] - self.estimate[i]));
        self.last_gyro = *w;
        self.referenced = true;
        self.window_left = cfg.reference_window;
        self.window_samples = 1.0;
        self.held = [0; 3];
        if fitting {
            self.fit_reference = self.reference;
            self.last_attitude = self.measured(y, in_range);
            self.integral = Matrix3::zeros();
            self.normal = Symmetric::zeros();
            self.moment = SVector::zeros();
            self.offset_integral = Matrix3x2::zeros();
            self.offset_cross = SMatrix::zeros();
            self.offset_normal = Symmetric::zeros();
            self.offset_moment = Vector2::zeros();
            self.residual_sum = 0.0;
            self.accumulate(y, in_range);
        }
    }

    /// The attitude the kinematics are taken at while fitting: the
    /// corrected measurement, or `a` on a clipped channel.
    pub(super) fn measured(&self, y: &Vector3<f64>, in_range: &[bool; 3]) -> Vector3<f64> {
        Vector3::from_fn(|i, _| {
            if in_range[i] {
                y[i] - self.estimate[i]
            } else {
                self.reference[i]
            }
        })
    }

    /// Which in-range channels of this healthy-period sample lie more than
    /// `OUTLIER_SIGMAS` from the running mean (`y - s_hat - a`, `a`
    /// propagated to this step), its variance `sigma_y^2 (1 + 1/n)` plus
    /// the gyro noise's random walk over the period, `walk`.
    fn mean_outliers(
        &self,
        y: &Vector3<f64>,
        propagated: &Vector3<f64>,
        in_range: &[bool; 3],
        noise: &SensorNoise,
        walk: f64,
    ) -> [bool; 3] {
        let var = noise.attitude.powi(2) * (1.0 + 1.0 / self.window_samples) + walk;
        std::array::from_fn(|i| {
            let z = wrap_angle(y[i] - self.estimate[i] - propagated[i]);
            in_range[i] && outlier(z, var)
        })
    }
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;

    pub(crate) const DT: f64 = 0.01;
    /// The paper scenario's sensors.
    pub(crate) const NOISE: SensorNoise = SensorNoise {
        attitude: 0.05 * crate::angles::DEG,
        gyro: 0.002,
    };

    /// A manoeuvre through the healthy period and beyond: the true attitude
    /// at `t` and the body rates that fly it.
    pub(crate) fn truth(t: f64) -> (Vector3<f64>, Vector3<f64>) {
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
    pub(crate) fn fly(estimate: bool, bias: Vector3<f64>, seconds: f64) -> FaultObserver {
        let mut cfg = crate::presets::composite_default().fault;
        cfg.estimate_gyro_bias = estimate;
        let mut f = FaultObserver::default();
        for k in 0..=(seconds / DT).round() as usize {
            let (x, w) = truth(k as f64 * DT);
            f.update(&cfg, &x, Some(&(w + bias)), &[true; 3], &NOISE, DT);
        }
        f
    }

    /// Flies the manoeuvre with a sensor that steps by `step` at `at` s,
    /// and a gyro with `bias`, for `seconds`.
    pub(crate) fn fly_step(
        step: Vector3<f64>,
        at: f64,
        bias: Vector3<f64>,
        seconds: f64,
    ) -> FaultObserver {
        let mut cfg = crate::presets::composite_default().fault;
        cfg.estimate_gyro_bias = true;
        let mut f = FaultObserver::default();
        for k in 0..=(seconds / DT).round() as usize {
            let t = k as f64 * DT;
            let (x, w) = truth(t);
            let y = if t >= at { x + step } else { x };
            f.update(&cfg, &y, Some(&(w + bias)), &[true; 3], &NOISE, DT);
        }
        f
    }

    #[test]
    fn a_fault_that_steps_inside_the_healthy_period_ends_it_and_is_estimated() {
        let step = Vector3::new(0.14, -0.1, 0.17);
        // Without the check the fit read this step as a bias of about
        // 3 deg/s and the fault estimate grew without bound.
        let f = fly_step(step, 1.5, Vector3::zeros(), 1.6);
        assert!(
            f.bias_fitted && f.window_left <= 0.0,
            "the period ended at the change"
        );
        assert!(f.gyro_bias.amax() < 1e-6, "no bias: {:?}", f.gyro_bias);
        // It then reads as the same step after a whole healthy period.
        let inside = fly_step(step, 1.5, Vector3::zeros(), 20.0);
        let after = fly_step(step, 2.5, Vector3::zeros(), 20.0);
        assert!(
            (inside.estimate - after.estimate).amax() < 1e-6,
            "{:?} vs {:?}",
            inside.estimate,
            after.estimate
        );
        assert!((inside.estimate - step).amax() < 0.1 * step.amax());
    }

    #[test]
    fn a_biased_gyro_is_fitted_on_the_samples_before_the_step() {
        let bias = Vector3::new(0.02, -0.01, 0.005);
        let step = Vector3::new(-0.05, 0.08, 0.0);
        let f = fly_step(step, 1.2, bias, 20.0);
        assert!(
            (f.gyro_bias - bias).amax() < 5e-5,
            "fitted {:?}, true {bias:?}",
            f.gyro_bias
        );
        assert!(
            (f.estimate - step).amax() < 0.1 * step.amax(),
            "{:?}",
            f.estimate
        );
    }

    #[test]
    fn one_wild_sample_is_held_out_and_the_period_goes_on() {
        let mut cfg = crate::presets::composite_default().fault;
        cfg.estimate_gyro_bias = true;
        let (mut f, mut clean) = (FaultObserver::default(), FaultObserver::default());
        for k in 0..=300 {
            let (x, w) = truth(k as f64 * DT);
            let wild = if k == 80 {
                x + Vector3::new(0.3, 0.0, 0.0)
            } else {
                x
            };
            f.update(&cfg, &wild, Some(&w), &[true; 3], &NOISE, DT);
            clean.update(&cfg, &x, Some(&w), &[true; 3], &NOISE, DT);
            if k == 150 {
                assert!(f.window_left > 0.0, "one sample does not end the period");
            }
        }
        assert!((f.reference - clean.reference).amax() < 1e-6);
        assert!((f.estimate - clean.estimate).amax() < 1e-6);
    }

    #[test]
    fn a_step_early_in_the_period_starts_it_again_and_is_taken_as_the_sensors_state() {
        let step = Vector3::new(0.14, -0.1, 0.17);
        let f = fly_step(step, 0.3, Vector3::zeros(), 2.5);
        assert_eq!(f.restarts, 1);
        assert!(f.bias_fitted && f.window_left <= 0.0);
        assert_eq!(f.gyro_bias, Vector3::zeros(), "no bias");
        // The roll offset shows through the manoeuvre's kinematics
        // (`gyro_bias_fit.rs`) and starts the estimate; yaw cannot show.
        assert!(
            (f.estimate[0] - step[0]).abs() < 0.1 * step[0],
            "{:?}",
            f.estimate
        );
        assert!(f.estimate[2].abs() < 1e-3, "{:?}", f.estimate);
        // Too small to show, an early step is the sensor's own state.
        let small = fly_step(step * 0.1, 0.3, Vector3::zeros(), 2.5);
        assert_eq!(small.restarts, 1);
        assert!(small.estimate.amax() < 1e-3, "{:?}", small.estimate);
    }

    /// Gaussian samples from a fixed seed (xorshift and Box-Muller), so the
    /// noisy tests need no generator crate.
    pub(crate) struct Gauss(pub(crate) u64);

    impl Gauss {
        pub(crate) fn uniform(&mut self) -> f64 {
            self.0 ^= self.0 << 13;
            self.0 ^= self.0 >> 7;
            self.0 ^= self.0 << 17;
            ((self.0 >> 11) as f64 + 0.5) / (1u64 << 53) as f64
        }

        pub(crate) fn vector(&mut self, sigma: f64) -> Vector3<f64> {
            Vector3::from_fn(|_, _| {
                let (u, v) = (self.uniform(), self.uniform());
                sigma * (-2.0 * u.ln()).sqrt() * (std::f64::consts::TAU * v).cos()
            })
        }
    }
}
