//! Control-effectiveness estimate G_hat (full 3x3): learned online by
//! excitation-gated least squares, kept in a set around the nominal.
//!
//! The plant is `x2' = f2 + G sat(u) + d2`. G_hat starts from the configured
//! nominal matrix N at the trim airspeed and scales with dynamic pressure:
//!
//!     G_hat(V) = (V / V_trim)^2 Theta,   Theta(0) = N    (scale 1 without airspeed)
//!
//! **Regression.** In closed loop the command mostly answers the disturbance
//! (u ~ -G^-1 d), so a plain regression of acceleration on command sees
//! "the command does nothing" and drives Theta to zero. Increments of
//! filtered signals (Smeur, Chu and de Croon, JGCD 2016) keep only what
//! changes within a step, where a slow disturbance contributes little; the
//! rate damping, which does change with the command, is regressed alongside
//! (without it the estimate of a roll axis damped at 20/s would be biased
//! low by the ratio w^2 / (w^2 + 20^2) at manoeuvre frequency w):
//!
//!     y   = (a_f(k) - a_f(k-1)) / dt                      a_f: filtered angular acceleration
//!     phi = [ s (u_f(k) - u_f(k-1)) / dt ; (w_f(k) - w_f(k-1)) / dt ]
//!     y   = [Theta A] phi + noise                          A: rate coefficients
//!
//! with u_f, w_f, a_f from one critically damped second-order filter of the
//! applied command and of the gyro (`regression_bandwidth`), s = (V/V_trim)^2.
//! Recursive least squares with forgetting (Ioannou and Sun, ch. 4):
//!
//!     k = P phi / (lambda + phi^T P phi),  P = (P - k phi^T P) / lambda,  [Theta A] += e k^T
//!
//! runs only on steps with excitation (`|phi_u| >= excitation`: the
//! filtered command moved) and a prediction error `e` outside the dead
//! zone; forgetting `lambda = e^(-dt / forgetting_time)` applies only then,
//! so P does not wind up while nothing is learned. Without gyro rates the
//! estimate is held.
//!
//! **Projection** onto the set S (Lavretsky and Wise's convex-set
//! projection, here applied after each update):
//!
//!     D = diag(|N_ii|)
//!     sign(Theta_ii) = sign(N_ii),  min_scale |N_ii| <= |Theta_ii| <= max_scale |N_ii|
//!     |row_i(D^-1 (Theta - N))| <= radius       for each axis i
//!     sigma_min(D^-1 Theta) >= min_singular
//!
//! The diagonal is clamped into its interval, then each row is pulled
//! radially toward N's onto its ball (which keeps the diagonal interval, a
//! convex set holding N); an update whose result has a singular value below
//! the floor is rejected. One ball per axis, so that every axis may be off
//! by the same factor at once (4x on all three is a distance of 3 per row,
//! 5.2 for the matrix). S admits couplings the nominal lacks and magnitude
//! errors from 1/min_scale to max_scale, and G_hat^-1 always exists.

use nalgebra::{Matrix3, SMatrix, Vector3};
use serde::{Deserialize, Serialize};

use crate::angles::wrap_angle;
use crate::config::EffectivenessConfig;
use crate::symmetric::Symmetric;
use crate::tuning::output_filter_step;

/// Regressors: command (3), rates (3), attitude (3) increments.
const P: usize = 9;
type Covariance = SMatrix<f64, P, P>;
/// The covariance as a session keeps it: its upper triangle.
type StoredCovariance = Symmetric<P, { P * (P + 1) / 2 }>;
type Regressor = SMatrix<f64, P, 1>;

/// Largest magnitude a rate coefficient (1/s) and an attitude coefficient
/// (1/s^2) may take.
const MAX_RATE_COEFFICIENT: f64 = 500.0;
const MAX_STIFFNESS: f64 = 5000.0;
/// Iterations the singular values of a 3x3 may take (a finite one takes a few).
const SVD_ITERATIONS: usize = 1_000;

/// The second-order filters of one 3-vector signal and their last output.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
struct Filtered {
    value: Vector3<f64>,
    rate: Vector3<f64>,
}

impl Filtered {
    fn start(x: &Vector3<f64>) -> Self {
        Self {
            value: *x,
            rate: Vector3::zeros(),
        }
    }

    fn update(&mut self, x: &Vector3<f64>, w: f64, dt: f64) {
        for i in 0..3 {
            (self.value[i], self.rate[i]) =
                output_filter_step(self.value[i], self.rate[i], x[i], w, dt);
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Effectiveness {
    /// Theta: the estimate at the trim airspeed.
    pub at_trim: Matrix3<f64>,
    /// A, K: the regression's rate and attitude coefficients.
    rates: Matrix3<f64>,
    attitude: Matrix3<f64>,
    covariance: StoredCovariance,
    command: Filtered,
    gyro: Filtered,
    angles: Filtered,
    /// Whether the filters hold samples of an unbroken gyro sequence.
    primed: bool,
}

/// The set S of the module docs, for a nominal N.
pub(crate) struct Admissible<'a> {
    cfg: &'a EffectivenessConfig,
    nominal: Matrix3<f64>,
    scale: Vector3<f64>,
}

impl<'a> Admissible<'a> {
    pub(crate) fn new(cfg: &'a EffectivenessConfig) -> Self {
        let nominal = cfg.nominal.matrix();
        Self {
            cfg,
            scale: Vector3::from_fn(|i, _| nominal[(i, i)].abs()),
            nominal,
        }
    }

    fn normalised(&self, m: &Matrix3<f64>) -> Matrix3<f64> {
        Matrix3::from_fn(|i, j| m[(i, j)] / self.scale[i])
    }

    /// Theta projected onto the convex part of S (diagonal interval and
    /// ball); `None` when the result falls below the singular-value floor.
    pub(crate) fn project(&self, theta: &Matrix3<f64>) -> Option<Matrix3<f64>> {
        let c = self.cfg;
        let mut t = *theta;
        for i in 0..3 {
            let n = self.nominal[(i, i)];
            let magnitude =
                (t[(i, i)] * n.signum()).clamp(c.min_scale * n.abs(), c.max_scale * n.abs());
            t[(i, i)] = magnitude * n.signum();
        }
        let deviation = self.normalised(&(t - self.nominal));
        for i in 0..3 {
            let distance = deviation.row(i).norm();
            if distance > c.radius {
                let row =
                    self.nominal.row(i) + (t.row(i) - self.nominal.row(i)) * (c.radius / distance);
                t.set_row(i, &row);
            }
        }
        self.contains(&t).then_some(t)
    }

    /// Whether Theta lies in S (with a little slack for rounding).
    pub(crate) fn contains(&self, theta: &Matrix3<f64>) -> bool {
        let c = self.cfg;
        let diagonal = (0..3).all(|i| {
            let n = self.nominal[(i, i)];
            let m = theta[(i, i)] * n.signum();
            m >= c.min_scale * n.abs() * (1.0 - 1e-9) && m <= c.max_scale * n.abs() * (1.0 + 1e-9)
        });
        let normalised = self.normalised(theta);
        let deviation = self.normalised(&(theta - self.nominal));
        let ball = (0..3).all(|i| deviation.row(i).norm() <= c.radius * (1.0 + 1e-9));
        // Bounded: nalgebra's `singular_values` iterates until convergence,
        // which a non-finite matrix never reaches.
        let singular = normalised
            .try_svd(false, false, f64::EPSILON, SVD_ITERATIONS)
            .is_some_and(|svd| svd.singular_values.min() >= c.min_singular * (1.0 - 1e-9));
        diagonal && ball && singular
    }
}

/// Whether `theta` (G_hat at the trim airspeed) lies in the set the
/// adaptation keeps it in for `cfg` (see the module docs).
pub fn admissible(cfg: &EffectivenessConfig, theta: &Matrix3<f64>) -> bool {
    Admissible::new(cfg).contains(theta)
}

impl Effectiveness {
    pub fn new(cfg: &EffectivenessConfig, control_period: f64) -> Self {
        // Prior information: `1 / gamma` seconds of regressors at the excitation level.
        let p_command = cfg.gamma * control_period / cfg.excitation.powi(2).max(1e-12);
        // The rate coefficients are unknown a priori (weak prior).
        let p_rates = p_command * 1e2;
        let mut covariance = Covariance::zeros();
        for i in 0..3 {
            covariance[(i, i)] = p_command;
            covariance[(i + 3, i + 3)] = p_rates;
            covariance[(i + 6, i + 6)] = p_rates;
        }
        Self {
            at_trim: cfg.nominal.matrix(),
            rates: Matrix3::zeros(),
            attitude: Matrix3::zeros(),
            covariance: StoredCovariance::from_matrix(&covariance),
            command: Filtered::start(&Vector3::zeros()),
            gyro: Filtered::start(&Vector3::zeros()),
            angles: Filtered::start(&Vector3::zeros()),
            primed: false,
        }
    }

    /// G_hat at the given dynamic-pressure scale.
    pub fn current(&self, scale: f64) -> Matrix3<f64> {
        self.at_trim * scale
    }

    /// One regression step with the command `sat_u` that acted over the
    /// past `dt`, the gyro sample `gyro` and attitude estimate `x1` at its
    /// end, and the angular acceleration of the reference that commanded it
    /// (`reference_acceleration`, rad/s^2): the excitation.
    #[allow(clippy::too_many_arguments)]
    pub fn adapt(
        &mut self,
        cfg: &EffectivenessConfig,
        sat_u: &Vector3<f64>,
        gyro: Option<&Vector3<f64>>,
        x1: &Vector3<f64>,
        reference_acceleration: f64,
        scale: f64,
        dt: f64,
    ) {
        let Some(w) = gyro else {
            self.primed = false;
            return;
        };
        if !cfg.adaptation_enabled {
            return;
        }
        let bandwidth = cfg.regression_bandwidth;
        // Yaw unwrapped against the filter's own state.
        let mut x1 = *x1;
        if self.primed {
            x1[2] = self.angles.value[2] + wrap_angle(x1[2] - self.angles.value[2]);
        }
        if !self.primed {
            self.command = Filtered::start(sat_u);
            self.gyro = Filtered::start(w);
            self.angles = Filtered::start(&x1);
            self.primed = true;
            return;
        }
        let (command0, gyro0, angles0) = (self.command, self.gyro, self.angles);
        self.command.update(sat_u, bandwidth, dt);
        self.gyro.update(w, bandwidth, dt);
        self.angles.update(&x1, bandwidth, dt);
        let du = (self.command.value - command0.value) * (scale / dt);
        let dw = (self.gyro.value - gyro0.value) / dt;
        let dx = (self.angles.value - angles0.value) / dt;
        let y = (self.gyro.rate - gyro0.rate) / dt;
        // Only a commanded manoeuvre excites the command independently of the
        // disturbance: a command that answers a disturbance (u = -G^-1 d)
        // would teach "the surfaces do nothing".
        if reference_acceleration < cfg.excitation {
            return;
        }
        let phi = Regressor::from_fn(|k, _| match k {
            0..3 => du[k],
            3..6 => dw[k - 3],
            _ => dx[k - 6],
        });
        let prediction = self.at_trim * du + self.rates * dw + self.attitude * dx;
        let error = y - prediction;
        if error.norm() <= cfg.dead_zone {
            return;
        }
        let lambda = (-dt / cfg.forgetting_time).exp();
        let p = self.covariance.matrix();
        let p_phi = p * phi;
        let gain = p_phi / (lambda + (phi.transpose() * p_phi)[0]);
        let covariance = (p - gain * p_phi.transpose()) / lambda;
        let mut theta = self.at_trim;
        let mut rates = self.rates;
        let mut attitude = self.attitude;
        for i in 0..3 {
            for j in 0..3 {
                theta[(i, j)] += error[i] * gain[j];
                rates[(i, j)] += error[i] * gain[j + 3];
                attitude[(i, j)] += error[i] * gain[j + 6];
            }
        }
        let Some(theta) = Admissible::new(cfg).project(&theta) else {
            return;
        };
        self.at_trim = theta;
        let bound = |m: Matrix3<f64>, b: f64| m.map(|a| a.clamp(-b, b));
        self.rates = bound(rates, MAX_RATE_COEFFICIENT);
        self.attitude = bound(attitude, MAX_STIFFNESS);
        // Bounded covariance: forgetting stops adding information once P has
        // grown back to its prior.
        if covariance.trace() <= Self::new(cfg, dt).covariance.matrix().trace() * 10.0 {
            self.covariance =
                StoredCovariance::from_matrix(&((covariance + covariance.transpose()) * 0.5));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::presets::composite_default;

    #[test]
    fn the_projection_always_lands_in_the_set_and_keeps_what_is_in_it() {
        let cfg = composite_default().effectiveness;
        let set = Admissible::new(&cfg);
        let n = cfg.nominal.matrix();
        assert!(set.contains(&n));
        // 4x errors and a coupling the nominal lacks are admissible.
        let mut coupled = n;
        coupled[(0, 2)] = 0.6 * n[(0, 0)];
        for m in [n * 4.0, n * 0.25, coupled] {
            assert!(set.contains(&m), "{m}");
            assert_eq!(set.project(&m), Some(m));
        }
        let mut seed = 7u64;
        let mut next = move || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for _ in 0..2000 {
            let m = n + Matrix3::from_fn(|_, _| 400.0 * next());
            if let Some(p) = set.project(&m) {
                assert!(set.contains(&p), "{m} -> {p}");
            }
        }
        // A diagonal of the wrong sign is pulled back to its interval.
        let mut flipped = n;
        flipped[(1, 1)] = -n[(1, 1)];
        let p = set.project(&flipped).expect("admissible after projection");
        assert!(p[(1, 1)] * n[(1, 1)] > 0.0);
    }
}
