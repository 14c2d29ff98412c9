//! Configuration of the INDI controller (`indi.rs`): its outer-loop gains,
//! the angular-acceleration filter, the vehicle model it inverts, and the
//! bandwidths its gains derive from (`tuning/indi.rs`).

use serde::{Deserialize, Serialize};

use crate::config::{Axes, EffectivenessMatrix, SurfaceLimits, YawMode};
use crate::tuning::ObserverBandwidth;

/// INDI's loops as bandwidths, rad/s per axis, and the G error they must
/// be safe for; `derive_indi` turns them into the gains below:
///
/// | loop | gain |
/// |---|---|
/// | attitude | `attitude_gain = attitude` |
/// | rate | `rate_gain = rate` |
/// | angular-acceleration filter | `filter = filter` |
///
/// An axis whose filter the control rate cannot carry runs all three
/// slower by one factor, so the ratios are kept (see `tuning/indi.rs`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct IndiBandwidths {
    /// Off: the gains are used as given.
    pub enabled: bool,
    pub attitude: Axes,
    pub rate: Axes,
    pub filter: ObserverBandwidth,
    /// The gains stay stable for a true effectiveness within
    /// `[1 / model_error, model_error]` times the nominal, per axis.
    pub model_error: f64,
}

/// Incremental nonlinear dynamic inversion on the gyro's angular acceleration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct IndiConfig {
    pub surfaces: SurfaceLimits,
    /// Largest accepted time step, s.
    pub max_dt: f64,
    /// Nominal control period, s: the step the gains are derived and checked for.
    pub control_period: f64,
    #[serde(default)]
    pub yaw_mode: YawMode,
    /// Whether the vehicle has a rate gyro. INDI takes its angular
    /// acceleration from the gyro, so `false` is refused (field `gyro`),
    /// as is every step without gyro rates.
    pub gyro: bool,
    pub bandwidths: IndiBandwidths,
    /// Attitude loop Ka, 1/s: Euler-rate demand per rad of attitude error.
    pub attitude_gain: Axes,
    /// Rate loop Kr, 1/s: angular-acceleration demand per rad/s of rate error.
    pub rate_gain: Axes,
    /// The second-order low-pass `w^2 / (s^2 + 2 zeta w s + w^2)` on the
    /// gyro (its rate state is the angular-acceleration estimate) and on
    /// the applied command (synchronisation).
    pub filter: ObserverBandwidth,
    /// Nominal G at `trim_airspeed`, scaled by (V / V_trim)^2 when airspeed is given.
    pub effectiveness: EffectivenessMatrix,
    pub trim_airspeed: f64,
    /// Bandwidth of the filter that differentiates the reference when its
    /// rates are not given, rad/s.
    pub reference_filter_bandwidth: f64,
}
