//! The composite controller's closed loop on one axis, in discrete time: the
//! model the gain derivation checks stability and noise on.
//!
//! With `u = G_hat^-1 v` the controller asks each axis for an angular
//! acceleration v; the output filter smooths it to v_f and a true
//! effectiveness `rho` times the nominal delivers `rho v_f`. Per axis,
//! linearised (small angles, g1 = 1, surfaces not saturated, NN terms and
//! adaptation off, no fault), the plant over one control period T with the
//! command held is
//!
//!     x1' = x2,   x2' = a x2 + k x1 + rho v_f        (a: damping, k: stiffness)
//!
//! discretised exactly (zero-order hold). The controller step is the one of
//! `composite/`, with its discretisation, per step with y = x1 + n_y and
//! w = x2 + n_w (noise):
//!
//!     ytil    = y - x1_hat
//!     x1_hat += x2_hat T + (1 - e^{-C1 T}) ytil
//!     x2_hat += (v_f,prev + d2_hat + C2 ytil) T + (1 - e^{-L T}) (w - x2_hat)
//!     d2_hat += (1 - e^{-K2 T}) ((x2_hat,new - x2_hat)/T - v_f,prev - d2_hat)
//!     zeta1   = e^{-tau1 T} zeta1 + zeta2 T
//!     zeta2   = e^{-tau2 T} zeta2 + (v_f,prev - v_prev) T
//!     e1      = x1_hat - zeta1
//!     alpha  += (1 - e^{-T/theta_a}) (alpha0 - alpha),  alpha0 = -Ke1 e1 - C1 ytil - tau1 zeta1
//!     v       = -Ke2 (x2_hat - alpha - zeta2) - kappa e1 - d2_hat - C2 ytil - L (w - x2_hat)
//!               + (alpha0 - alpha)/theta_a - tau2 zeta2
//!     v_f     = the critically damped output filter of bandwidth w_f, v held over T
//!
//! (L = 0 without a gyro, and C1, C2, K2 are then the no-gyro values). The
//! state `s = (x1, x2, x1_hat, x2_hat, d2_hat, alpha, v_f, v, zeta1, zeta2,
//! f, f')` evolves linearly, `s(k+1) = M s(k) + N n(k)`; M and N are built
//! column by column from the step itself. The loop is stable when every
//! eigenvalue of M lies inside the unit circle, and the noise reaches the
//! surfaces as the stationary spread of the applied increment
//! `v_f(k) - v_f(k-1)`, from `P = M P M^T + N Q N^T`.

use nalgebra::{Matrix2, Matrix3, SMatrix, SVector, Vector2};

const N: usize = 12;
type State = SVector<f64, N>;
type Square = SMatrix<f64, N, N>;

// Indices into the state.
const X1: usize = 0;
const X2: usize = 1;
const VF: usize = 6;

/// Iterations the eigenvalues of M may take: LAPACK's 30 per eigenvalue (a
/// converging 12x12 takes some tens in all).
const SCHUR_ITERATIONS: usize = 30 * N;

/// One axis of the loop: the controller's gains on a step with or without
/// gyro rates, the control period, and the plant it flies.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisLoop {
    /// Control period, s.
    pub period: f64,
    pub ke1: f64,
    pub ke2: f64,
    /// Gain kappa on the backstepping cross term `g1^T e1` of the command.
    pub cross: f64,
    pub c1: f64,
    pub c2: f64,
    /// Gyro injection L; 0 on a step without gyro rates.
    pub gyro_gain: f64,
    pub k2: f64,
    pub tau1: f64,
    pub tau2: f64,
    pub filter_time_constant: f64,
    /// Whether the command cancels the observer's injections (C1 ytil, C2 ytil, L (w - x2_hat)).
    pub cancel_injections: bool,
    /// Bandwidth of the output filter, rad/s; infinite for none.
    pub output_bandwidth: f64,
    /// True effectiveness over nominal.
    pub rho: f64,
    /// The plant's own rate damping and attitude stiffness, 1/s and 1/s^2.
    pub damping: f64,
    pub stiffness: f64,
}

fn gain(k: f64, dt: f64) -> f64 {
    1.0 - (-k * dt).exp()
}

/// One step of the critically damped second-order filter `f'' = w^2 (v - f) - 2 w f'`
/// with v held, solved exactly (as `command_filter::Differentiator`).
pub(crate) fn output_filter_step(value: f64, rate: f64, input: f64, w: f64, dt: f64) -> (f64, f64) {
    if !w.is_finite() {
        return (input, 0.0);
    }
    let decay = (-w * dt).exp();
    let e0 = value - input;
    let c = rate + w * e0;
    (input + (e0 + c * dt) * decay, (rate - w * c * dt) * decay)
}

impl AxisLoop {
    /// The plant over one period with the command held: (Phi, Gamma) of the exact ZOH.
    fn plant(&self) -> (Matrix2<f64>, Vector2<f64>) {
        let augmented = Matrix3::new(
            0.0,
            1.0,
            0.0,
            self.stiffness,
            self.damping,
            self.rho,
            0.0,
            0.0,
            0.0,
        ) * self.period;
        let e = augmented.exp();
        (
            Matrix2::new(e[(0, 0)], e[(0, 1)], e[(1, 0)], e[(1, 1)]),
            Vector2::new(e[(0, 2)], e[(1, 2)]),
        )
    }

    /// One step from `s` with attitude and gyro noise `(n_y, n_w)`.
    fn step(&self, s: &State, noise: (f64, f64), plant: &(Matrix2<f64>, Vector2<f64>)) -> State {
        let t = self.period;
        let (x1h, x2h, d2h, alpha, vf_prev, v_prev) = (s[2], s[3], s[4], s[5], s[6], s[7]);
        let (z1, z2, f, fr) = (s[8], s[9], s[10], s[11]);
        let y = s[X1] + noise.0;
        let w = s[X2] + noise.1;
        let ytil = y - x1h;
        let x1h_new = x1h + x2h * t + gain(self.c1, t) * ytil;
        let x2h_new =
            x2h + (vf_prev + d2h + self.c2 * ytil) * t + gain(self.gyro_gain, t) * (w - x2h);
        let d2h_new = d2h + gain(self.k2, t) * ((x2h_new - x2h) / t - vf_prev - d2h);
        let z1_new = (-self.tau1 * t).exp() * z1 + z2 * t;
        let z2_new = (-self.tau2 * t).exp() * z2 + (vf_prev - v_prev) * t;
        let e1 = x1h_new - z1_new;
        let ce = if self.cancel_injections { 1.0 } else { 0.0 };
        let alpha0 = -self.ke1 * e1 - ce * self.c1 * ytil - self.tau1 * z1_new;
        let alpha_new = alpha + gain(1.0 / self.filter_time_constant, t) * (alpha0 - alpha);
        let alpha_dot = (alpha0 - alpha_new) / self.filter_time_constant;
        let e2 = x2h_new - alpha_new - z2_new;
        let v = -self.ke2 * e2
            - self.cross * e1
            - d2h_new
            - ce * (self.c2 * ytil + self.gyro_gain * (w - x2h_new))
            + alpha_dot
            - self.tau2 * z2_new;
        let (f_new, fr_new) = output_filter_step(f, fr, v, self.output_bandwidth, t);
        let (phi, gamma) = plant;
        let x = phi * Vector2::new(s[X1], s[X2]) + gamma * f_new;
        State::from([
            x[0], x[1], x1h_new, x2h_new, d2h_new, alpha_new, f_new, v, z1_new, z2_new, f_new,
            fr_new,
        ])
    }

    fn finite(&self) -> bool {
        [
            self.period,
            self.ke1,
            self.ke2,
            self.cross,
            self.c1,
            self.c2,
            self.gyro_gain,
            self.k2,
            self.tau1,
            self.tau2,
            self.filter_time_constant,
            self.rho,
            self.damping,
            self.stiffness,
        ]
        .iter()
        .all(|v| v.is_finite())
            && self.period > 0.0
            && self.filter_time_constant > 0.0
    }

    /// M and the noise columns of N (attitude noise, gyro noise).
    fn matrices(&self) -> (Square, State, State) {
        let plant = self.plant();
        let mut m = Square::zeros();
        for j in 0..N {
            m.set_column(j, &self.step(&State::ith(j, 1.0), (0.0, 0.0), &plant));
        }
        let zero = State::zeros();
        (
            m,
            self.step(&zero, (1.0, 0.0), &plant),
            self.step(&zero, (0.0, 1.0), &plant),
        )
    }

    /// The eigenvalues of M as (|z|, damping ratio of the matching
    /// continuous pole `s = ln(z) / T`), for every mode.
    pub fn modes(&self) -> Option<Vec<(f64, f64)>> {
        if !self.finite() {
            return None;
        }
        let (m, _, _) = self.matrices();
        // Bounded: nalgebra's `complex_eigenvalues` iterates until the
        // Schur form converges, which a badly scaled M (gains near zero
        // against a filter near infinity) never does. Not converging counts
        // as not stable.
        let schur = m.try_schur(f64::EPSILON, SCHUR_ITERATIONS)?;
        Some(
            schur
                .complex_eigenvalues()
                .iter()
                .map(|z| {
                    let r = z.norm();
                    if r < 1e-12 {
                        return (0.0, 1.0);
                    }
                    let (re, im) = (r.ln(), z.im.atan2(z.re));
                    (r, -re / (re * re + im * im).sqrt())
                })
                .collect(),
        )
    }

    /// The standard deviation of the applied command's increment per step
    /// (in the axis's angular-acceleration units, rad/s^2) for white
    /// attitude and gyro noise of standard deviations `sigma_y` (rad) and
    /// `sigma_w` (rad/s, ignored when the loop has no gyro). Infinite when
    /// the loop is unstable.
    pub fn increment_noise(&self, sigma_y: f64, sigma_w: f64) -> f64 {
        if !self.finite() {
            return f64::INFINITY;
        }
        let (m, ny, nw) = self.matrices();
        let sigma_w = if self.gyro_gain > 0.0 { sigma_w } else { 0.0 };
        let q = ny * ny.transpose() * sigma_y.powi(2) + nw * nw.transpose() * sigma_w.powi(2);
        // P = sum_k M^k Q M^k^T by doubling: after j rounds it holds 2^j terms.
        let (mut a, mut p) = (m, q);
        for _ in 0..16 {
            p += a * p * a.transpose();
            a = a * a;
            if !p.iter().all(|v| v.is_finite()) || p.amax() > 1e12 {
                return f64::INFINITY;
            }
        }
        if a.amax() > 1e-6 {
            // M^65536 has not decayed: the loop does not settle.
            return f64::INFINITY;
        }
        // du = v_f(k+1) - v_f(k) = e^T (M - I) s(k) + e^T N n(k).
        let row = (m - Square::identity()).row(VF).transpose();
        let var = (row.transpose() * p * row)[0]
            + (ny[VF] * sigma_y).powi(2)
            + (nw[VF] * sigma_w).powi(2);
        var.max(0.0).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn aerosonde_pitch(rho: f64) -> AxisLoop {
        AxisLoop {
            period: 0.01,
            ke1: 5.0,
            ke2: 10.0,
            cross: 1.0,
            c1: 4.0,
            c2: 4.0,
            gyro_gain: 50.0,
            k2: 30.0,
            tau1: 5.0,
            tau2: 5.0,
            filter_time_constant: 0.02,
            output_bandwidth: f64::INFINITY,
            cancel_injections: true,
            rho,
            damping: 0.0,
            stiffness: 0.0,
        }
    }

    fn largest_radius(a: &AxisLoop) -> f64 {
        a.modes().unwrap().iter().fold(0.0, |r, m| r.max(m.0))
    }

    #[test]
    fn an_effectiveness_error_moves_the_modes() {
        // Stable as designed, but a plant with a third of the authority is
        // not: why the derivation checks the whole range of rho.
        for rho in [0.5, 1.0, 2.0, 3.0] {
            assert!(largest_radius(&aerosonde_pitch(rho)) < 1.0, "rho {rho}");
        }
        assert!(largest_radius(&aerosonde_pitch(1.0 / 3.0)) >= 1.0);
    }

    #[test]
    fn a_per_step_gain_beyond_two_is_unstable() {
        // ke2 T = 2.5: the rate loop overshoots itself every step.
        let a = AxisLoop {
            ke2: 250.0,
            ..aerosonde_pitch(1.0)
        };
        assert!(largest_radius(&a) > 1.0);
        assert_eq!(a.increment_noise(1e-3, 1e-3), f64::INFINITY);
    }

    #[test]
    fn the_output_filter_lowers_the_noise_on_the_surfaces() {
        let noise = |w: f64| {
            AxisLoop {
                output_bandwidth: w,
                ..aerosonde_pitch(1.0)
            }
            .increment_noise(1e-3, 2e-3)
        };
        let (none, fast, slow) = (noise(f64::INFINITY), noise(100.0), noise(30.0));
        assert!(
            none.is_finite() && fast < none && slow < fast,
            "{none} {fast} {slow}"
        );
    }

    #[test]
    fn without_a_gyro_the_gyro_noise_does_not_count() {
        let a = AxisLoop {
            gyro_gain: 0.0,
            c1: 20.0,
            c2: 150.0,
            ..aerosonde_pitch(1.0)
        };
        assert_eq!(a.increment_noise(1e-3, 0.0), a.increment_noise(1e-3, 1.0));
    }

    #[test]
    fn invalid_gains_have_no_modes() {
        assert!(
            AxisLoop {
                period: 0.0,
                ..aerosonde_pitch(1.0)
            }
            .modes()
            .is_none()
        );
        assert!(
            AxisLoop {
                ke1: f64::NAN,
                ..aerosonde_pitch(1.0)
            }
            .modes()
            .is_none()
        );
    }
}
