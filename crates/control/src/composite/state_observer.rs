//! RBFNN state observer (Luenberger form), driven by the applied input sat(u).
//!
//!     y_c   = y - s_hat
//!     ytil  = wrap(y_c - x1_hat) on channels in range; on a clipped channel
//!             with a gyro only an estimate well inside the bound is
//!             corrected, without one the channel reads past its bound
//!             (see `Clipped`)
//!     x1_hat' = A1 W1^T phi + g1(x1_hat) x2_hat + d1_hat + C1 ytil
//!     x2_hat' = A2 W2^T phi + G_hat sat(u) + d2_hat + C2 ytil + L (w - x2_hat)
//!
//! (the L term only when a gyro sample w is given). Driving the observer by
//! u instead of sat(u) would pass the windup through the estimates. The
//! injections C1 ytil and L (w - x2_hat) are discretised exactly, so they stay
//! stable for any dt; the model terms are held over the step (Euler).

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::angles::{DEG, wrap_angle};
use crate::config::{SensorRange, StateObserverConfig};

fn exact_gain(k: &Vector3<f64>, dt: f64) -> Vector3<f64> {
    k.map(|k| 1.0 - (-k * dt).exp())
}

/// What a clipped channel says to the observer. A measurement at its range
/// bound says only that the truth is beyond the bound; each variant carries
/// how far to trust that.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum Clipped {
    /// With a gyro the prediction is accurate while clipped, and the frozen
    /// fault estimate would bias a tight bound: only an estimate more than
    /// `inside` within the range is pulled back to the bound (one that
    /// lagged the aircraft past the bound would otherwise hold it there,
    /// unseen); otherwise the estimate is predicted only.
    Predicted { inside: f64 },
    /// Without a gyro prediction alone drifts: the channel is read as a
    /// measurement past its bound, from both sides: `beyond` at once, and
    /// `growth` more for every second it stays clipped, up to `most`. An
    /// estimate held at the bound itself lets a reference near the bound
    /// look met while the aircraft runs past it unseen; read beyond it, the
    /// controller brings the aircraft back to where its sensor sees it, and
    /// the longer that takes the harder it pushes, as an integral would.
    /// One-sided, the rate estimate would carry the attitude estimate on past
    /// the bound unchecked (measured: 8 deg beyond, the truth at the bound).
    Beyond { beyond: f64, growth: f64, most: f64 },
}

impl Clipped {
    /// The rule for a step with (`gyro`) or without gyro rates.
    pub(crate) fn for_step(gyro: bool) -> Self {
        match gyro {
            true => Self::Predicted {
                inside: CLIPPED_MARGIN,
            },
            false => Self::Beyond {
                beyond: BEYOND_BOUND,
                growth: BEYOND_GROWTH,
                most: BEYOND_MOST,
            },
        }
    }

    /// The injection error of a channel clipped at its upper bound for `t`
    /// seconds whose unclipped error would be `e` (the lower bound mirrors it).
    fn at_upper(self, e: f64, t: f64) -> f64 {
        match self {
            Self::Predicted { inside } => (e - inside).max(0.0),
            Self::Beyond {
                beyond,
                growth,
                most,
            } => e + (beyond + growth * t).min(most),
        }
    }
}

/// The injection error `ytil = y - s_hat - x1_hat` (yaw wrapped); a clipped
/// channel's as `clipped` says, for the time `clipped_for` it has been clipped.
pub(crate) fn innovation(
    range: &SensorRange,
    y: &Vector3<f64>,
    s_hat: &Vector3<f64>,
    x1_hat: &Vector3<f64>,
    clipped: Clipped,
    clipped_for: &Vector3<f64>,
) -> Vector3<f64> {
    let ranges = [range.roll, range.pitch, range.yaw];
    Vector3::from_fn(|i, _| {
        let e = wrap_angle(y[i] - s_hat[i] - x1_hat[i]);
        match ranges[i] {
            Some(r) if y[i] >= r.max => clipped.at_upper(e, clipped_for[i]),
            Some(r) if y[i] <= r.min => -clipped.at_upper(-e, clipped_for[i]),
            _ => e,
        }
    })
}

/// How far inside a clipped bound a gyro-predicted estimate may be before
/// the bound corrects it, rad (1 deg: above the error of a frozen fault
/// estimate on the paper scenario's clipped roll channel, 0.9 deg).
const CLIPPED_MARGIN: f64 = 1.0 * DEG;

/// How far past its bound a clipped channel reads without a gyro: at once
/// (rad), more per second clipped (rad/s), and at most (rad). Measured on
/// JSBSim's DHC-6 without a gyro over five turbulence seeds, each with the
/// drift and without: the estimate held at the bound was lost on eight of
/// the ten runs, 1 deg at once on two (one seed's spiral, which a constant
/// offset only slowed), 1 deg growing by 10 deg/s up to 10 deg on none;
/// `simulate --no-gyro` on every airframe file moves by at most 0.2 deg with
/// the growth. 3 deg at once already saturates the heavy Aerosonde on 8% of
/// its steps (docs/controller.md, "Clipped channels").
const BEYOND_BOUND: f64 = 1.0 * DEG;
const BEYOND_GROWTH: f64 = 10.0 * DEG;
const BEYOND_MOST: f64 = 10.0 * DEG;

/// Model terms acting over one observer step.
pub(crate) struct ObserverDrive<'a> {
    pub g1: &'a Matrix3<f64>,
    /// A1 W1^T phi and A2 W2^T phi.
    pub nn1: &'a Vector3<f64>,
    pub nn2: &'a Vector3<f64>,
    pub d1_hat: &'a Vector3<f64>,
    pub d2_hat: &'a Vector3<f64>,
    /// G_hat sat(u).
    pub control: &'a Vector3<f64>,
    pub ytil: &'a Vector3<f64>,
    pub gyro: Option<&'a Vector3<f64>>,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub(crate) struct StateObserver {
    pub x1_hat: Vector3<f64>,
    pub x2_hat: Vector3<f64>,
    /// How long each channel has been clipped, s (0 while in range).
    #[serde(default)]
    pub clipped_for: Vector3<f64>,
}

impl Default for StateObserver {
    fn default() -> Self {
        Self {
            x1_hat: Vector3::zeros(),
            x2_hat: Vector3::zeros(),
            clipped_for: Vector3::zeros(),
        }
    }
}

impl StateObserver {
    pub(crate) fn update(&mut self, cfg: &StateObserverConfig, drive: &ObserverDrive<'_>, dt: f64) {
        let x1_rate = drive.g1 * self.x2_hat + drive.nn1 + drive.d1_hat;
        let x2_rate =
            drive.nn2 + drive.control + drive.d2_hat + cfg.c2.vector().component_mul(drive.ytil);
        let mut x1 =
            self.x1_hat + x1_rate * dt + exact_gain(&cfg.c1.vector(), dt).component_mul(drive.ytil);
        x1[2] = wrap_angle(x1[2]);
        let mut x2 = self.x2_hat + x2_rate * dt;
        if let Some(w) = drive.gyro {
            x2 += exact_gain(&cfg.gyro_gain.vector(), dt).component_mul(&(w - self.x2_hat));
        }
        self.x1_hat = x1;
        self.x2_hat = x2;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Range;

    fn roll_range() -> SensorRange {
        SensorRange {
            roll: Some(Range {
                min: -22.0 * DEG,
                max: 22.0 * DEG,
            }),
            pitch: None,
            yaw: None,
        }
    }

    /// The roll innovation for a measurement `y` and an estimate `x`, deg,
    /// the channel clipped for `t` s if at a bound.
    fn roll_after(y: f64, x: f64, clipped: Clipped, t: f64) -> f64 {
        let at = |v: f64| Vector3::new(v * DEG, 0.0, 0.0);
        let since = Vector3::new(t, 0.0, 0.0);
        innovation(
            &roll_range(),
            &at(y),
            &Vector3::zeros(),
            &at(x),
            clipped,
            &since,
        )[0] / DEG
    }

    fn roll(y: f64, x: f64, clipped: Clipped) -> f64 {
        roll_after(y, x, clipped, 0.0)
    }

    #[test]
    fn in_range_the_innovation_is_the_error_whatever_the_gyro() {
        for gyro in [true, false] {
            let c = Clipped::for_step(gyro);
            assert!((roll(10.0, 8.0, c) - 2.0).abs() < 1e-9);
            assert!((roll(-10.0, -7.0, c) + 3.0).abs() < 1e-9);
        }
    }

    #[test]
    fn with_a_gyro_a_clipped_channel_only_catches_an_estimate_well_inside() {
        let c = Clipped::for_step(true);
        assert_eq!(roll(22.0, 21.5, c), 0.0);
        assert_eq!(roll(22.0, 30.0, c), 0.0);
        assert!((roll(22.0, 19.0, c) - 2.0).abs() < 1e-9);
        assert!((roll(-22.0, -19.0, c) + 2.0).abs() < 1e-9);
        assert_eq!(roll(-22.0, -30.0, c), 0.0);
    }

    #[test]
    fn without_a_gyro_a_clipped_channel_reads_beyond_its_bound() {
        let c = Clipped::for_step(false);
        let beyond = BEYOND_BOUND / DEG;
        // An estimate at the bound is pushed past it, one far past it pulled back.
        assert!((roll(22.0, 22.0, c) - beyond).abs() < 1e-9);
        assert!((roll(22.0, 30.0, c) - (beyond - 8.0)).abs() < 1e-9);
        assert!((roll(22.0, 22.0 + beyond, c)).abs() < 1e-9);
        assert!((roll(-22.0, -22.0, c) + beyond).abs() < 1e-9);
        assert!((roll(-22.0, -30.0, c) - (8.0 - beyond)).abs() < 1e-9);
        // The longer it stays clipped, the further beyond, up to the most.
        let (growth, most) = (BEYOND_GROWTH / DEG, BEYOND_MOST / DEG);
        assert!((roll_after(22.0, 22.0, c, 0.5) - (beyond + 0.5 * growth)).abs() < 1e-9);
        assert!((roll_after(22.0, 22.0, c, 60.0) - most).abs() < 1e-9);
        assert!((roll_after(-22.0, -22.0, c, 60.0) + most).abs() < 1e-9);
        // With a gyro the time clipped changes nothing.
        let g = Clipped::for_step(true);
        assert_eq!(roll_after(22.0, 19.0, g, 60.0), roll(22.0, 19.0, g));
    }
}
