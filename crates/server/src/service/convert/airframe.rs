//! The vehicle's model between proto and domain. Unlike a configuration, an
//! airframe has no preset to fall back on: every numeric field is required
//! and a missing one is a violation named by its path (`airframe.inertia.jx`);
//! left-out surface limits take the airframe files' default.

use skyhold_control::{self as control, FieldViolation, join_path};
use skyhold_proto as proto;

use super::ToProto;

/// Reads `value` at `path`, or records it as missing.
fn required(path: &str, name: &str, value: Option<f64>, missing: &mut Vec<FieldViolation>) -> f64 {
    value.unwrap_or_else(|| {
        missing.push(FieldViolation::new(
            join_path(path, name),
            "required: an airframe has no default for it",
        ));
        f64::NAN
    })
}

/// The domain airframe of a request's `airframe` message, with every
/// missing field and every invalid value named under `airframe`.
pub fn airframe_from_proto(
    message: &proto::AirframeModel,
) -> Result<control::AirframeModel, Vec<FieldViolation>> {
    let mut v = Vec::new();
    let section = |name: &str| join_path("airframe", name);
    let inertia = message.inertia.unwrap_or_default();
    let geometry = message.geometry.unwrap_or_default();
    let atmosphere = message.atmosphere.unwrap_or_default();
    let trim = message.trim.unwrap_or_default();
    let m = message.moments.unwrap_or_default();
    let p = section("inertia");
    let inertia = control::Inertia {
        mass: required(&p, "mass", inertia.mass, &mut v),
        jx: required(&p, "jx", inertia.jx, &mut v),
        jy: required(&p, "jy", inertia.jy, &mut v),
        jz: required(&p, "jz", inertia.jz, &mut v),
        jxz: required(&p, "jxz", inertia.jxz, &mut v),
    };
    let p = section("geometry");
    let geometry = control::Geometry {
        s: required(&p, "s", geometry.s, &mut v),
        b: required(&p, "b", geometry.b, &mut v),
        c: required(&p, "c", geometry.c, &mut v),
    };
    let atmosphere = control::Atmosphere {
        rho: required(&section("atmosphere"), "rho", atmosphere.rho, &mut v),
    };
    let p = section("trim");
    let trim = control::Trim {
        airspeed: required(&p, "airspeed", trim.airspeed, &mut v),
        alpha: required(&p, "alpha", trim.alpha, &mut v),
        theta: required(&p, "theta", trim.theta, &mut v),
    };
    let p = section("moments");
    let mut c = |name: &str, value: Option<f64>| required(&p, name, value, &mut v);
    let moments = control::MomentCoefficients {
        C_l_0: c("c_l_0", m.c_l_0),
        C_l_beta: c("c_l_beta", m.c_l_beta),
        C_l_p: c("c_l_p", m.c_l_p),
        C_l_r: c("c_l_r", m.c_l_r),
        C_l_delta_a: c("c_l_delta_a", m.c_l_delta_a),
        C_l_delta_r: c("c_l_delta_r", m.c_l_delta_r),
        C_m_0: c("c_m_0", m.c_m_0),
        C_m_alpha: c("c_m_alpha", m.c_m_alpha),
        C_m_q: c("c_m_q", m.c_m_q),
        C_m_delta_e: c("c_m_delta_e", m.c_m_delta_e),
        C_n_0: c("c_n_0", m.c_n_0),
        C_n_beta: c("c_n_beta", m.c_n_beta),
        C_n_p: c("c_n_p", m.c_n_p),
        C_n_r: c("c_n_r", m.c_n_r),
        C_n_delta_a: c("c_n_delta_a", m.c_n_delta_a),
        C_n_delta_r: c("c_n_delta_r", m.c_n_delta_r),
    };
    let mut surfaces = control::AirframeModel::aerosonde().surfaces;
    if let Some(limits) = &message.surfaces {
        super::config::overlay_surfaces(&mut surfaces, limits, &section("surfaces"), &mut v);
    }
    if !v.is_empty() {
        return Err(v);
    }
    let model = control::AirframeModel {
        name: message.name.clone(),
        source: message.source.clone(),
        inertia,
        geometry,
        atmosphere,
        trim,
        moments,
        surfaces,
    };
    let violations = model.validate();
    if violations.is_empty() {
        Ok(model)
    } else {
        Err(violations
            .into_iter()
            .map(|f| {
                // The proto spells the coefficients in lower case.
                let field = f.field.replace("moments.C_", "moments.c_");
                FieldViolation::new(field, f.description).prefixed("airframe")
            })
            .collect())
    }
}

/// The message of a domain airframe (what a client sends for it).
impl ToProto for control::AirframeModel {
    type Proto = proto::AirframeModel;
    fn to_proto(&self) -> proto::AirframeModel {
        let k = self.moments;
        proto::AirframeModel {
            name: self.name.clone(),
            source: self.source.clone(),
            inertia: Some(proto::AirframeInertia {
                mass: Some(self.inertia.mass),
                jx: Some(self.inertia.jx),
                jy: Some(self.inertia.jy),
                jz: Some(self.inertia.jz),
                jxz: Some(self.inertia.jxz),
            }),
            geometry: Some(proto::AirframeGeometry {
                s: Some(self.geometry.s),
                b: Some(self.geometry.b),
                c: Some(self.geometry.c),
            }),
            atmosphere: Some(proto::AirframeAtmosphere {
                rho: Some(self.atmosphere.rho),
            }),
            trim: Some(proto::AirframeTrim {
                airspeed: Some(self.trim.airspeed),
                alpha: Some(self.trim.alpha),
                theta: Some(self.trim.theta),
            }),
            moments: Some(proto::MomentCoefficients {
                c_l_0: Some(k.C_l_0),
                c_l_beta: Some(k.C_l_beta),
                c_l_p: Some(k.C_l_p),
                c_l_r: Some(k.C_l_r),
                c_l_delta_a: Some(k.C_l_delta_a),
                c_l_delta_r: Some(k.C_l_delta_r),
                c_m_0: Some(k.C_m_0),
                c_m_alpha: Some(k.C_m_alpha),
                c_m_q: Some(k.C_m_q),
                c_m_delta_e: Some(k.C_m_delta_e),
                c_n_0: Some(k.C_n_0),
                c_n_beta: Some(k.C_n_beta),
                c_n_p: Some(k.C_n_p),
                c_n_r: Some(k.C_n_r),
                c_n_delta_a: Some(k.C_n_delta_a),
                c_n_delta_r: Some(k.C_n_delta_r),
            }),
            surfaces: Some(self.surfaces.to_proto()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn aerosonde() -> proto::AirframeModel {
        // Surface limits left out: the airframe files' default.
        proto::AirframeModel {
            surfaces: None,
            ..control::AirframeModel::aerosonde().to_proto()
        }
    }

    #[test]
    fn a_complete_message_is_the_domain_model() {
        assert_eq!(
            airframe_from_proto(&aerosonde()).unwrap(),
            control::AirframeModel::aerosonde()
        );
    }

    #[test]
    fn missing_and_invalid_fields_are_named() {
        let mut m = aerosonde();
        m.inertia.as_mut().unwrap().jx = None;
        m.moments.as_mut().unwrap().c_n_r = None;
        let fields: Vec<_> = airframe_from_proto(&m)
            .unwrap_err()
            .into_iter()
            .map(|v| v.field)
            .collect();
        assert_eq!(fields, ["airframe.inertia.jx", "airframe.moments.c_n_r"]);
        let mut m = aerosonde();
        m.moments.as_mut().unwrap().c_m_delta_e = Some(0.0);
        m.geometry.as_mut().unwrap().s = Some(-1.0);
        let fields: Vec<_> = airframe_from_proto(&m)
            .unwrap_err()
            .into_iter()
            .map(|v| v.field)
            .collect();
        assert_eq!(fields, ["airframe.geometry.s"]);
    }
}
