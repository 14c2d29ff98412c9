//! The rigid-body rotational dynamics of the airframe: Euler kinematics,
//! Euler's equation with the `Jxz` product of inertia, the aerodynamic
//! moments of `aerodynamics.rs`, a disturbance added to the angular
//! accelerations, integrated with classical RK4.
//!
//! ```text
//! x1' = R(phi, theta) x2                            x1 = (phi, theta, psi)
//! x2' = J^-1 (M_aero(x1, x2, sat(delta)) - x2 x J x2) + d(t)     x2 = (p, q, r)
//! ```
//!
//! The surface command is held constant over a step (zero-order hold) and
//! saturated by the plant itself: whatever a controller asks for, the
//! surfaces never go past their limits.

use nalgebra::{Matrix3, Vector3};

use crate::aerodynamics::{flow_angles, moments};
use crate::airframe::Airframe;
use skyhold_control::{SurfaceLimits, coordinated_turn_rate, wrap_angle};

/// Rotational state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct State {
    /// Euler angles (roll, pitch, yaw), rad; yaw kept in (-pi, pi].
    pub attitude: Vector3<f64>,
    /// Body rates (p, q, r), rad/s.
    pub rates: Vector3<f64>,
}

#[derive(Debug, Clone)]
pub struct Plant {
    airframe: Airframe,
    inertia: Matrix3<f64>,
    inertia_inv: Matrix3<f64>,
    airspeed: f64,
    course: f64,
    /// Whether the flight path turns with the bank (a coordinated turn,
    /// `chi' = g tan(phi) / V`) instead of being held (the gimbal reading).
    turning: bool,
    limits: SurfaceLimits,
    state: State,
}

impl Plant {
    /// A plant at `airspeed` flying the trim path of course `course` (rad),
    /// starting from `state`, with its airframe's surface limits. With
    /// `turning`, the path turns with the bank.
    pub fn new(
        airframe: &Airframe,
        airspeed: f64,
        course: f64,
        turning: bool,
        state: State,
    ) -> Self {
        Self {
            inertia: airframe.inertia_matrix(),
            inertia_inv: airframe.inertia_inverse(),
            limits: airframe.surfaces,
            airframe: airframe.clone(),
            airspeed,
            course,
            turning,
            state,
        }
    }

    /// The true sideslip at `state`, rad: the nose's angle off the path
    /// (`flow_angles`), positive with the wind from the right.
    pub fn sideslip(&self, state: &State) -> f64 {
        flow_angles(&self.airframe, &state.attitude, self.course).beta
    }

    /// The course of the flight path now, rad.
    pub fn course(&self) -> f64 {
        self.course
    }

    pub fn limits(&self) -> SurfaceLimits {
        self.limits
    }

    pub fn state(&self) -> State {
        self.state
    }

    pub fn airspeed(&self) -> f64 {
        self.airspeed
    }

    /// The deflections the surfaces actually take for `command`.
    pub fn saturate(&self, command: &Vector3<f64>) -> Vector3<f64> {
        saturate(&self.limits, command)
    }

    /// Angular acceleration without the disturbance: `f2(x) + G delta`.
    pub fn angular_acceleration(&self, state: &State, deflection: &Vector3<f64>) -> Vector3<f64> {
        let flow = flow_angles(&self.airframe, &state.attitude, self.course);
        let m = moments(
            &self.airframe,
            self.airspeed,
            flow,
            &state.rates,
            deflection,
        );
        let w = state.rates;
        self.inertia_inv * (m - w.cross(&(self.inertia * w)))
    }

    fn derivative(
        &self,
        state: &State,
        deflection: &Vector3<f64>,
        disturbance: &Vector3<f64>,
    ) -> State {
        let (phi, theta) = (state.attitude.x, state.attitude.y);
        State {
            attitude: euler_rates(phi, theta) * state.rates,
            rates: self.angular_acceleration(state, deflection) + disturbance,
        }
    }

    /// Advances by `h` seconds with the surface command held (and saturated)
    /// over the step. `disturbance(t)` gives d at the start, middle and end of
    /// the step, as RK4 needs.
    pub fn step(
        &mut self,
        t: f64,
        h: f64,
        command: &Vector3<f64>,
        disturbance: impl Fn(f64) -> Vector3<f64>,
    ) {
        let delta = self.saturate(command);
        let (d0, dm, d1) = (disturbance(t), disturbance(t + 0.5 * h), disturbance(t + h));
        let s = self.state;
        let add = |a: &State, k: &State, f: f64| State {
            attitude: a.attitude + k.attitude * f,
            rates: a.rates + k.rates * f,
        };
        let k1 = self.derivative(&s, &delta, &d0);
        let k2 = self.derivative(&add(&s, &k1, 0.5 * h), &delta, &dm);
        let k3 = self.derivative(&add(&s, &k2, 0.5 * h), &delta, &dm);
        let k4 = self.derivative(&add(&s, &k3, h), &delta, &d1);
        let mut next = State {
            attitude: s.attitude
                + (k1.attitude + 2.0 * k2.attitude + 2.0 * k3.attitude + k4.attitude) * (h / 6.0),
            rates: s.rates + (k1.rates + 2.0 * k2.rates + 2.0 * k3.rates + k4.rates) * (h / 6.0),
        };
        next.attitude.z = wrap_angle(next.attitude.z);
        if self.turning {
            // The path turns with the mean bank over the step.
            let phi = 0.5 * (s.attitude.x + next.attitude.x);
            self.course = wrap_angle(self.course + coordinated_turn_rate(phi, self.airspeed) * h);
        }
        self.state = next;
    }
}

/// R(phi, theta): Euler-angle rates from body rates. Singular at
/// theta = +/-90 deg, far outside the envelope the runner allows.
pub fn euler_rates(phi: f64, theta: f64) -> Matrix3<f64> {
    let (sp, cp) = phi.sin_cos();
    let (st, ct) = theta.sin_cos();
    Matrix3::new(
        1.0,
        sp * st / ct,
        cp * st / ct,
        0.0,
        cp,
        -sp,
        0.0,
        sp / ct,
        cp / ct,
    )
}

/// `command` within the surfaces' limits `l`, as the surfaces take it.
pub fn saturate(l: &SurfaceLimits, command: &Vector3<f64>) -> Vector3<f64> {
    Vector3::new(
        command.x.clamp(l.aileron.min, l.aileron.max),
        command.y.clamp(l.elevator.min, l.elevator.max),
        command.z.clamp(l.rudder.min, l.rudder.max),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    fn trim_plant(airframe: &Airframe) -> Plant {
        let state = State {
            attitude: Vector3::new(0.0, airframe.trim.theta, 0.0),
            rates: Vector3::zeros(),
        };
        Plant::new(airframe, airframe.trim.airspeed, 0.0, false, state)
    }

    #[test]
    fn trim_is_an_equilibrium() {
        let a = Airframe::aerosonde();
        let mut plant = trim_plant(&a);
        let trim = a.trim_deflections();
        for k in 0..2000 {
            plant.step(k as f64 * 1e-3, 1e-3, &trim, |_| Vector3::zeros());
        }
        let s = plant.state();
        assert!(
            (s.attitude - Vector3::new(0.0, a.trim.theta, 0.0)).norm() < 1e-9,
            "{:?}",
            s
        );
        assert!(s.rates.norm() < 1e-9);
    }

    #[test]
    fn effectiveness_matches_the_response_to_a_surface_step() {
        let a = Airframe::aerosonde();
        let plant = trim_plant(&a);
        let state = plant.state();
        let trim = a.trim_deflections();
        let g = a.effectiveness_at(a.trim.airspeed);
        for j in 0..3 {
            let mut d = trim;
            d[j] += 0.01;
            let dw = (plant.angular_acceleration(&state, &d)
                - plant.angular_acceleration(&state, &trim))
                / 0.01;
            assert!(
                (dw - g.column(j)).norm() < 1e-9,
                "column {j}: {dw} vs {}",
                g.column(j)
            );
        }
        // Second-edition Aerosonde: diagonal-dominant, aileron rolls, elevator
        // pitches nose down for positive deflection, rudder yaws left.
        assert!(
            g[(0, 0)] > 100.0 && g[(1, 1)] < -30.0 && g[(2, 2)] < -20.0,
            "{g}"
        );
        assert!(g[(0, 2)].abs() < 0.1 * g[(0, 0)].abs());
    }

    #[test]
    fn saturation_is_applied_by_the_plant() {
        let a = Airframe::aerosonde();
        let mut free = trim_plant(&a);
        let mut clipped = trim_plant(&a);
        free.step(
            0.0,
            1e-3,
            &Vector3::new(a.surfaces.aileron.max, 0.0, 0.0),
            |_| Vector3::zeros(),
        );
        clipped.step(0.0, 1e-3, &Vector3::new(5.0, 0.0, 0.0), |_| {
            Vector3::zeros()
        });
        assert_eq!(free.state(), clipped.state());
    }

    #[test]
    fn rk4_converges_at_fourth_order() {
        // Halving the step must cut the error by about 16 on a nonlinear free response.
        let a = Airframe::aerosonde();
        let run = |h: f64| {
            let mut p = trim_plant(&a);
            p.state.rates = Vector3::new(1.0, 0.5, -0.5);
            let n = (0.5 / h).round() as usize;
            for k in 0..n {
                p.step(k as f64 * h, h, &a.trim_deflections(), |t| {
                    Vector3::new(t.sin(), 0.0, 0.0)
                });
            }
            p.state()
        };
        let reference = run(1e-4);
        let e1 = (run(4e-3).rates - reference.rates).norm();
        let e2 = (run(2e-3).rates - reference.rates).norm();
        assert!(e1 / e2 > 10.0, "{e1} {e2}");
    }
}
