//! Whether a scenario asks what the surfaces can do: the steady deflections
//! that hold its final reference against its largest disturbance, from the
//! airframe's own moment model, compared with the surface limits.
//!
//! At the final reference attitude x1_r (with, in the coordinated yaw mode,
//! the steady turn's body rates `R(x1_r)^-1 (0, 0, g tan(phi_r) / V)` and no
//! sideslip, the path turning with the nose) the plant is in equilibrium when
//!
//!     J^-1 (M(x1_r, x2_r, delta) - x2_r x J x2_r) + d = 0,   M(., ., delta) = M0 + B delta
//!     delta = B^-1 (x2_r x J x2_r - J d - M0)
//!
//! for every corner d of the disturbance (the gust on or off, each harmonic
//! at either sign of its amplitude). The share of each surface's limit on the
//! side it is used is reported; above 1 the reference is infeasible for any
//! controller, and a scenario graded on it says so instead of failing it.

use nalgebra::Vector3;

use crate::aerodynamics::{FlowAngles, moments};
use crate::airframe::Airframe;
use crate::metrics::SurfaceValues;
use crate::scenario::Scenario;
use skyhold_control::{YawMode, coordinated_turn_rate, euler_kinematics_inverse};

/// The largest share of each surface's limit the reference needs.
pub fn required_surface_share(scenario: &Scenario, airframe: &Airframe) -> SurfaceValues {
    let (x1, _) = scenario.reference_at(scenario.duration, airframe.trim.theta);
    let v = scenario.airspeed.unwrap_or(airframe.trim.airspeed);
    let (x2, flow) = match scenario.yaw_mode {
        YawMode::Track => (
            Vector3::zeros(),
            FlowAngles {
                alpha: airframe.trim.alpha + (x1.y - airframe.trim.theta),
                beta: -skyhold_control::wrap_angle(x1.z - scenario.course),
            },
        ),
        YawMode::Coordinated => (
            euler_kinematics_inverse(x1.x, x1.y)
                * Vector3::new(0.0, 0.0, coordinated_turn_rate(x1.x, v)),
            FlowAngles {
                alpha: airframe.trim.alpha + (x1.y - airframe.trim.theta),
                beta: 0.0,
            },
        ),
    };
    let j = airframe.inertia_matrix();
    let m0 = moments(airframe, v, flow, &x2, &Vector3::zeros());
    let b = airframe.control_moment_derivatives(v);
    let Some(b_inv) = b.try_inverse() else {
        return SurfaceValues {
            aileron: f64::INFINITY,
            elevator: f64::INFINITY,
            rudder: f64::INFINITY,
        };
    };
    let gust = if scenario.gust.enabled {
        scenario.gust.amplitude
    } else {
        Vector3::zeros()
    };
    let harmonic = if scenario.harmonic.enabled {
        scenario.harmonic.amplitude
    } else {
        Vector3::zeros()
    };
    let limits = [
        airframe.surfaces.aileron,
        airframe.surfaces.elevator,
        airframe.surfaces.rudder,
    ];
    let mut share = [0.0f64; 3];
    for gust_on in [false, true] {
        for corner in 0..8 {
            let sign = |k: usize| if corner >> k & 1 == 1 { 1.0 } else { -1.0 };
            let d = if gust_on { gust } else { Vector3::zeros() }
                + Vector3::new(sign(0), sign(1), sign(2)).component_mul(&harmonic);
            let delta = b_inv * (x2.cross(&(j * x2)) - j * d - m0);
            for (i, s) in share.iter_mut().enumerate() {
                let limit = if delta[i] >= 0.0 {
                    limits[i].max
                } else {
                    -limits[i].min
                };
                *s = s.max(delta[i].abs() / limit);
            }
        }
    }
    SurfaceValues {
        aileron: share[0],
        elevator: share[1],
        rudder: share[2],
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::airframe::AirframeFile;

    #[test]
    fn the_paper_scenario_is_feasible_on_the_aerosonde() {
        let s = required_surface_share(&Scenario::paper(), &Airframe::aerosonde());
        assert!(
            s.aileron < 1.0 && s.elevator < 1.0 && s.rudder < 1.0,
            "{s:?}"
        );
        // The composite holds about -21 deg of the -25 available (docs/scenario.md).
        assert!(s.elevator > 0.8, "{s:?}");
    }

    #[test]
    fn a_sideslip_hold_beyond_the_rudder_is_reported() {
        let first = Airframe::from_toml_str(include_str!(
            "../../../airframes/aerosonde_first_edition.toml"
        ))
        .unwrap();
        let mut s = Scenario::paper();
        assert!(required_surface_share(&s, &first).rudder > 1.0);
        s.yaw_mode = YawMode::Coordinated;
        let share = required_surface_share(&s, &first);
        assert!(share.rudder < 1.0 && share.aileron < 1.0, "{share:?}");
    }
}
