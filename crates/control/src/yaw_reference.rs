//! The yaw reference a controller tracks, by its session's yaw mode:
//!
//!     track:        psi_r = psi_d
//!     coordinated:  psi_r = psi_d + turn,  turn' = g tan(phi_d) / V
//!
//! In coordinated mode the yaw reference follows the turn rate of a level
//! coordinated turn at the commanded bank (V the airspeed given at the step,
//! else the trim airspeed; |phi_d| limited to 80 deg as PX4 does), integrated
//! by the trapezoidal rule from the session's first step. A vehicle whose
//! path turns with its bank then holds no sideslip: its nose follows the
//! path instead of a fixed heading. The given yaw reference is an offset on
//! top, and its rate (when given) gains the turn rate.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::angles::wrap_angle;
use crate::config::YawMode;
use crate::step::StepInput;

/// Standard gravity, m/s^2.
pub const GRAVITY: f64 = 9.80665;
/// The largest |bank| a turn rate is computed for (PX4's limit).
pub const MAX_COORDINATION_ROLL: f64 = 80.0 * std::f64::consts::PI / 180.0;

/// The turn rate of a level coordinated turn at bank `phi`, airspeed `v`, rad/s.
pub fn coordinated_turn_rate(phi: f64, v: f64) -> f64 {
    GRAVITY
        * phi
            .clamp(-MAX_COORDINATION_ROLL, MAX_COORDINATION_ROLL)
            .tan()
        / v
}

#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct YawReference {
    /// The turn integrated so far, rad, and the turn rate at the last step.
    turn: f64,
    rate: f64,
    started: bool,
}

impl YawReference {
    /// The reference and reference rates to track at this step.
    pub fn apply(
        &mut self,
        mode: YawMode,
        input: &StepInput,
        trim_airspeed: f64,
    ) -> (Vector3<f64>, Option<Vector3<f64>>) {
        if mode == YawMode::Track {
            return (input.reference, input.reference_rates);
        }
        let v = input.airspeed.unwrap_or(trim_airspeed);
        let rate = coordinated_turn_rate(input.reference[0], v);
        if self.started {
            self.turn = wrap_angle(self.turn + 0.5 * (self.rate + rate) * input.dt);
        }
        self.started = true;
        self.rate = rate;
        let mut reference = input.reference;
        reference[2] = wrap_angle(reference[2] + self.turn);
        let rates = input.reference_rates.map(|mut r| {
            r[2] += rate;
            r
        });
        (reference, rates)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_steady_bank_turns_the_reference_at_the_coordinated_rate() {
        let mut y = YawReference::default();
        let phi = 20f64.to_radians();
        let mut input = StepInput {
            dt: 0.01,
            attitude: Vector3::zeros(),
            gyro: None,
            airspeed: Some(25.0),
            reference: Vector3::new(phi, 0.0, 0.1),
            reference_rates: Some(Vector3::zeros()),
        };
        let mut last = (Vector3::zeros(), None);
        for _ in 0..101 {
            last = y.apply(YawMode::Coordinated, &input, 25.0);
        }
        let rate = GRAVITY * phi.tan() / 25.0;
        assert!(
            (last.0[2] - (0.1 + rate * 1.0)).abs() < 1e-9,
            "{}",
            last.0[2]
        );
        assert!((last.1.unwrap()[2] - rate).abs() < 1e-12);
        input.reference[0] = 0.0;
        assert_eq!(
            YawReference::default()
                .apply(YawMode::Track, &input, 25.0)
                .0,
            input.reference
        );
    }
}
