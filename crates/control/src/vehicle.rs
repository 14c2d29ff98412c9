//! The vehicle's model as the controller's model: what every kind takes
//! from an `AirframeModel` (its surface limits, trim airspeed, nominal
//! control effectiveness and, for the cascade, the sign of each surface's
//! effect), and the gains derived again for it.

use crate::airframe_model::{AirframeModel, NaturalDynamics};
use crate::config::{Axes, ControllerConfig};
use crate::error::{Error, FieldViolation, Result};
use crate::presets::composite_default;
use crate::tuning::{derive_composite, derive_indi};

impl ControllerConfig {
    /// Describes `model` to this configuration and derives its gains for it
    /// (`derive_gains`). The model is validated first (paths under `airframe`).
    pub fn for_airframe(&mut self, model: &AirframeModel) -> Result<()> {
        let violations = model.validate();
        if !violations.is_empty() {
            return Err(Error::InvalidArgument(violations).prefixed("airframe"));
        }
        let g = model.nominal_effectiveness();
        let v_trim = model.trim.airspeed;
        match self {
            ControllerConfig::Composite(c) => {
                c.surfaces = model.surfaces;
                c.effectiveness.nominal = g;
                c.effectiveness.trim_airspeed = v_trim;
            }
            ControllerConfig::Backstepping(c) => {
                c.surfaces = model.surfaces;
                c.effectiveness = g;
                c.trim_airspeed = v_trim;
            }
            ControllerConfig::Indi(c) => {
                c.surfaces = model.surfaces;
                c.effectiveness = g;
                c.trim_airspeed = v_trim;
            }
            ControllerConfig::Cascade(c) => {
                c.surfaces = model.surfaces;
                c.trim_airspeed = v_trim;
                let m = g.matrix();
                c.control_signs =
                    Axes::new(m[(0, 0)].signum(), m[(1, 1)].signum(), m[(2, 2)].signum());
            }
        }
        self.derive_gains(Some(&model.natural_dynamics()))
    }

    /// Derives the gains that come from bandwidths, for the configuration's
    /// own nominal effectiveness, surfaces and control period (`natural`:
    /// the airframe's own dynamics, when known). The composite with its
    /// bandwidths enabled derives every loop (`tuning`); backstepping takes
    /// the attitude and rate gains the composite `default` derives for the
    /// same vehicle, so the comparison isolates what the observers add; the
    /// cascade keeps PX4's gains.
    pub fn derive_gains(&mut self, natural: Option<&NaturalDynamics>) -> Result<()> {
        match self {
            ControllerConfig::Composite(c) => derive_composite(c, natural),
            ControllerConfig::Backstepping(c) => {
                // Every mistake of its own fields at once, before the
                // derivation reads them.
                let own = ControllerConfig::Backstepping(*c).validate();
                if !own.is_empty() {
                    return Err(Error::InvalidArgument(own));
                }
                let mut composite = composite_default();
                composite.surfaces = c.surfaces;
                composite.effectiveness.nominal = c.effectiveness;
                composite.effectiveness.trim_airspeed = c.trim_airspeed;
                composite.control_period = c.control_period;
                derive_composite(&mut composite, natural).map_err(backstepping_paths)?;
                c.ke1 = composite.tracking.ke1;
                c.ke2 = composite.tracking.ke2;
                Ok(())
            }
            ControllerConfig::Indi(c) => derive_indi(c),
            ControllerConfig::Cascade(_) => Ok(()),
        }
    }
}

/// A derivation failure of the composite `default` that backstepping takes
/// its gains from, by backstepping's own fields (its own were validated
/// first, so what is left is a singular G or a loop that cannot be made
/// robust: the vehicle's, as backstepping has no bandwidths to lower).
fn backstepping_paths(e: Error) -> Error {
    let Error::InvalidArgument(violations) = e else {
        return e;
    };
    Error::InvalidArgument(
        violations
            .into_iter()
            .map(|v| match v.field.as_str() {
                "effectiveness.nominal" => FieldViolation::new("effectiveness", v.description),
                f if f.starts_with("bandwidths.") => FieldViolation::new(
                    "effectiveness",
                    format!(
                        "no attitude and rate gains derive for this vehicle (the composite \
                         default's {f}: {})",
                        v.description
                    ),
                ),
                _ => v,
            })
            .collect(),
    )
}
