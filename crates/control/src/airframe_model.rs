//! The vehicle, as every controller's model of it: mass properties, geometry,
//! air density, the level trim, the moment coefficients of Beard and
//! McLain's linear model and the surface limits (the layout of the airframe
//! files in `airframes/`, and of the `AirframeModel` message of the API).
//!
//! From it every controller kind takes its trim airspeed and surface limits,
//! and the nominal control effectiveness, the one definition of
//!
//!     G(V) = J^-1 dM/d(delta) = J^-1 qbar S [ b Cl_da    0      b Cl_dr ]
//!                                           [   0     c Cm_de     0     ]
//!                                           [ b Cn_da    0      b Cn_dr ]
//!     qbar = rho V^2 / 2,  J = [[Jx, 0, -Jxz], [0, Jy, 0], [-Jxz, 0, Jz]]
//!
//! (rows p, q, r; columns aileron, elevator, rudder; the Jxz coupling makes
//! the aileron yaw and the rudder roll). The simulator's plant uses the same
//! function, so a model that equals the plant is exact. `natural_dynamics`
//! gives the per-axis rate damping and attitude stiffness at trim, which the
//! gain derivation (`tuning`) checks its loops against.

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::config::{EffectivenessMatrix, Range, SurfaceLimits};
use crate::error::FieldViolation;
use crate::violations::Violations;

/// Where the airframe files keep the vehicle (every field in SI units).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AirframeModel {
    pub name: String,
    /// Where the numbers come from, or how they were derived.
    #[serde(default)]
    pub source: String,
    pub inertia: Inertia,
    pub geometry: Geometry,
    pub atmosphere: Atmosphere,
    pub trim: Trim,
    pub moments: MomentCoefficients,
    /// Deflection limits, rad; absent in a file, the Aerosonde's +/-25, +/-25, +/-30 deg.
    #[serde(default = "crate::presets::default_surfaces")]
    pub surfaces: SurfaceLimits,
}

/// Mass properties, kg and kg m^2. `jxz` follows Beard and McLain: the
/// inertia matrix is `[[jx, 0, -jxz], [0, jy, 0], [-jxz, 0, jz]]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Inertia {
    pub mass: f64,
    pub jx: f64,
    pub jy: f64,
    pub jz: f64,
    pub jxz: f64,
}

/// Wing area (m^2), span and mean chord (m).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Geometry {
    pub s: f64,
    pub b: f64,
    pub c: f64,
}

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Atmosphere {
    /// Air density, kg/m^3.
    pub rho: f64,
}

/// Level-flight trim: the flight condition the model is linearised about.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Trim {
    /// m/s.
    pub airspeed: f64,
    /// Angle of attack at trim, rad.
    pub alpha: f64,
    /// Pitch angle at trim, rad (equal to `alpha` in level flight).
    pub theta: f64,
}

/// Non-dimensional moment coefficients, per rad (rates are normalised by
/// `b / 2V` for roll and yaw, `c / 2V` for pitch, as in Beard and McLain).
#[allow(non_snake_case)]
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MomentCoefficients {
    pub C_l_0: f64,
    pub C_l_beta: f64,
    pub C_l_p: f64,
    pub C_l_r: f64,
    pub C_l_delta_a: f64,
    pub C_l_delta_r: f64,
    pub C_m_0: f64,
    pub C_m_alpha: f64,
    pub C_m_q: f64,
    pub C_m_delta_e: f64,
    pub C_n_0: f64,
    pub C_n_beta: f64,
    pub C_n_p: f64,
    pub C_n_r: f64,
    pub C_n_delta_a: f64,
    pub C_n_delta_r: f64,
}

/// Per body axis, the open-loop dynamics a controller's loop closes around,
/// linearised at trim: `x2_i' = damping_i x2_i + stiffness_i x1_i + (G u)_i`
/// (1/s and 1/s^2; negative is stable). Roll has no stiffness (a bank does
/// not change alpha or beta); yaw's comes from `C_n_beta` (beta = -yaw).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct NaturalDynamics {
    pub damping: Vector3<f64>,
    pub stiffness: Vector3<f64>,
}

impl NaturalDynamics {
    /// No aerodynamics at all: a pure double integrator per axis.
    pub const NONE: Self = Self {
        damping: Vector3::new(0.0, 0.0, 0.0),
        stiffness: Vector3::new(0.0, 0.0, 0.0),
    };
}

impl AirframeModel {
    /// The Aerosonde of Beard and McLain's `mavsim_python` (second edition):
    /// exactly `airframes/aerosonde.toml` (the simulator's tests check that
    /// the file parses to this value), the model of every preset.
    pub fn aerosonde() -> Self {
        let deg = std::f64::consts::PI / 180.0;
        let sym = |d: f64| Range {
            min: -d * deg,
            max: d * deg,
        };
        Self {
            name: "aerosonde".into(),
            source: "Beard & McLain, Small Unmanned Aircraft, mavsim_python \
                     parameters/aerosonde_parameters.py (2nd edition)"
                .into(),
            inertia: Inertia {
                mass: 11.0,
                jx: 0.8244,
                jy: 1.135,
                jz: 1.759,
                jxz: 0.1204,
            },
            geometry: Geometry {
                s: 0.55,
                b: 2.8956,
                c: 0.18994,
            },
            atmosphere: Atmosphere { rho: 1.2682 },
            trim: Trim {
                airspeed: 25.0,
                alpha: 0.05015,
                theta: 0.05015,
            },
            moments: MomentCoefficients {
                C_l_0: 0.0,
                C_l_beta: -0.13,
                C_l_p: -0.51,
                C_l_r: 0.25,
                C_l_delta_a: 0.17,
                C_l_delta_r: 0.0024,
                C_m_0: 0.0135,
                C_m_alpha: -2.74,
                C_m_q: -38.21,
                C_m_delta_e: -0.99,
                C_n_0: 0.0,
                C_n_beta: 0.073,
                C_n_p: 0.069,
                C_n_r: -0.095,
                C_n_delta_a: -0.011,
                C_n_delta_r: -0.069,
            },
            surfaces: SurfaceLimits {
                aileron: sym(25.0),
                elevator: sym(25.0),
                rudder: sym(30.0),
            },
        }
    }

    /// Every violation, by key path. Coefficients only need to be finite
    /// (an airframe may well be statically unstable); the inertia must be
    /// physically realisable, the trim a level flight, the control
    /// derivatives able to move each axis and each surface range must
    /// contain zero deflection strictly inside.
    pub fn validate(&self) -> Vec<FieldViolation> {
        let mut v = Violations::new();
        v.positive("inertia.mass", self.inertia.mass);
        v.positive("inertia.jx", self.inertia.jx);
        v.positive("inertia.jy", self.inertia.jy);
        v.positive("inertia.jz", self.inertia.jz);
        v.positive("geometry.s", self.geometry.s);
        v.positive("geometry.b", self.geometry.b);
        v.positive("geometry.c", self.geometry.c);
        v.positive("atmosphere.rho", self.atmosphere.rho);
        v.positive("trim.airspeed", self.trim.airspeed);
        let i = &self.inertia;
        if v.finite("inertia.jxz", i.jxz)
            && i.jx > 0.0
            && i.jz > 0.0
            && i.jx * i.jz - i.jxz * i.jxz <= 0.0
        {
            v.fail(
                "inertia.jxz",
                "jxz^2 must be below jx*jz (positive-definite inertia)",
            );
        }
        if i.jx > 0.0
            && i.jy > 0.0
            && i.jz > 0.0
            && (i.jx + i.jy < i.jz || i.jy + i.jz < i.jx || i.jz + i.jx < i.jy)
        {
            v.fail(
                "inertia",
                "principal moments violate the triangle inequality",
            );
        }
        // Level flight: a trim angle of attack or pitch past 0.5 rad is a unit mistake.
        v.within("trim.alpha", self.trim.alpha, 0.5);
        v.within("trim.theta", self.trim.theta, 0.5);
        let mut coefficients_finite = true;
        for (name, x) in self.moments.named() {
            coefficients_finite &= v.finite(&format!("moments.{name}"), x);
        }
        v.surfaces("surfaces", &self.surfaces);
        if v.is_empty() && coefficients_finite {
            let k = &self.moments;
            if k.C_m_delta_e == 0.0 {
                v.fail(
                    "moments.C_m_delta_e",
                    "must be non-zero: the elevator must pitch the aircraft",
                );
            }
            let lateral = k.C_l_delta_a * k.C_n_delta_r - k.C_l_delta_r * k.C_n_delta_a;
            if lateral == 0.0 {
                v.fail(
                    "moments",
                    "aileron and rudder must move roll and yaw independently \
                     (C_l_delta_a C_n_delta_r - C_l_delta_r C_n_delta_a is zero)",
                );
            }
        }
        v.into_vec()
    }

    /// The inertia matrix, body axes forward-right-down.
    pub fn inertia_matrix(&self) -> Matrix3<f64> {
        let i = &self.inertia;
        Matrix3::new(i.jx, 0.0, -i.jxz, 0.0, i.jy, 0.0, -i.jxz, 0.0, i.jz)
    }

    /// J^-1 (identity if the inertia is not invertible, which `validate` rejects).
    pub fn inertia_inverse(&self) -> Matrix3<f64> {
        self.inertia_matrix()
            .try_inverse()
            .unwrap_or_else(Matrix3::identity)
    }

    /// Dynamic pressure at `airspeed`, Pa.
    pub fn dynamic_pressure(&self, airspeed: f64) -> f64 {
        0.5 * self.atmosphere.rho * airspeed * airspeed
    }

    /// Moment per rad of each surface (columns aileron, elevator, rudder;
    /// rows roll, pitch, yaw moment), N m per rad.
    pub fn control_moment_derivatives(&self, airspeed: f64) -> Matrix3<f64> {
        let qs = self.dynamic_pressure(airspeed) * self.geometry.s;
        let (b, c, k) = (self.geometry.b, self.geometry.c, &self.moments);
        Matrix3::new(
            qs * b * k.C_l_delta_a,
            0.0,
            qs * b * k.C_l_delta_r,
            0.0,
            qs * c * k.C_m_delta_e,
            0.0,
            qs * b * k.C_n_delta_a,
            0.0,
            qs * b * k.C_n_delta_r,
        )
    }

    /// G = J^-1 dM/d(delta) at `airspeed`: body angular acceleration (rows
    /// p, q, r) per rad of each surface (columns aileron, elevator, rudder),
    /// rad/s^2 per rad.
    pub fn effectiveness_at(&self, airspeed: f64) -> Matrix3<f64> {
        self.inertia_inverse() * self.control_moment_derivatives(airspeed)
    }

    /// G at the trim airspeed in the configurations' form: the nominal every
    /// controller kind is given.
    pub fn nominal_effectiveness(&self) -> EffectivenessMatrix {
        EffectivenessMatrix::from(&self.effectiveness_at(self.trim.airspeed))
    }

    /// The per-axis rate damping and attitude stiffness at trim (see
    /// `NaturalDynamics`), the diagonal of `J^-1` times the moment
    /// derivatives with respect to the rates and to (roll, pitch, yaw).
    pub fn natural_dynamics(&self) -> NaturalDynamics {
        let v = self.trim.airspeed;
        let qs = self.dynamic_pressure(v) * self.geometry.s;
        let (b, c, k) = (self.geometry.b, self.geometry.c, &self.moments);
        // Moments per rad/s of (p, q, r) and per rad of (phi, theta, psi);
        // beta = -(psi - course), alpha = alpha_trim + (theta - theta_trim).
        let per_rate = Matrix3::new(
            qs * b * b / (2.0 * v) * k.C_l_p,
            0.0,
            qs * b * b / (2.0 * v) * k.C_l_r,
            0.0,
            qs * c * c / (2.0 * v) * k.C_m_q,
            0.0,
            qs * b * b / (2.0 * v) * k.C_n_p,
            0.0,
            qs * b * b / (2.0 * v) * k.C_n_r,
        );
        let per_angle = Matrix3::new(
            0.0,
            0.0,
            -qs * b * k.C_l_beta,
            0.0,
            qs * c * k.C_m_alpha,
            0.0,
            0.0,
            0.0,
            -qs * b * k.C_n_beta,
        );
        let inv = self.inertia_inverse();
        let (a, s) = (inv * per_rate, inv * per_angle);
        NaturalDynamics {
            damping: Vector3::new(a[(0, 0)], a[(1, 1)], a[(2, 2)]),
            stiffness: Vector3::new(s[(0, 0)], s[(1, 1)], s[(2, 2)]),
        }
    }

    /// Surface deflections that hold the trim attitude with zero rates: the
    /// elevator cancels `C_m_0 + C_m_alpha alpha_trim`, aileron and rudder
    /// cancel `C_l_0` and `C_n_0`. Informational: a controller finds its
    /// trim itself (disturbance estimate or integrator).
    pub fn trim_deflections(&self) -> Vector3<f64> {
        let k = &self.moments;
        let elevator = -(k.C_m_0 + k.C_m_alpha * self.trim.alpha) / k.C_m_delta_e;
        let lateral =
            nalgebra::Matrix2::new(k.C_l_delta_a, k.C_l_delta_r, k.C_n_delta_a, k.C_n_delta_r);
        let ar = lateral
            .try_inverse()
            .map_or(nalgebra::Vector2::zeros(), |inv| {
                inv * nalgebra::Vector2::new(-k.C_l_0, -k.C_n_0)
            });
        Vector3::new(ar.x, elevator, ar.y)
    }
}

impl MomentCoefficients {
    /// Every coefficient with its key, in file order.
    pub fn named(&self) -> [(&'static str, f64); 16] {
        [
            ("C_l_0", self.C_l_0),
            ("C_l_beta", self.C_l_beta),
            ("C_l_p", self.C_l_p),
            ("C_l_r", self.C_l_r),
            ("C_l_delta_a", self.C_l_delta_a),
            ("C_l_delta_r", self.C_l_delta_r),
            ("C_m_0", self.C_m_0),
            ("C_m_alpha", self.C_m_alpha),
            ("C_m_q", self.C_m_q),
            ("C_m_delta_e", self.C_m_delta_e),
            ("C_n_0", self.C_n_0),
            ("C_n_beta", self.C_n_beta),
            ("C_n_p", self.C_n_p),
            ("C_n_r", self.C_n_r),
            ("C_n_delta_a", self.C_n_delta_a),
            ("C_n_delta_r", self.C_n_delta_r),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn aerosonde_effectiveness_is_the_documented_matrix() {
        // docs/controller.md: the p row (Jz L + Jxz N)/Gamma, the r row (Jxz L + Jx N)/Gamma.
        let g = AirframeModel::aerosonde().effectiveness_at(25.0);
        let want = Matrix3::new(
            130.8837, 0.0, -1.7964, 0.0, -36.1124, 0.0, 5.0117, 0.0, -24.8813,
        );
        assert!((g - want).amax() < 1e-3, "{g}");
        let ratio = AirframeModel::aerosonde().effectiveness_at(12.5)[(1, 1)] / g[(1, 1)];
        assert!((ratio - 0.25).abs() < 1e-12);
    }

    #[test]
    fn natural_dynamics_are_stable_for_the_aerosonde() {
        let n = AirframeModel::aerosonde().natural_dynamics();
        assert!(n.damping.iter().all(|&a| a < 0.0), "{:?}", n.damping);
        assert_eq!(n.stiffness.x, 0.0);
        assert!(
            n.stiffness.y < 0.0 && n.stiffness.z < 0.0,
            "{:?}",
            n.stiffness
        );
    }

    #[test]
    fn every_violation_is_reported_with_its_key() {
        let mut a = AirframeModel::aerosonde();
        a.inertia.jy = 0.0;
        a.inertia.jxz = 2.0;
        a.atmosphere.rho = f64::NAN;
        a.moments.C_n_r = f64::INFINITY;
        a.surfaces.rudder.min = 0.1;
        let fields: Vec<_> = a.validate().into_iter().map(|v| v.field).collect();
        assert_eq!(
            fields,
            [
                "inertia.jy",
                "atmosphere.rho",
                "inertia.jxz",
                "moments.C_n_r",
                "surfaces.rudder"
            ]
        );
        let mut a = AirframeModel::aerosonde();
        a.moments.C_m_delta_e = 0.0;
        assert_eq!(a.validate()[0].field, "moments.C_m_delta_e");
    }
}
