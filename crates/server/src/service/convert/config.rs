//! Controller configuration between proto and domain.
//!
//! A request's configuration is a set of overrides: every proto field is
//! optional and a field left out keeps the preset's value. A response echoes
//! the effective configuration with every field set. Field paths in errors
//! are the proto paths (`config.composite.tracking.ke1.roll`), which are the
//! domain paths under a `config.<kind>.` prefix because the names mirror.

use skyhold_control::{self as control, ControllerKind, FieldViolation, join_path};
use skyhold_proto as proto;
use skyhold_proto::controller_config::Kind as ProtoKind;

/// The proto form of a domain configuration value, every field set (the
/// echo of a session's effective configuration).
pub trait ToProto {
    type Proto;
    fn to_proto(&self) -> Self::Proto;
}

/// Applies the fields that are set in a proto message over a domain value.
trait Overlay<P> {
    fn overlay(&mut self, overrides: &P, path: &str, violations: &mut Vec<FieldViolation>);
}

/// Mirrors a domain config struct and its proto message: `scalars` are
/// `optional` proto scalars, `messages` are nested config messages, `modes`
/// are yaw-mode enums (unspecified keeps the preset's).
macro_rules! mirror {
    ($name:ident { $($scalar:ident),* ; $($message:ident),* }) => {
        mirror!($name { $($scalar),* ; $($message),* ; });
    };
    ($name:ident { $($scalar:ident),* ; $($message:ident),* ; $($mode:ident),* }) => {
        mirror!($name { $($scalar),* ; $($message),* ; $($mode),* ; retired: });
    };
    // `retired`: fields the contract keeps for the wire, which a request may
    // no longer set (each named with what replaced it).
    ($name:ident { $($scalar:ident),* ; $($message:ident),* ; $($mode:ident),* ; retired: $($retired:ident => $instead:literal),* }) => {
        impl Overlay<proto::$name> for control::$name {
            // A retired field is read on purpose: to refuse it.
            #[allow(unused_variables, deprecated)]
            fn overlay(&mut self, overrides: &proto::$name, path: &str, violations: &mut Vec<FieldViolation>) {
                $(
                    if overrides.$retired.is_some() {
                        violations.push(FieldViolation::new(
                            join_path(path, stringify!($retired)),
                            concat!("is no longer accepted: ", $instead),
                        ));
                    }
                )*
                $( if let Some(value) = overrides.$scalar { self.$scalar = value; } )*
                $(
                    if let Some(message) = &overrides.$message {
                        let path = join_path(path, stringify!($message));
                        self.$message.overlay(message, &path, violations);
                    }
                )*
                $(
                    match yaw_mode_from_proto(overrides.$mode) {
                        Ok(Some(mode)) => self.$mode = mode,
                        Ok(None) => {}
                        Err(what) => violations.push(FieldViolation::new(join_path(path, stringify!($mode)), what)),
                    }
                )*
            }
        }

        impl ToProto for control::$name {
            type Proto = proto::$name;
            #[allow(deprecated)]
            fn to_proto(&self) -> proto::$name {
                proto::$name {
                    $( $scalar: Some(self.$scalar), )*
                    $( $message: Some(self.$message.to_proto()), )*
                    $( $mode: yaw_mode_to_proto(self.$mode) as i32, )*
                    $( $retired: None, )*
                }
            }
        }
    };
}

/// The domain yaw mode of a proto value; `None` for unspecified.
fn yaw_mode_from_proto(value: i32) -> Result<Option<control::YawMode>, String> {
    match proto::YawMode::try_from(value) {
        Ok(proto::YawMode::Unspecified) => Ok(None),
        Ok(proto::YawMode::Track) => Ok(Some(control::YawMode::Track)),
        Ok(proto::YawMode::Coordinated) => Ok(Some(control::YawMode::Coordinated)),
        Err(_) => Err(format!(
            "unknown yaw mode {value} (expected YAW_MODE_TRACK or YAW_MODE_COORDINATED)"
        )),
    }
}

fn yaw_mode_to_proto(mode: control::YawMode) -> proto::YawMode {
    match mode {
        control::YawMode::Track => proto::YawMode::Track,
        control::YawMode::Coordinated => proto::YawMode::Coordinated,
    }
}

mirror!(Axes { roll, pitch, yaw ; });
mirror!(Range { min, max ; });
mirror!(SurfaceLimits { ; aileron, elevator, rudder });
mirror!(SensorRange { ; roll, pitch, yaw });
mirror!(SurfaceRow { aileron, elevator, rudder ; });
mirror!(EffectivenessMatrix { ; p, q, r });
mirror!(StateObserverConfig { ; a1, a2, c1, c2, gyro_gain, c1_no_gyro, c2_no_gyro });
mirror!(RbfConfig {
    attitude_centres, rate_centres, attitude_span, rate_span, width,
    gamma1, gamma2, sigma1, sigma2, weight_limit ;
});
mirror!(FaultObserverConfig { reference_window, estimate_gyro_bias ; iota, eta, epsilon, rate });
mirror!(DisturbanceObserverConfig { kinematic_enabled ; k1, k2, k2_no_gyro });
mirror!(AuxiliaryConfig { zeta1_limit, zeta2_limit ; tau1, tau2 });
mirror!(TrackingConfig {
    filter_time_constant, reference_filter_bandwidth, cancel_injections ;
    ke1, ke2, cross_coupling, output_bandwidth, output_bandwidth_no_gyro, no_gyro_speed,
    airspeed_exponent
});
mirror!(EffectivenessConfig {
    trim_airspeed, adaptation_enabled, gamma, min_scale, max_scale, radius, min_singular,
    forgetting_time, regression_bandwidth, excitation, dead_zone ;
    nominal
});
mirror!(ObserverBandwidth { damping ; bandwidth });
mirror!(CompositeBandwidths {
    enabled, model_error, attitude_noise, gyro_noise ;
    attitude, rate, gyro, observer, observer_no_gyro, disturbance, disturbance_no_gyro,
    auxiliary, command_filter, output, output_no_gyro
});
mirror!(CompositeConfig {
    max_dt, control_period ;
    surfaces, sensor_range, kinematics, observer, rbf, fault, disturbance, auxiliary,
    tracking, effectiveness, bandwidths ;
    yaw_mode
});
mirror!(BacksteppingConfig {
    max_dt, trim_airspeed, derivative_filter_bandwidth, control_period ;
    surfaces, ke1, ke2, effectiveness ;
    yaw_mode
});
mirror!(IndiBandwidths { enabled, model_error ; attitude, rate, filter });
mirror!(IndiConfig {
    max_dt, control_period, gyro, trim_airspeed, reference_filter_bandwidth ;
    surfaces, bandwidths, attitude_gain, rate_gain, filter, effectiveness ;
    yaw_mode
});
mirror!(RateLoopAxis { p, i, imax, ff ; });
mirror!(CascadeConfig {
    max_dt, roll_time_constant, pitch_time_constant, trim_airspeed, derivative_filter_bandwidth,
    heading_time_constant, control_period, max_bank, min_airspeed_ratio, max_airspeed_ratio ;
    surfaces, max_rates, roll, pitch, yaw, control_signs ;
    yaw_mode ;
    retired: yaw_time_constant => "PX4's heading loop replaced it: heading_time_constant banks towards the heading (coordinated yaw mode)"
});

/// Applies set surface limits over `surfaces` (the airframe message's, which
/// has no preset: `path` names it).
pub(super) fn overlay_surfaces(
    surfaces: &mut control::SurfaceLimits,
    overrides: &proto::SurfaceLimits,
    path: &str,
    violations: &mut Vec<FieldViolation>,
) {
    surfaces.overlay(overrides, path, violations);
}

// One sensor channel: the domain says `None` for a channel that never clips.
impl Overlay<proto::SensorChannelRange> for Option<control::Range> {
    fn overlay(
        &mut self,
        overrides: &proto::SensorChannelRange,
        path: &str,
        violations: &mut Vec<FieldViolation>,
    ) {
        if overrides.unbounded == Some(true) {
            for (name, value) in [("min", overrides.min), ("max", overrides.max)] {
                if value.is_some() {
                    violations.push(FieldViolation::new(
                        join_path(path, name),
                        "must be left out when unbounded is true",
                    ));
                }
            }
            *self = None;
            return;
        }
        match (self.as_mut(), overrides.min, overrides.max) {
            (Some(range), min, max) => {
                range.min = min.unwrap_or(range.min);
                range.max = max.unwrap_or(range.max);
            }
            (None, Some(min), Some(max)) => *self = Some(control::Range { min, max }),
            (None, None, None) if overrides.unbounded.is_none() => {}
            (None, min, max) => {
                for (name, value) in [("min", min), ("max", max)] {
                    if value.is_none() {
                        violations.push(FieldViolation::new(
                            join_path(path, name),
                            "required: the preset's channel is unbounded, so a bounded one needs both min and max",
                        ));
                    }
                }
            }
        }
    }
}

impl ToProto for Option<control::Range> {
    type Proto = proto::SensorChannelRange;
    fn to_proto(&self) -> proto::SensorChannelRange {
        match self {
            Some(range) => proto::SensorChannelRange {
                unbounded: Some(false),
                min: Some(range.min),
                max: Some(range.max),
            },
            None => proto::SensorChannelRange {
                unbounded: Some(true),
                min: None,
                max: None,
            },
        }
    }
}

impl Overlay<proto::KinematicsConfig> for control::KinematicsConfig {
    fn overlay(
        &mut self,
        overrides: &proto::KinematicsConfig,
        path: &str,
        violations: &mut Vec<FieldViolation>,
    ) {
        match proto::KinematicsMode::try_from(overrides.mode) {
            Ok(proto::KinematicsMode::Unspecified) => {}
            Ok(proto::KinematicsMode::Euler) => self.mode = control::KinematicsMode::Euler,
            Ok(proto::KinematicsMode::Constant) => self.mode = control::KinematicsMode::Constant,
            Err(_) => violations.push(FieldViolation::new(
                join_path(path, "mode"),
                format!("unknown kinematics mode {}", overrides.mode),
            )),
        }
        if let Some(b1) = &overrides.b1 {
            self.b1.overlay(b1, &join_path(path, "b1"), violations);
        }
    }
}

impl ToProto for control::KinematicsConfig {
    type Proto = proto::KinematicsConfig;
    fn to_proto(&self) -> proto::KinematicsConfig {
        let mode = match self.mode {
            control::KinematicsMode::Euler => proto::KinematicsMode::Euler,
            control::KinematicsMode::Constant => proto::KinematicsMode::Constant,
        };
        proto::KinematicsConfig {
            mode: mode as i32,
            b1: Some(self.b1.to_proto()),
        }
    }
}

impl ToProto for control::ControllerConfig {
    type Proto = proto::ControllerConfig;
    fn to_proto(&self) -> proto::ControllerConfig {
        let kind = match self {
            control::ControllerConfig::Composite(c) => ProtoKind::Composite(c.to_proto()),
            control::ControllerConfig::Backstepping(c) => ProtoKind::Backstepping(c.to_proto()),
            control::ControllerConfig::Cascade(c) => ProtoKind::Cascade(c.to_proto()),
            control::ControllerConfig::Indi(c) => ProtoKind::Indi(c.to_proto()),
        };
        proto::ControllerConfig { kind: Some(kind) }
    }
}

/// The domain kind of a proto kind; an unset or unknown one is an invalid `kind`.
pub fn kind_from_proto(kind: i32) -> Result<ControllerKind, FieldViolation> {
    match proto::ControllerKind::try_from(kind) {
        Ok(proto::ControllerKind::Composite) => Ok(ControllerKind::Composite),
        Ok(proto::ControllerKind::Backstepping) => Ok(ControllerKind::Backstepping),
        Ok(proto::ControllerKind::Cascade) => Ok(ControllerKind::Cascade),
        Ok(proto::ControllerKind::Indi) => Ok(ControllerKind::Indi),
        Ok(proto::ControllerKind::Unspecified) => Err(FieldViolation::new(
            "kind",
            format!("required: one of {}", kind_list()),
        )),
        Err(_) => Err(FieldViolation::new(
            "kind",
            format!("unknown controller kind {kind} (known: {})", kind_list()),
        )),
    }
}

fn kind_list() -> String {
    ControllerKind::ALL.map(|k| k.name()).join(", ")
}

pub fn kind_to_proto(kind: ControllerKind) -> proto::ControllerKind {
    match kind {
        ControllerKind::Composite => proto::ControllerKind::Composite,
        ControllerKind::Backstepping => proto::ControllerKind::Backstepping,
        ControllerKind::Cascade => proto::ControllerKind::Cascade,
        ControllerKind::Indi => proto::ControllerKind::Indi,
    }
}

/// The kind a proto configuration is written for.
pub(super) fn proto_kind(config: &ProtoKind) -> ControllerKind {
    match config {
        ProtoKind::Composite(_) => ControllerKind::Composite,
        ProtoKind::Backstepping(_) => ControllerKind::Backstepping,
        ProtoKind::Cascade(_) => ControllerKind::Cascade,
        ProtoKind::Indi(_) => ControllerKind::Indi,
    }
}

/// Applies the fields set in `overrides` over `config` (a preset) and
/// returns what could not be applied, named by proto path
/// (`config.composite.tracking.ke1.roll`). Validation of the result is the
/// session layer's.
pub fn overlay(
    config: &mut control::ControllerConfig,
    overrides: Option<&proto::ControllerConfig>,
) -> Vec<FieldViolation> {
    let kind = config.kind();
    let prefix = format!("config.{kind}");
    let mut violations = Vec::new();
    match (config, overrides.and_then(|c| c.kind.as_ref())) {
        (_, None) => {}
        (control::ControllerConfig::Composite(c), Some(ProtoKind::Composite(o))) => {
            c.overlay(o, &prefix, &mut violations)
        }
        (control::ControllerConfig::Backstepping(c), Some(ProtoKind::Backstepping(o))) => {
            c.overlay(o, &prefix, &mut violations)
        }
        (control::ControllerConfig::Cascade(c), Some(ProtoKind::Cascade(o))) => {
            c.overlay(o, &prefix, &mut violations)
        }
        (control::ControllerConfig::Indi(c), Some(ProtoKind::Indi(o))) => {
            c.overlay(o, &prefix, &mut violations)
        }
        (_, Some(other)) => violations.push(FieldViolation::new(
            format!("config.{}", proto_kind(other)),
            format!("does not match the session's kind {kind}"),
        )),
    }
    violations
}

#[cfg(test)]
mod tests {
    use super::*;
    use skyhold_control::{Controller, preset};

    #[test]
    fn a_full_proto_config_over_any_preset_reproduces_itself() {
        for (kind, from, over) in [
            (ControllerKind::Composite, "default", "paper"),
            (ControllerKind::Composite, "paper", "default"),
            (ControllerKind::Backstepping, "default", "default"),
            (ControllerKind::Cascade, "default", "default"),
            (ControllerKind::Indi, "default", "default"),
        ] {
            let source = preset(kind, from).unwrap();
            let echoed = source.to_proto();
            let mut rebuilt = preset(kind, over).unwrap();
            assert!(overlay(&mut rebuilt, Some(&echoed)).is_empty());
            assert!(Controller::new(&rebuilt).is_ok());
            assert_eq!(rebuilt, source, "{kind:?} {from} over {over}");
        }
    }

    #[test]
    #[allow(deprecated)]
    fn a_retired_field_is_refused_by_name_and_never_echoed() {
        let mut config = preset(ControllerKind::Cascade, "default").unwrap();
        let before = config.clone();
        let overrides = proto::ControllerConfig {
            kind: Some(ProtoKind::Cascade(proto::CascadeConfig {
                yaw_time_constant: Some(2.0),
                ..Default::default()
            })),
        };
        let violations = overlay(&mut config, Some(&overrides));
        assert_eq!(violations.len(), 1, "{violations:?}");
        assert_eq!(violations[0].field, "config.cascade.yaw_time_constant");
        assert!(violations[0].description.contains("heading_time_constant"));
        assert_eq!(config, before);
        let control::ControllerConfig::Cascade(cascade) = before else {
            panic!("the cascade preset is a cascade")
        };
        let echoed = cascade.to_proto();
        assert_eq!(echoed.yaw_time_constant, None);
        assert_eq!(
            echoed.heading_time_constant,
            Some(cascade.heading_time_constant)
        );
    }

    #[test]
    fn sensor_channels_switch_between_bounded_and_unbounded() {
        let mut channel: Option<control::Range> = None;
        let mut violations = Vec::new();
        let only_min = proto::SensorChannelRange {
            unbounded: Some(false),
            min: Some(-0.3),
            max: None,
        };
        channel.overlay(
            &only_min,
            "config.composite.sensor_range.yaw",
            &mut violations,
        );
        assert_eq!(violations[0].field, "config.composite.sensor_range.yaw.max");
        violations.clear();
        let both = proto::SensorChannelRange {
            unbounded: None,
            min: Some(-0.3),
            max: Some(0.3),
        };
        channel.overlay(&both, "p", &mut violations);
        assert_eq!(
            channel,
            Some(control::Range {
                min: -0.3,
                max: 0.3
            })
        );
        let unbounded = proto::SensorChannelRange {
            unbounded: Some(true),
            min: None,
            max: None,
        };
        channel.overlay(&unbounded, "p", &mut violations);
        assert_eq!((channel, violations.len()), (None, 0));
    }
}
