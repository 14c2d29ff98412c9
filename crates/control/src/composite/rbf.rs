//! Per-axis RBF networks approximating the unknown model terms f1 and f2.
//!
//! Axis i has one network per channel on `Z_i = (x1_hat_i, x2_hat_i)`, with
//! centres on a regular grid of the normalised plane `(x1 / attitude_span,
//! x2 / rate_span)` and
//!
//!     phi_j(Z) = exp(-|Z - c_j|^2 / b^2)                       (b = width)
//!     f_k_hat_i = A_k,i W_k,i^T phi(Z_i)                        (k = 1, 2)
//!     W_k,i'   = Gamma_k (phi(Z_i) err_k,i - sigma_k W_k,i),  |W| <= weight_limit
//!
//! The Gaussian is separable, `exp(-(dz1^2 + dz2^2)/b^2) = exp(-dz1^2/b^2)
//! exp(-dz2^2/b^2)`, so an n1 x n2 grid costs n1 + n2 exponentials, not n1 n2.
//! Storage is fixed-size: the grid capacity is MAX_GRID x MAX_GRID and the
//! configured counts select the active part; unused weights stay zero.

use nalgebra::{SMatrix, Vector3};
use serde::{Deserialize, Serialize};

use crate::config::RbfConfig;

/// Largest number of centres along one grid dimension.
pub const MAX_GRID: usize = 9;
/// Capacity of one network.
pub const MAX_CENTRES: usize = MAX_GRID * MAX_GRID;

/// Weights of one channel: column i belongs to axis i.
pub type Weights = SMatrix<f64, MAX_CENTRES, 3>;

fn centre(k: usize, n: usize) -> f64 {
    if n <= 1 {
        0.0
    } else {
        -1.0 + 2.0 * k as f64 / (n - 1) as f64
    }
}

/// Zero for a value below the normal range. A weight far from the flown
/// states decays geometrically and, after some ten thousand steps, would
/// become subnormal, and arithmetic on subnormals is about a hundred times
/// slower on x86 (it halved the whole step's speed). A value this small
/// (< 2.2e-308) moves no output by anything a double can show.
fn flush(x: f64) -> f64 {
    if x.abs() < f64::MIN_POSITIVE { 0.0 } else { x }
}

fn gaussians(z: f64, n: usize, inv_b2: f64, out: &mut [f64; MAX_GRID]) {
    for (k, o) in out.iter_mut().enumerate().take(n) {
        let d = z - centre(k, n);
        *o = flush((-d * d * inv_b2).exp());
    }
}

/// One axis of one layer: `w <- w decay + gain phi`, projected onto
/// `|w| <= limit`; returns `w^T phi` with the new weights.
fn layer(w: &mut [f64], phi: &[f64], decay: f64, gain: f64, limit: f64) -> f64 {
    let update = |w: &mut f64, p: f64| {
        let mut v = *w * decay + gain * p;
        if v.abs() > limit {
            v = limit.copysign(v);
        }
        v = flush(v);
        *w = v;
        v * p
    };
    // Four partial sums break the add-latency chain (floats do not
    // reassociate): centre k adds to sum k mod 4. Four named sums stay in
    // registers; an array indexed by `k % 4` went through the stack and
    // cost most of the step.
    let (mut s0, mut s1, mut s2, mut s3) = (0.0, 0.0, 0.0, 0.0);
    let mut ws = w.chunks_exact_mut(4);
    let mut ps = phi.chunks_exact(4);
    for (w, p) in (&mut ws).zip(&mut ps) {
        s0 += update(&mut w[0], p[0]);
        s1 += update(&mut w[1], p[1]);
        s2 += update(&mut w[2], p[2]);
        s3 += update(&mut w[3], p[3]);
    }
    let mut tail = [0.0; 3];
    for ((w, p), t) in ws
        .into_remainder()
        .iter_mut()
        .zip(ps.remainder())
        .zip(&mut tail)
    {
        *t = update(w, *p);
    }
    ((s0 + tail[0]) + (s1 + tail[1])) + ((s2 + tail[2]) + s3)
}

/// The two networks (kinematic channel W1, dynamic channel W2) of all axes.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RbfNetworks {
    pub w1: Weights,
    pub w2: Weights,
}

impl Default for RbfNetworks {
    fn default() -> Self {
        Self {
            w1: Weights::zeros(),
            w2: Weights::zeros(),
        }
    }
}

/// Which layers are in use, and the errors that drive them.
pub struct Adaptation<'a> {
    pub err1: &'a Vector3<f64>,
    pub err2: &'a Vector3<f64>,
    pub use1: bool,
    pub use2: bool,
}

impl RbfNetworks {
    /// One Euler step of the adaptive laws at `Z = (x1, x2)`, then the
    /// outputs `(W1^T phi, W2^T phi)` per axis with the new weights. A layer
    /// not in use (its output weights A are all zero) is neither adapted nor
    /// evaluated. Basis values are computed and consumed in one pass.
    pub fn adapt_and_evaluate(
        &mut self,
        cfg: &RbfConfig,
        x1: &Vector3<f64>,
        x2: &Vector3<f64>,
        a: &Adaptation<'_>,
        dt: f64,
    ) -> (Vector3<f64>, Vector3<f64>) {
        let n1 = cfg.attitude_centres as usize;
        let n2 = cfg.rate_centres as usize;
        let inv_b2 = 1.0 / (cfg.width * cfg.width);
        let limit = cfg.weight_limit;
        let decay1 = 1.0 - dt * cfg.gamma1 * cfg.sigma1;
        let decay2 = 1.0 - dt * cfg.gamma2 * cfg.sigma2;
        let (mut out1, mut out2) = (Vector3::zeros(), Vector3::zeros());
        let mut g1 = [0.0; MAX_GRID];
        let mut g2 = [0.0; MAX_GRID];
        let mut phi = [0.0; MAX_CENTRES];
        let n = n1 * n2;
        for axis in 0..3 {
            gaussians(x1[axis] / cfg.attitude_span, n1, inv_b2, &mut g1);
            gaussians(x2[axis] / cfg.rate_span, n2, inv_b2, &mut g2);
            for i in 0..n1 {
                for j in 0..n2 {
                    phi[i * n2 + j] = flush(g1[i] * g2[j]);
                }
            }
            let range = axis * MAX_CENTRES..axis * MAX_CENTRES + n;
            if a.use1 {
                out1[axis] = layer(
                    &mut self.w1.as_mut_slice()[range.clone()],
                    &phi[..n],
                    decay1,
                    dt * cfg.gamma1 * a.err1[axis],
                    limit,
                );
            }
            if a.use2 {
                out2[axis] = layer(
                    &mut self.w2.as_mut_slice()[range],
                    &phi[..n],
                    decay2,
                    dt * cfg.gamma2 * a.err2[axis],
                    limit,
                );
            }
        }
        (out1, out2)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `layer` as first written (sum k mod 4 in an array, no flush): the
    /// outputs the acceptance figures were recorded with.
    fn reference(w: &mut [f64], phi: &[f64], decay: f64, gain: f64, limit: f64) -> f64 {
        let mut acc = [0.0; 4];
        for (k, (w, p)) in w.iter_mut().zip(phi).enumerate() {
            let mut v = *w * decay + gain * p;
            if v.abs() > limit {
                v = limit.copysign(v);
            }
            *w = v;
            acc[k % 4] += v * p;
        }
        (acc[0] + acc[1]) + (acc[2] + acc[3])
    }

    #[test]
    fn the_layer_gives_the_bits_of_its_reference_for_every_grid_size() {
        for n in 0..=MAX_CENTRES {
            let phi: Vec<f64> = (0..n).map(|k| (-(k as f64 * 0.37).powi(2)).exp()).collect();
            let start: Vec<f64> = (0..n)
                .map(|k| ((k * 7919) % 13) as f64 * 0.31 - 2.0)
                .collect();
            let (mut a, mut b) = (start.clone(), start);
            let got = layer(&mut a, &phi, 0.999, 0.3, 1.5);
            let want = reference(&mut b, &phi, 0.999, 0.3, 1.5);
            assert_eq!(got.to_bits(), want.to_bits(), "{n} centres");
            assert_eq!(a, b, "{n} centres");
        }
    }

    #[test]
    fn a_weight_decaying_below_the_normal_range_is_zero() {
        let mut w = [1e-300, -1e-300, 0.5];
        let phi = [0.0, 0.0, 0.0];
        // 0.5^1100 is far below the smallest normal double, 2^-1022.
        for _ in 0..1100 {
            layer(&mut w, &phi, 0.5, 0.0, 10.0);
        }
        assert_eq!(w, [0.0, 0.0, 0.0]);
        assert!(w.iter().all(|v| v.to_bits() == 0), "{w:?}: +0.0, not -0.0");
    }
}
