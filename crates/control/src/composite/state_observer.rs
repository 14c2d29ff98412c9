//! RBFNN state observer (Luenberger form), driven by the applied input sat(u).
//!
//!     y_c   = y - s_hat
//!     ytil  = wrap(y_c - x1_hat) on channels in range; on a clipped channel
//!             only its one-sided part (max(ytil, 0) at the upper bound,
//!             min(ytil, 0) at the lower) without a gyro, nothing with one
//!             (see `innovation`)
//!     x1_hat' = A1 W1^T phi + g1(x1_hat) x2_hat + d1_hat + C1 ytil
//!     x2_hat' = A2 W2^T phi + G_hat sat(u) + d2_hat + C2 ytil + L (w - x2_hat)
//!
//! (the L term only when a gyro sample w is given). Driving the observer by
//! u instead of sat(u) would pass the windup through the estimates. The
//! injections C1 ytil and L (w - x2_hat) are discretised exactly, so they stay
//! stable for any dt; the model terms are held over the step (Euler).

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::angles::wrap_angle;
use crate::config::{SensorRange, StateObserverConfig};

fn exact_gain(k: &Vector3<f64>, dt: f64) -> Vector3<f64> {
    k.map(|k| 1.0 - (-k * dt).exp())
}

/// The injection error `ytil = y - s_hat - x1_hat` (yaw wrapped). A clipped
/// channel says only that the true value is beyond its bound: it corrects
/// the estimate one-sidedly, when the estimate is on the wrong side of the
/// bound by more than `margin`, and not at all otherwise (the estimate is
/// then predicted only).
///
/// Without a gyro prediction alone drifts and the one-sided bound is all
/// there is (`margin = 0`). With one the prediction is accurate while
/// clipped, and the frozen fault estimate would bias a tight bound, so the
/// bound only catches an estimate that is well inside the range while the
/// truth is beyond it (`margin = CLIPPED_MARGIN`): one that lagged the
/// aircraft past the bound would otherwise hold it there, unseen.
pub(crate) fn innovation(
    range: &SensorRange,
    y: &Vector3<f64>,
    s_hat: &Vector3<f64>,
    x1_hat: &Vector3<f64>,
    margin: f64,
) -> Vector3<f64> {
    let ranges = [range.roll, range.pitch, range.yaw];
    Vector3::from_fn(|i, _| {
        let e = wrap_angle(y[i] - s_hat[i] - x1_hat[i]);
        match ranges[i] {
            Some(r) if y[i] >= r.max => (e - margin).max(0.0),
            Some(r) if y[i] <= r.min => (e + margin).min(0.0),
            _ => e,
        }
    })
}

/// How far inside a clipped bound a gyro-predicted estimate may be before
/// the bound corrects it, rad (1 deg: above the error of a frozen fault
/// estimate on the paper scenario's clipped roll channel, 0.9 deg).
pub(crate) const CLIPPED_MARGIN: f64 = 1.0 * std::f64::consts::PI / 180.0;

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
}

impl Default for StateObserver {
    fn default() -> Self {
        Self {
            x1_hat: Vector3::zeros(),
            x2_hat: Vector3::zeros(),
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
