//! The second-order low-pass filter of INDI's angular-acceleration estimate
//! (Smeur, Chu and de Croon 2016), per axis:
//!
//!     H(s) = w^2 / (s^2 + 2 zeta w s + w^2)
//!     x' = v,   v' = w^2 (u - x) - 2 zeta w v
//!
//! `x` is the filtered signal and `v = s H(s) u` its filtered derivative: on
//! the gyro, `v` is the angular acceleration without a separate
//! differentiator. Discretised by the trapezoidal rule with u held over the
//! step (A-stable: any dt, any w and zeta > 0 decays), the same rule for
//! every signal it filters, so the gyro and the command see one delay.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LowPass {
    pub value: Vector3<f64>,
    pub rate: Vector3<f64>,
    pub primed: bool,
}

impl Default for LowPass {
    fn default() -> Self {
        Self {
            value: Vector3::zeros(),
            rate: Vector3::zeros(),
            primed: false,
        }
    }
}

impl LowPass {
    /// Filters `u` over `dt` (natural frequency `w` per axis, damping
    /// `zeta`); returns (value, rate). Starts at the first sample, at rest.
    pub fn update(
        &mut self,
        u: &Vector3<f64>,
        w: &Vector3<f64>,
        zeta: f64,
        dt: f64,
    ) -> (Vector3<f64>, Vector3<f64>) {
        if !self.primed {
            (self.value, self.rate, self.primed) = (*u, Vector3::zeros(), true);
            return (self.value, self.rate);
        }
        for i in 0..3 {
            let (x, v, w) = (self.value[i], self.rate[i], w[i]);
            let h = 0.5 * dt;
            // (I - h A) s+ = (I + h A) s + 2 h B u, A = [[0, 1], [-w^2, -2 zeta w]].
            let rhs_x = x + h * v;
            let rhs_v = v + h * (w * w * (2.0 * u[i] - x) - 2.0 * zeta * w * v);
            let (a, b, c, d) = (1.0, -h, h * w * w, 1.0 + 2.0 * h * zeta * w);
            let det = a * d - b * c;
            self.value[i] = (d * rhs_x - b * rhs_v) / det;
            self.rate[i] = (a * rhs_v - c * rhs_x) / det;
        }
        (self.value, self.rate)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_rate_of_a_filtered_ramp_is_its_slope() {
        let mut f = LowPass::default();
        let w = Vector3::repeat(40.0);
        let mut out = (Vector3::zeros(), Vector3::zeros());
        for n in 0..300 {
            let t = n as f64 * 0.01;
            out = f.update(&Vector3::new(2.0 * t, -t, 0.5 * t), &w, 0.7, 0.01);
        }
        assert!(
            (out.1 - Vector3::new(2.0, -1.0, 0.5)).norm() < 1e-6,
            "{}",
            out.1
        );
    }

    #[test]
    fn a_step_settles_at_its_value_for_a_step_far_above_the_bandwidth() {
        let mut f = LowPass::default();
        f.update(&Vector3::zeros(), &Vector3::repeat(500.0), 0.5, 0.1);
        let mut out = (Vector3::zeros(), Vector3::zeros());
        for _ in 0..2000 {
            out = f.update(&Vector3::repeat(1.0), &Vector3::repeat(500.0), 0.5, 0.1);
        }
        assert!((out.0 - Vector3::repeat(1.0)).norm() < 1e-9 && out.1.norm() < 1e-6);
    }
}
