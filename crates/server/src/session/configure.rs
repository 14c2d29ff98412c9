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

use std::collections::HashMap;
use std::sync::{LazyLock, Mutex, PoisonError};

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
        match derive_gains(&mut config, airframe) {
            Ok(()) => found.extend(overrides(&mut config)),
            Err(err) => found.extend(violations(err, &prefix)),
        }
    }
    (Some(config), found)
}

/// Most configurations derived since the start that are kept; past it the
/// memo starts again (a few KB each).
const DERIVED_CAPACITY: usize = 256;

/// `ControllerConfig::derive_gains`, remembered per configuration and
/// airframe. The derivation checks every loop's discrete stability over
/// the G error it is tuned for, eigenvalues of many small matrices: about
/// 3 ms of CPU, where the rest of a create takes microseconds. It is a pure
/// function of those two, and a swarm creates its sessions from a handful
/// of them, so each is derived once. The key is their CBOR bytes (floats
/// encoded without loss); failed derivations are not kept.
fn derive_gains(
    config: &mut ControllerConfig,
    airframe: Option<&AirframeModel>,
) -> Result<(), Error> {
    static DERIVED: LazyLock<Mutex<HashMap<Vec<u8>, ControllerConfig>>> =
        LazyLock::new(Default::default);
    let mut key = Vec::new();
    ciborium::into_writer(&(&*config, airframe), &mut key).expect("a configuration always encodes");
    let memo = || DERIVED.lock().unwrap_or_else(PoisonError::into_inner);
    if let Some(derived) = memo().get(&key) {
        *config = derived.clone();
        return Ok(());
    }
    let natural = airframe.map(AirframeModel::natural_dynamics);
    config.derive_gains(natural.as_ref())?;
    let mut memo = memo();
    if memo.len() >= DERIVED_CAPACITY {
        memo.clear();
    }
    memo.insert(key, config.clone());
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What `resolve` does without the memo.
    fn derived_afresh(kind: ControllerKind, airframe: Option<&AirframeModel>) -> ControllerConfig {
        let mut config = skyhold_control::preset(kind, "").unwrap();
        if let Some(model) = airframe {
            config.for_airframe(model).unwrap();
        }
        let natural = airframe.map(AirframeModel::natural_dynamics);
        config.derive_gains(natural.as_ref()).unwrap();
        config
    }

    #[test]
    fn remembered_gains_are_the_derived_ones() {
        let heavy = {
            let mut model = AirframeModel::aerosonde();
            model.inertia.jx *= 3.0;
            model.inertia.jy *= 3.0;
            model.inertia.jz *= 3.0;
            model
        };
        for kind in ControllerKind::ALL {
            for airframe in [None, Some(AirframeModel::aerosonde()), Some(heavy.clone())] {
                let fresh = derived_afresh(kind, airframe.as_ref());
                for _ in 0..2 {
                    let (config, found) = resolve(kind, "", airframe.as_ref(), |_| Vec::new());
                    assert!(found.is_empty(), "{kind}: {found:?}");
                    assert_eq!(config.as_ref(), Some(&fresh), "{kind}");
                }
            }
        }
    }
}
