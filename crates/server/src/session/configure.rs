//! The configuration a new session starts from, in this order:
//!
//! 1. its preset (`default` or a named one);
//! 2. the vehicle, when the request describes one (`ControllerConfig::for_airframe`:
//!    surface limits, trim airspeed, nominal effectiveness, and the gains
//!    derived for them);
//! 3. the request's overrides;
//! 4. the gains derived again, since the overrides may have changed what they
//!    come from (bandwidths, nominal G, control period);
//! 5. the overrides once more, so an explicit gain wins over a derived one.
//!
//! Validation of the result is `Controller::new`'s, once.

use skyhold_control::{AirframeModel, ControllerConfig, ControllerKind, Error, FieldViolation};

fn violations(err: Error, prefix: &str) -> Vec<FieldViolation> {
    match err.prefixed(prefix) {
        Error::InvalidArgument(v) => v,
        Error::NonFiniteState => Vec::new(),
    }
}

/// The session's configuration and everything wrong with the request;
/// `None` when the preset itself is unknown.
pub fn resolve(
    kind: ControllerKind,
    preset: &str,
    airframe: Option<&AirframeModel>,
    overrides: impl Fn(&mut ControllerConfig) -> Vec<FieldViolation>,
) -> (Option<ControllerConfig>, Vec<FieldViolation>) {
    let mut config = match skyhold_control::preset(kind, preset) {
        Ok(config) => config,
        Err(err) => return (None, violations(err, "")),
    };
    let prefix = format!("config.{kind}");
    let mut found = Vec::new();
    if let Some(model) = airframe {
        // Airframe fields are named under `airframe`, derived ones under the config.
        if let Err(err) = config.for_airframe(model) {
            found.extend(violations(err, "").into_iter().map(|v| {
                if v.field.starts_with("airframe") {
                    v
                } else {
                    v.prefixed(&prefix)
                }
            }));
        }
    }
    found.extend(overrides(&mut config));
    if found.is_empty() {
        let natural = airframe.map(AirframeModel::natural_dynamics);
        match config.derive_gains(natural.as_ref()) {
            Ok(()) => found.extend(overrides(&mut config)),
            Err(err) => found.extend(violations(err, &prefix)),
        }
    }
    (Some(config), found)
}
