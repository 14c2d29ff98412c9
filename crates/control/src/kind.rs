//! The kinds of controller, and their names: the one mapping between a
//! kind and the word that names it in configurations, field paths
//! (`config.composite`), tables and clients.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    Composite,
    Backstepping,
    Cascade,
    Indi,
}

impl ControllerKind {
    /// Every kind, in the order tables list them.
    pub const ALL: [ControllerKind; 4] = [
        ControllerKind::Composite,
        ControllerKind::Backstepping,
        ControllerKind::Cascade,
        ControllerKind::Indi,
    ];

    pub fn name(self) -> &'static str {
        match self {
            ControllerKind::Composite => "composite",
            ControllerKind::Backstepping => "backstepping",
            ControllerKind::Cascade => "cascade",
            ControllerKind::Indi => "indi",
        }
    }

    /// Whether the kind cannot run without gyro rates: INDI takes its
    /// angular acceleration from them; the others fall back to the attitude.
    pub fn requires_gyro(self) -> bool {
        self == ControllerKind::Indi
    }
}

impl fmt::Display for ControllerKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A name that is no controller kind.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UnknownKind(pub String);

impl fmt::Display for UnknownKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "unknown controller kind {} (known:",
            crate::error::echo(&self.0)
        )?;
        for (i, kind) in ControllerKind::ALL.iter().enumerate() {
            write!(f, "{}{kind}", if i == 0 { " " } else { ", " })?;
        }
        f.write_str(")")
    }
}

impl std::error::Error for UnknownKind {}

impl FromStr for ControllerKind {
    type Err = UnknownKind;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Self::ALL
            .into_iter()
            .find(|k| k.name() == s)
            .ok_or_else(|| UnknownKind(s.to_owned()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for kind in ControllerKind::ALL {
            assert_eq!(kind.to_string().parse::<ControllerKind>(), Ok(kind));
        }
        assert!("pid".parse::<ControllerKind>().is_err());
    }
}
