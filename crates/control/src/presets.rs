//! Named configurations: `preset(kind, name)`.
//!
//! Every preset's vehicle is the Aerosonde of Beard and McLain's `mavsim`
//! (second edition, `AirframeModel::aerosonde()`, the values of
//! `airframes/aerosonde.toml`): its surface limits, trim airspeed and
//! nominal control effectiveness at 25 m/s,
//!
//!     G = [130.8837   0        -1.7964]
//!         [  0      -36.1124    0     ]      rad/s^2 per rad
//!         [  5.0117   0       -24.8813]
//!
//! (derived in `airframe_model.rs` and docs/controller.md). Positive elevator
//! pitches the nose down and positive rudder yaws left in this convention
//! (negative diagonal); the sign is what matters to G_hat's projection and to
//! the cascade's `control_signs`. The composite `default` is written as
//! loop bandwidths (`DEFAULT_BANDWIDTHS`) and its gains derived for this
//! vehicle (`tuning`); `paper` is the paper's Table 2, raw.
use std::sync::OnceLock;

use crate::airframe_model::AirframeModel;
use crate::angles::DEG;
use crate::config::*;
use crate::kind::ControllerKind;
use crate::tuning::{CompositeBandwidths, ObserverBandwidth, derive_composite, derive_indi};
use crate::{Error, Result};

/// The preset every kind has, and the one an empty preset name means.
pub const DEFAULT_PRESET: &str = "default";

fn symmetric(limit: f64) -> Range {
    Range {
        min: -limit,
        max: limit,
    }
}

/// Aerosonde nominal G at 25 m/s (derivation above).
pub fn aerosonde_effectiveness() -> EffectivenessMatrix {
    AirframeModel::aerosonde().nominal_effectiveness()
}

pub const AEROSONDE_TRIM_AIRSPEED: f64 = 25.0;

/// Aileron and elevator +/-25 deg, rudder +/-30 deg (the Aerosonde's, and
/// an airframe file's when it gives none).
pub fn default_surfaces() -> SurfaceLimits {
    SurfaceLimits {
        aileron: symmetric(25.0 * DEG),
        elevator: symmetric(25.0 * DEG),
        rudder: symmetric(30.0 * DEG),
    }
}

/// The paper scenario's attitude sensor: roll +/-22 deg, pitch +/-20 deg, yaw unbounded.
pub fn default_sensor_range() -> SensorRange {
    SensorRange {
        roll: Some(symmetric(22.0 * DEG)),
        pitch: Some(symmetric(20.0 * DEG)),
        yaw: None,
    }
}

/// The `default` preset's loop bandwidths, rad/s (`tuning::CompositeBandwidths`
/// maps each to its gain). The ratios were chosen on the discrete per-axis
/// loop (`tuning::AxisLoop`) for damping over a 3x G error and for the
/// least noise per disturbance rejected; an axis whose noise, authority or
/// control rate cannot carry them runs all its loops slower by one factor
/// (the Aerosonde's pitch and yaw do, its roll does not).
pub fn default_bandwidths() -> CompositeBandwidths {
    CompositeBandwidths {
        enabled: true,
        attitude: Axes::splat(7.0),
        rate: Axes::splat(49.0),
        gyro: Axes::splat(30.0),
        observer: ObserverBandwidth {
            bandwidth: Axes::splat(2.0),
            damping: 0.88,
        },
        observer_no_gyro: ObserverBandwidth {
            bandwidth: Axes::splat(30.0),
            damping: 0.84,
        },
        disturbance: Axes::splat(40.0),
        disturbance_no_gyro: Axes::splat(15.0),
        auxiliary: Axes::splat(10.0),
        command_filter: Axes::splat(112.0),
        output: Axes::splat(193.0),
        output_no_gyro: Axes::splat(204.0),
        model_error: 3.0,
        // The paper scenario's sensors: 0.05 deg and 0.002 rad/s.
        attitude_noise: 0.05 * DEG,
        gyro_noise: 0.002,
    }
}

/// The composite `default` before its gains are derived: every value the
/// bandwidths do not set.
fn composite_underived() -> CompositeConfig {
    let model = AirframeModel::aerosonde();
    CompositeConfig {
        surfaces: model.surfaces,
        sensor_range: default_sensor_range(),
        max_dt: 0.1,
        control_period: 0.01,
        yaw_mode: YawMode::Track,
        bandwidths: default_bandwidths(),
        kinematics: KinematicsConfig {
            mode: KinematicsMode::Euler,
            b1: Axes::splat(2.0),
        },
        observer: StateObserverConfig {
            a1: Axes::splat(0.0),
            a2: Axes::splat(1.0),
            c1: Axes::splat(4.0),
            c2: Axes::splat(4.0),
            gyro_gain: Axes::splat(50.0),
            c1_no_gyro: Axes::splat(21.0),
            c2_no_gyro: Axes::splat(225.0),
        },
        rbf: RbfConfig {
            attitude_centres: 7,
            rate_centres: 7,
            attitude_span: 0.6,
            rate_span: 2.0,
            width: 0.4,
            gamma1: 0.5,
            gamma2: 2.0,
            sigma1: 0.1,
            sigma2: 0.1,
            weight_limit: 5.0,
        },
        fault: FaultObserverConfig {
            iota: Axes::splat(0.01),
            eta: Axes::splat(0.0),
            epsilon: Axes::splat(0.01),
            rate: Axes::splat(10.0),
            reference_window: 2.0,
            estimate_gyro_bias: true,
        },
        disturbance: DisturbanceObserverConfig {
            kinematic_enabled: false,
            k1: Axes::splat(10.0),
            k2: Axes::splat(30.0),
            k2_no_gyro: Axes::splat(10.5),
        },
        auxiliary: AuxiliaryConfig {
            tau1: Axes::splat(5.0),
            tau2: Axes::splat(5.0),
            zeta1_limit: 0.5,
            zeta2_limit: 3.0,
        },
        tracking: TrackingConfig {
            ke1: Axes::splat(5.0),
            ke2: Axes::splat(10.0),
            cross_coupling: Axes::splat(1.0),
            filter_time_constant: 0.02,
            reference_filter_bandwidth: 20.0,
            cancel_injections: false,
            output_bandwidth: Axes::splat(0.0),
            output_bandwidth_no_gyro: Axes::splat(0.0),
            no_gyro_speed: Axes::splat(1.0),
            airspeed_exponent: Axes::splat(0.0),
        },
        effectiveness: EffectivenessConfig {
            nominal: model.nominal_effectiveness(),
            trim_airspeed: model.trim.airspeed,
            adaptation_enabled: true,
            gamma: 10.0,
            min_scale: 0.2,
            max_scale: 5.0,
            radius: 4.0,
            min_singular: 0.1,
            forgetting_time: 10.0,
            regression_bandwidth: 20.0,
            excitation: 0.2,
            dead_zone: 0.5,
        },
    }
}

/// The shipped composite configuration: the bandwidths above, its gains
/// derived for the Aerosonde (computed once).
pub fn composite_default() -> CompositeConfig {
    static DEFAULT: OnceLock<CompositeConfig> = OnceLock::new();
    *DEFAULT.get_or_init(|| {
        let mut c = composite_underived();
        let natural = AirframeModel::aerosonde().natural_dynamics();
        derive_composite(&mut c, Some(&natural)).expect("the default bandwidths are valid");
        c
    })
}

/// Exactly the paper's Table 2; what the table lacks keeps the default's
/// value except where the paper's own equations suggest one (listed in
/// docs/controller.md).
pub fn composite_paper() -> CompositeConfig {
    let mut c = composite_underived();
    c.bandwidths.enabled = false;
    c.tracking.cancel_injections = true;
    c.kinematics = KinematicsConfig {
        mode: KinematicsMode::Constant,
        b1: Axes::splat(2.0),
    };
    c.observer.a1 = Axes::splat(0.2);
    c.observer.a2 = Axes::splat(0.2);
    c.observer.c1 = Axes::splat(0.5);
    c.observer.c2 = Axes::splat(0.5);
    c.fault.iota = Axes::splat(1.0);
    c.fault.epsilon = Axes::splat(0.01);
    // The paper's fault law has a unit gain on the residual (`+ xi_hat - iota_hat`).
    c.fault.rate = Axes::splat(1.0);
    c.disturbance = DisturbanceObserverConfig {
        kinematic_enabled: true,
        k1: Axes::splat(10.0),
        k2: Axes::splat(12.0),
        // What the first release flew: K2 capped at c1_no_gyro / 2.
        k2_no_gyro: Axes::splat(10.5),
    };
    c.tracking.ke1 = Axes::splat(10.0);
    c.tracking.ke2 = Axes::splat(2.0);
    c.auxiliary.tau1 = Axes::splat(0.5);
    c.auxiliary.tau2 = Axes::splat(0.3);
    c
}

pub fn backstepping_default() -> BacksteppingConfig {
    let composite = composite_default();
    BacksteppingConfig {
        surfaces: default_surfaces(),
        max_dt: 0.1,
        control_period: 0.01,
        yaw_mode: YawMode::Track,
        // The composite default's gains, so the comparison isolates what
        // the observers and the auxiliary system add.
        ke1: composite.tracking.ke1,
        ke2: composite.tracking.ke2,
        effectiveness: aerosonde_effectiveness(),
        trim_airspeed: AEROSONDE_TRIM_AIRSPEED,
        derivative_filter_bandwidth: 30.0,
    }
}

/// The cascade's heading loop, s. PX4's heading controller gain with its
/// defaults (`4 pi NPFG_DAMPING / NPFG_PERIOD`, 0.88 1/s, 1.14 s) puts the
/// heading loop at a third of the roll loop's `1 / FW_R_TC`; with PX4's
/// small-aircraft rate gains on a larger airframe the roll loop is slower
/// than that, and the two loops swing together (measured: the JSBSim c172x,
/// t6texan2 and Concorde in moderate turbulence lost at 1.14 s, flew at
/// 2.5 s). 2.5 s keeps the heading loop a factor six below the roll loop.
pub const HEADING_TIME_CONSTANT: f64 = 2.5;

/// PX4's fixed-wing defaults (FW_R_TC, FW_P_TC, FW_*R_MAX, FW_RR_*, FW_PR_*, FW_YR_*).
pub fn cascade_default() -> CascadeConfig {
    CascadeConfig {
        surfaces: default_surfaces(),
        max_dt: 0.1,
        control_period: 0.01,
        yaw_mode: YawMode::Track,
        roll_time_constant: 0.4,
        pitch_time_constant: 0.4,
        max_rates: Axes::new(70.0 * DEG, 60.0 * DEG, 50.0 * DEG),
        roll: RateLoopAxis {
            p: 0.05,
            i: 0.1,
            imax: 0.2,
            ff: 0.5,
        },
        pitch: RateLoopAxis {
            p: 0.08,
            i: 0.1,
            imax: 0.4,
            ff: 0.5,
        },
        yaw: RateLoopAxis {
            p: 0.05,
            i: 0.1,
            imax: 0.2,
            ff: 0.3,
        },
        trim_airspeed: AEROSONDE_TRIM_AIRSPEED,
        derivative_filter_bandwidth: 30.0,
        // Aerosonde: aileron rolls right, elevator pitches down, rudder yaws left.
        control_signs: Axes::new(1.0, -1.0, -1.0),
        heading_time_constant: HEADING_TIME_CONSTANT,
        max_bank: DEFAULT_MAX_BANK,
        min_airspeed_ratio: MIN_AIRSPEED_RATIO,
        max_airspeed_ratio: MAX_AIRSPEED_RATIO,
    }
}

/// INDI's `default` loop bandwidths, rad/s: the composite default's
/// attitude loop (so the two are compared at one speed), a rate loop
/// `RATE_OVER_ATTITUDE` times faster with margin, and the fastest
/// angular-acceleration filter the per-step rule allows at 100 Hz over a 3x G
/// error (`sqrt(3) 80 0.01 = 1.39 <= 1.5`), which keeps the increment loop at
/// the weakest authority (`80 / sqrt(3) = 46`) over twice the rate loop.
/// Damping 0.7: the filter's least delay for no overshoot to speak of.
pub fn indi_bandwidths() -> IndiBandwidths {
    IndiBandwidths {
        enabled: true,
        attitude: Axes::splat(7.0),
        rate: Axes::splat(20.0),
        filter: ObserverBandwidth {
            bandwidth: Axes::splat(80.0),
            damping: 0.7,
        },
        model_error: 3.0,
    }
}

/// The shipped INDI configuration: the Aerosonde's G and the gains derived
/// from `indi_bandwidths` at 100 Hz.
pub fn indi_default() -> IndiConfig {
    let bandwidths = indi_bandwidths();
    let mut c = IndiConfig {
        surfaces: default_surfaces(),
        max_dt: 0.1,
        control_period: 0.01,
        yaw_mode: YawMode::Track,
        gyro: true,
        bandwidths,
        attitude_gain: bandwidths.attitude,
        rate_gain: bandwidths.rate,
        filter: bandwidths.filter,
        effectiveness: aerosonde_effectiveness(),
        trim_airspeed: AEROSONDE_TRIM_AIRSPEED,
        reference_filter_bandwidth: 20.0,
    };
    derive_indi(&mut c).expect("the default bandwidths are valid");
    c
}

/// The presets of `kind`, `default` first.
pub fn preset_names(kind: ControllerKind) -> &'static [&'static str] {
    match kind {
        ControllerKind::Composite => &[DEFAULT_PRESET, "paper"],
        ControllerKind::Backstepping | ControllerKind::Cascade | ControllerKind::Indi => {
            &[DEFAULT_PRESET]
        }
    }
}

/// A named configuration: `default` for every kind (also under the empty
/// name), `paper` for composite. An unknown name is an invalid `preset`.
pub fn preset(kind: ControllerKind, name: &str) -> Result<ControllerConfig> {
    let name = if name.is_empty() {
        DEFAULT_PRESET
    } else {
        name
    };
    match (kind, name) {
        (ControllerKind::Composite, DEFAULT_PRESET) => {
            Ok(ControllerConfig::Composite(composite_default()))
        }
        (ControllerKind::Composite, "paper") => Ok(ControllerConfig::Composite(composite_paper())),
        (ControllerKind::Backstepping, DEFAULT_PRESET) => {
            Ok(ControllerConfig::Backstepping(backstepping_default()))
        }
        (ControllerKind::Cascade, DEFAULT_PRESET) => {
            Ok(ControllerConfig::Cascade(cascade_default()))
        }
        (ControllerKind::Indi, DEFAULT_PRESET) => Ok(ControllerConfig::Indi(indi_default())),
        _ => Err(Error::invalid(
            "preset",
            format!(
                "unknown preset {} for {kind}; known: {}",
                crate::error::echo(name),
                preset_names(kind).join(", ")
            ),
        )),
    }
}
