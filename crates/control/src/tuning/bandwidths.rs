//! The composite controller's loops as bandwidths: the preset's description
//! of what each loop should do, from which `derive_composite` makes the gains.

use serde::{Deserialize, Serialize};

use crate::config::Axes;

/// A second-order loop `s^2 + 2 zeta w s + w^2`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ObserverBandwidth {
    /// Natural frequency w, rad/s, per axis.
    pub bandwidth: Axes,
    pub damping: f64,
}

/// Closed-loop bandwidths (rad/s) per loop and axis, the G error and sensor
/// noise the gains must be safe for. Each gain is its loop's bandwidth:
///
/// | loop | gain |
/// |---|---|
/// | attitude | `Ke1 = attitude` |
/// | rate | `Ke2 = rate` |
/// | rate estimate, with a gyro | `L = gyro` |
/// | attitude estimate, with a gyro | `C1 = 2 zeta w`, `C2 = w^2` (`observer`) |
/// | attitude estimate, without | `c1_no_gyro = 2 zeta w`, `c2_no_gyro = w^2` (`observer_no_gyro`) |
/// | disturbance observer | `K2 = disturbance`, `k2_no_gyro = disturbance_no_gyro` |
/// | auxiliary system | `tau1 = tau2 = auxiliary` |
/// | virtual-control filter | `theta_a = 1 / command_filter` |
/// | output filter | `output_bandwidth = output`, `output_bandwidth_no_gyro = output_no_gyro` |
///
/// They are targets: an axis whose sensor noise, authority or control rate
/// cannot carry them runs all its loops slower by one factor (see `tuning`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CompositeBandwidths {
    /// Off: the gains are used as they are (the `paper` preset).
    pub enabled: bool,
    pub attitude: Axes,
    pub rate: Axes,
    pub gyro: Axes,
    pub observer: ObserverBandwidth,
    pub observer_no_gyro: ObserverBandwidth,
    pub disturbance: Axes,
    pub disturbance_no_gyro: Axes,
    pub auxiliary: Axes,
    pub command_filter: Axes,
    pub output: Axes,
    pub output_no_gyro: Axes,
    /// The gains stay stable for a true effectiveness anywhere within
    /// `[1 / model_error, model_error]` times the nominal, per axis.
    pub model_error: f64,
    /// Standard deviations of the attitude sensor's noise (rad) and of the
    /// gyro's (rad/s) the outputs must not chatter on.
    pub attitude_noise: f64,
    pub gyro_noise: f64,
}

impl CompositeBandwidths {
    /// Tuning off (what configurations stored before it existed mean).
    pub fn off() -> Self {
        Self {
            enabled: false,
            ..crate::presets::composite_default().bandwidths
        }
    }
}
