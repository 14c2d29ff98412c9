//! Airframe files: the TOML layout of `skyhold_control::AirframeModel`
//! (inertia, geometry, air density, the level trim, the moment coefficients
//! of the aerodynamic model in `aerodynamics.rs`, and the surface limits),
//! parsed with every bad value named by its key. The Aerosonde set of Beard
//! and McLain's `mavsim` is embedded as the default (`airframes/aerosonde.toml`).
//!
//! The plant and the controllers read the same model: the plant's control
//! effectiveness is `AirframeModel::effectiveness_at`, the one definition of
//! `G = J^-1 dM/d(delta)`.

use std::path::Path;

use skyhold_control::{Error, Result};

use crate::toml_file;

/// The vehicle: the controllers' `AirframeModel`, which the plant flies.
pub use skyhold_control::AirframeModel as Airframe;

/// The default airframe file, compiled in so the binary needs no data files.
pub const AEROSONDE_TOML: &str = include_str!("../../../airframes/aerosonde.toml");

/// Reading an airframe from its TOML file.
pub trait AirframeFile: Sized {
    /// Parses and validates an airframe; every problem is reported with its
    /// key path (`inertia.jx`, `moments.C_m_alpha`).
    fn from_toml_str(text: &str) -> Result<Self>;
    /// `from_toml_str` of a file, its path added to every message.
    fn from_file(path: impl AsRef<Path>) -> Result<Self>;
}

impl AirframeFile for Airframe {
    fn from_toml_str(text: &str) -> Result<Self> {
        let airframe: Airframe =
            toml::from_str(text).map_err(|e| toml_file::parse_error(text, &e, "airframe"))?;
        let violations = airframe.validate();
        if violations.is_empty() {
            Ok(airframe)
        } else {
            Err(Error::InvalidArgument(violations))
        }
    }

    fn from_file(path: impl AsRef<Path>) -> Result<Self> {
        toml_file::read(path.as_ref(), "airframe", Self::from_toml_str)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_embedded_file_is_the_control_crates_aerosonde() {
        assert_eq!(
            Airframe::from_toml_str(AEROSONDE_TOML).unwrap(),
            Airframe::aerosonde()
        );
    }

    #[test]
    fn parse_errors_name_the_key() {
        let text = AEROSONDE_TOML.replace("b = 2.8956", "b = \"wide\"");
        let err = Airframe::from_toml_str(&text).unwrap_err();
        assert!(err.to_string().contains("geometry.b"), "{err}");
        let text = AEROSONDE_TOML.replace("jz = 1.759", "");
        let err = Airframe::from_toml_str(&text).unwrap_err();
        assert!(err.to_string().contains("jz"), "{err}");
        let text = format!("{AEROSONDE_TOML}\n[extra]\nx = 1\n");
        assert!(
            Airframe::from_toml_str(&text).is_err(),
            "unknown tables are rejected"
        );
        let text = AEROSONDE_TOML.replace(
            "rudder = { min = -0.5235987755982988, max = 0.5235987755982988 }",
            "rudder = { min = 0.1, max = 0.5235987755982988 }",
        );
        let err = Airframe::from_toml_str(&text).unwrap_err();
        assert!(err.to_string().contains("surfaces.rudder"), "{err}");
    }
}
