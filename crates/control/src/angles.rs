//! Angle wrapping and the Euler kinematic matrix of the attitude channel.
//!
//! `x1' = R(phi, theta) x2` maps body rates (p, q, r) to Euler-angle rates
//! (phi', theta', psi'); it is pure geometry and known exactly.

use nalgebra::{Matrix3, Matrix3x2, Vector3};
use std::f64::consts::PI;

/// Largest |cos(theta)| floor used by `R` and `R^-1`: keeps both finite at the
/// kinematic singularity (theta = +/-90 deg) at the cost of accuracy there.
const MIN_COS_THETA: f64 = 1e-3;

/// One degree, rad: the unit the presets and the observer's rules are written in.
pub(crate) const DEG: f64 = PI / 180.0;

/// Wraps an angle to (-pi, pi].
pub fn wrap_angle(a: f64) -> f64 {
    // rem_euclid lands in [0, 2 pi); shifting the upper half gives (-pi, pi].
    let r = a.rem_euclid(2.0 * PI);
    if r > PI { r - 2.0 * PI } else { r }
}

/// Wraps every component (roll and pitch errors stay far from pi in flight,
/// so wrapping them is harmless; yaw needs it).
pub fn wrap_vector(v: Vector3<f64>) -> Vector3<f64> {
    v.map(wrap_angle)
}

fn guarded_cos(theta: f64) -> f64 {
    let c = theta.cos();
    if c.abs() < MIN_COS_THETA {
        MIN_COS_THETA.copysign(c)
    } else {
        c
    }
}

/// The sines and cosines both matrices are made of, computed once.
struct Trig {
    sp: f64,
    cp: f64,
    st: f64,
    ct: f64,
}

impl Trig {
    fn at(phi: f64, theta: f64) -> Self {
        let (sp, cp) = phi.sin_cos();
        Self {
            sp,
            cp,
            st: theta.sin(),
            ct: guarded_cos(theta),
        }
    }

    /// R(phi, theta): Euler rates = R * body rates.
    ///
    ///     [1  sin(phi) tan(theta)  cos(phi) tan(theta)]
    ///     [0  cos(phi)            -sin(phi)           ]
    ///     [0  sin(phi)/cos(theta)  cos(phi)/cos(theta)]
    fn kinematics(&self) -> Matrix3<f64> {
        let Trig { sp, cp, st, ct } = *self;
        let tt = st / ct;
        Matrix3::new(1.0, sp * tt, cp * tt, 0.0, cp, -sp, 0.0, sp / ct, cp / ct)
    }

    /// R(phi, theta)^-1: body rates = R^-1 * Euler rates.
    ///
    ///     [1   0         -sin(theta)        ]
    ///     [0   cos(phi)   sin(phi) cos(theta)]
    ///     [0  -sin(phi)   cos(phi) cos(theta)]
    fn inverse(&self) -> Matrix3<f64> {
        let Trig { sp, cp, st, ct } = *self;
        Matrix3::new(1.0, 0.0, -st, 0.0, cp, sp * ct, 0.0, -sp, cp * ct)
    }
}

/// R(phi, theta): Euler rates = R * body rates (see `Trig::kinematics`).
pub fn euler_kinematics(phi: f64, theta: f64) -> Matrix3<f64> {
    Trig::at(phi, theta).kinematics()
}

/// `d(R(phi, theta) w)/d(phi, theta)`: how the Euler rates of body rates
/// `w` move with the attitude they are taken at (R does not depend on yaw),
/// with the same guard on cos(theta) as R.
pub fn kinematics_slope(phi: f64, theta: f64, w: &Vector3<f64>) -> Matrix3x2<f64> {
    let Trig { sp, cp, st, ct } = Trig::at(phi, theta);
    let (q, r) = (w[1], w[2]);
    let turn = q * cp - r * sp;
    let lift = q * sp + r * cp;
    Matrix3x2::new(
        turn * st / ct,
        lift / (ct * ct),
        -lift,
        0.0,
        turn / ct,
        lift * st / (ct * ct),
    )
}

/// R(phi, theta)^-1: body rates = R^-1 * Euler rates.
pub fn euler_kinematics_inverse(phi: f64, theta: f64) -> Matrix3<f64> {
    Trig::at(phi, theta).inverse()
}

/// R and R^-1 at one attitude, from one evaluation of the sines and cosines.
pub fn euler_kinematics_and_inverse(phi: f64, theta: f64) -> (Matrix3<f64>, Matrix3<f64>) {
    let trig = Trig::at(phi, theta);
    (trig.kinematics(), trig.inverse())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_lands_in_half_open_interval() {
        assert_eq!(wrap_angle(PI), PI);
        assert_eq!(wrap_angle(-PI), PI);
        assert!((wrap_angle(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((wrap_angle(-7.0) - (-7.0 + 2.0 * PI)).abs() < 1e-12);
        assert_eq!(wrap_angle(0.3), 0.3);
    }

    #[test]
    fn inverse_is_inverse() {
        for &(phi, theta) in &[(0.3, -0.2), (-1.2, 1.0), (2.5, 0.4)] {
            let m = euler_kinematics(phi, theta) * euler_kinematics_inverse(phi, theta);
            assert!((m - Matrix3::identity()).norm() < 1e-12, "{m}");
        }
    }
}
