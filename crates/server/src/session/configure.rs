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

use std::collections::BTreeMap;
use std::sync::{Mutex, MutexGuard, PoisonError};

use serde::Serialize;
use skyhold_control::{
    AirframeModel, Controller, ControllerConfig, ControllerKind, Error, FieldViolation,
};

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

/// Most entries a memo keeps (a few KB each); past it, it starts again.
const MEMO_CAPACITY: usize = 256;

/// A memo's key for `value`: its CBOR bytes (floats encoded without loss,
/// so equal keys are equal bits).
fn key_of(value: &impl Serialize) -> Vec<u8> {
    let mut key = Vec::new();
    ciborium::into_writer(value, &mut key).expect("a configuration always encodes");
    key
}

/// What was made of a value, by its key (`key_of`), at most `MEMO_CAPACITY`.
struct Memo<V> {
    entries: Mutex<BTreeMap<Vec<u8>, V>>,
}

impl<V> Memo<V> {
    const fn new() -> Self {
        Self {
            entries: Mutex::new(BTreeMap::new()),
        }
    }

    fn entries(&self) -> MutexGuard<'_, BTreeMap<Vec<u8>, V>> {
        self.entries.lock().unwrap_or_else(PoisonError::into_inner)
    }

    fn keep(entries: &mut BTreeMap<Vec<u8>, V>, key: Vec<u8>, value: V) {
        if entries.len() >= MEMO_CAPACITY {
            entries.clear();
        }
        entries.insert(key, value);
    }
}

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
    static DERIVED: Memo<ControllerConfig> = Memo::new();
    let key = key_of(&(&*config, airframe));
    if let Some(derived) = DERIVED.entries().get(&key) {
        *config = derived.clone();
        return Ok(());
    }
    let natural = airframe.map(AirframeModel::natural_dynamics);
    config.derive_gains(natural.as_ref())?;
    Memo::keep(&mut DERIVED.entries(), key, config.clone());
    Ok(())
}

/// One copy of each configuration in use: a session's controller takes the
/// configuration of an earlier one configured bit for bit alike
/// (`Controller::share_config`), so a swarm created from one preset holds
/// it once rather than 1.3 KB per session (docs/benchmarks.md, "Session
/// memory"). Called for every session made, created or restored.
pub fn share_config(controller: &mut Controller) {
    static IN_USE: Memo<Controller> = Memo::new();
    let key = key_of(&controller.config());
    let mut templates = IN_USE.entries();
    match templates.get(&key) {
        Some(template) => {
            controller.share_config(template);
        }
        None => Memo::keep(&mut templates, key, controller.clone()),
    }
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

    #[test]
    fn sessions_configured_bit_for_bit_alike_share_their_configuration() {
        let made = |edit: &dyn Fn(&mut ControllerConfig)| {
            let mut config = skyhold_control::preset(ControllerKind::Composite, "").unwrap();
            edit(&mut config);
            let mut controller = Controller::new(&config).unwrap();
            share_config(&mut controller);
            controller
        };
        let first = made(&|_| {});
        let second = made(&|_| {});
        assert!(second.shares_config_with(&first));
        // -0.0 equals 0.0 but is other bits: not the same configuration.
        let signed = made(&|c| {
            if let ControllerConfig::Composite(c) = c {
                assert_eq!(c.observer.a1.roll, 0.0);
                c.observer.a1.roll = -0.0;
            }
        });
        assert!(!signed.shares_config_with(&first));
        assert!(made(&|_| {}).shares_config_with(&first));
    }
}
