//! Command filters: the first-order filter of the virtual control alpha and
//! the second-order differentiator used when reference rates (or, in the
//! baselines, body rates) are not given.
//!
//! Virtual control filter (Farrell et al. 2009):
//!
//!     theta_a alpha' + alpha = alpha0,   alpha(0) = alpha0(0)
//!
//! discretised exactly for alpha0 held over the step; alpha' is then
//! `(alpha0 - alpha)/theta_a` at the new alpha.
//!
//! Differentiator: a critically damped second-order filter of bandwidth wn,
//!
//!     r_f'' = wn^2 (r - r_f) - 2 wn r_f'
//!
//! with r held over the step; with `e = r_f - r` the exact solution is
//! `e(t) = (e0 + (v0 + wn e0) t) exp(-wn t)`,
//! `v(t) = (v0 - wn (v0 + wn e0) t) exp(-wn t)`, so any dt is stable.
//! Angle inputs wrap their yaw error.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::angles::wrap_angle;

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FirstOrderFilter {
    pub value: Vector3<f64>,
    pub primed: bool,
}

impl Default for FirstOrderFilter {
    fn default() -> Self {
        Self {
            value: Vector3::zeros(),
            primed: false,
        }
    }
}

impl FirstOrderFilter {
    /// Filters `target` over `dt`; returns (value, derivative).
    pub fn update(
        &mut self,
        target: &Vector3<f64>,
        time_constant: f64,
        dt: f64,
    ) -> (Vector3<f64>, Vector3<f64>) {
        if !self.primed {
            self.value = *target;
            self.primed = true;
        } else {
            let k = 1.0 - (-dt / time_constant).exp();
            self.value += (target - self.value) * k;
        }
        (self.value, (target - self.value) / time_constant)
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Differentiator {
    pub value: Vector3<f64>,
    pub rate: Vector3<f64>,
    pub primed: bool,
}

impl Default for Differentiator {
    fn default() -> Self {
        Self {
            value: Vector3::zeros(),
            rate: Vector3::zeros(),
            primed: false,
        }
    }
}

impl Differentiator {
    /// Sets the state (when the signal and its rate are known), so that a
    /// later switch to differentiation is bumpless.
    pub fn set(&mut self, value: &Vector3<f64>, rate: &Vector3<f64>) {
        self.value = *value;
        self.rate = *rate;
        self.primed = true;
    }

    /// The rates of a reference angle `r`: `given` when the caller gives
    /// them (the state then follows, so a later step without them is
    /// bumpless), else differentiated at `bandwidth` (yaw wrapped).
    pub fn rates_of(
        &mut self,
        r: &Vector3<f64>,
        given: Option<Vector3<f64>>,
        bandwidth: f64,
        dt: f64,
    ) -> Vector3<f64> {
        match given {
            Some(rates) => {
                self.set(r, &rates);
                rates
            }
            None => self.update(r, bandwidth, dt, true),
        }
    }

    /// Filters `r` over `dt` and returns the estimated rate. `wrap_yaw`
    /// treats component 2 as an angle.
    pub fn update(
        &mut self,
        r: &Vector3<f64>,
        bandwidth: f64,
        dt: f64,
        wrap_yaw: bool,
    ) -> Vector3<f64> {
        if !self.primed {
            self.set(r, &Vector3::zeros());
            return self.rate;
        }
        let decay = (-bandwidth * dt).exp();
        for i in 0..3 {
            let mut e0 = self.value[i] - r[i];
            if wrap_yaw && i == 2 {
                e0 = wrap_angle(e0);
            }
            let v0 = self.rate[i];
            let c = v0 + bandwidth * e0;
            let e = (e0 + c * dt) * decay;
            self.rate[i] = (v0 - bandwidth * c * dt) * decay;
            self.value[i] = if wrap_yaw && i == 2 {
                wrap_angle(r[i] + e)
            } else {
                r[i] + e
            };
        }
        self.rate
    }
}

/// The output filter of each surface's command: critically damped,
/// `f'' = w^2 (u - f) - 2 w f'`, with u held over the step (exact), per
/// axis bandwidth w; a bandwidth of 0 passes the command through.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OutputFilter {
    pub value: Vector3<f64>,
    pub rate: Vector3<f64>,
    pub primed: bool,
}

impl Default for OutputFilter {
    fn default() -> Self {
        Self {
            value: Vector3::zeros(),
            rate: Vector3::zeros(),
            primed: false,
        }
    }
}

impl OutputFilter {
    /// Filters `u` over `dt`; starts at the first command, at rest.
    pub fn update(&mut self, u: &Vector3<f64>, bandwidth: &Vector3<f64>, dt: f64) -> Vector3<f64> {
        if !self.primed {
            self.value = *u;
            self.rate = Vector3::zeros();
            self.primed = true;
            return *u;
        }
        for i in 0..3 {
            if bandwidth[i] > 0.0 {
                (self.value[i], self.rate[i]) = crate::tuning::output_filter_step(
                    self.value[i],
                    self.rate[i],
                    u[i],
                    bandwidth[i],
                    dt,
                );
            } else {
                (self.value[i], self.rate[i]) = (u[i], 0.0);
            }
        }
        self.value
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn differentiator_follows_a_ramp() {
        let mut d = Differentiator::default();
        let mut rate = Vector3::zeros();
        for n in 0..2000 {
            let t = n as f64 * 0.01;
            rate = d.update(&Vector3::new(0.5 * t, -0.2 * t, 0.1 * t), 20.0, 0.01, true);
        }
        // Sampled at the step instants with the input held, the estimate sits
        // 0.3% under the slope at wn dt = 0.2.
        assert!(
            (rate - Vector3::new(0.5, -0.2, 0.1)).norm() < 0.01 * 0.5,
            "{rate}"
        );
    }

    #[test]
    fn first_order_filter_converges() {
        let mut f = FirstOrderFilter::default();
        f.update(&Vector3::zeros(), 0.05, 0.01);
        let target = Vector3::new(1.0, 2.0, 3.0);
        let mut out = (Vector3::zeros(), Vector3::zeros());
        for _ in 0..200 {
            out = f.update(&target, 0.05, 0.01);
        }
        assert!((out.0 - target).norm() < 1e-9 && out.1.norm() < 1e-6);
    }
}
