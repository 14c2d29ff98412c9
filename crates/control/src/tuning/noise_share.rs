//! The noise rule at any control rate. Chatter is counted per second (more
//! than 5 reversals a second on a surface), but the rule bounds the noise of
//! one step's increment. A step whose increment passes the reversal
//! threshold is, for Gaussian noise of spread `sigma`, one with probability
//!
//!     p(share) = 2 Phi(-1 / share),    share = sigma / threshold,
//!
//! so the same share reverses `f p(share)` times a second at a control
//! rate `f`: five times as often at 500 Hz as at 100 Hz, where `NOISE_SHARE`
//! was measured. The share at the period `T` keeps that count:
//!
//!     p(share_T) / T = p(NOISE_SHARE) / T_ref,    T_ref = 1 / 100 Hz.

use super::NOISE_SHARE;

/// The control period `NOISE_SHARE` was measured at, s.
pub const NOISE_SHARE_PERIOD: f64 = 0.01;

/// The noise share at the control period `period` (s, finite and > 0: the
/// derivation calls it after validating the period): `NOISE_SHARE` at 100
/// Hz exactly, less at faster rates, more at slower ones, at most 1.
pub fn noise_share(period: f64) -> f64 {
    debug_assert!(period.is_finite() && period > 0.0, "period {period}");
    // One-sided tail `Phi(-z)`; the two sides' factor 2 cancels.
    let tail = |z: f64| 0.5 * libm::erfc(z / std::f64::consts::SQRT_2);
    let z_ref = 1.0 / NOISE_SHARE;
    let target = tail(z_ref) * period / NOISE_SHARE_PERIOD;
    // Newton on the tail from the reference point: the tail is convex and
    // falling, so from a slower rate's first step (which overshoots below
    // the root) the steps climb to it, from a faster rate's they descend;
    // at the reference period the first step is exactly zero.
    let mut z = z_ref;
    for _ in 0..50 {
        let density = (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt();
        let step = (tail(z) - target) / density;
        if step == 0.0 || !step.is_finite() {
            break;
        }
        // Slower than about 1.3 Hz the share would pass 1 (a step's spread
        // of a whole threshold): it is held there.
        z = (z + step).max(1.0);
        if step.abs() < 1e-12 * z {
            break;
        }
    }
    if z == z_ref { NOISE_SHARE } else { 1.0 / z }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_share_is_the_measured_one_at_100_hz_and_keeps_the_count_per_second() {
        assert_eq!(noise_share(NOISE_SHARE_PERIOD), NOISE_SHARE);
        let tail = |share: f64| libm::erfc(1.0 / share / std::f64::consts::SQRT_2);
        for hz in [20.0, 50.0, 200.0, 500.0, 1000.0] {
            let share = noise_share(1.0 / hz);
            let per_second = hz * tail(share);
            let reference = tail(NOISE_SHARE) / NOISE_SHARE_PERIOD;
            assert!(
                (per_second / reference - 1.0).abs() < 1e-9,
                "{hz} Hz: share {share}, {per_second} against {reference} a second"
            );
            assert_eq!(share < NOISE_SHARE, hz > 100.0, "{hz} Hz: {share}");
        }
    }

    #[test]
    fn very_slow_rates_are_bounded_by_one_threshold() {
        assert_eq!(noise_share(10.0), 1.0);
        assert!(noise_share(0.1) < 1.0);
    }
}
