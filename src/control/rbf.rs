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

use nalgebra::{SMatrix, SVector, Vector3};
use serde::{Deserialize, Serialize};

use super::config::RbfConfig;

/// Largest number of centres along one grid dimension.
pub const MAX_GRID: usize = 9;
/// Capacity of one network.
pub const MAX_CENTRES: usize = MAX_GRID * MAX_GRID;

/// Basis values of one axis (only the first `active` entries are meaningful).
pub type Basis = SVector<f64, MAX_CENTRES>;
/// Weights of one channel: column i belongs to axis i.
pub type Weights = SMatrix<f64, MAX_CENTRES, 3>;

/// The basis vectors of the three axes.
#[derive(Debug, Clone, Copy)]
pub struct AxisBases {
    pub phi: [Basis; 3],
    pub active: usize,
}

fn centre(k: usize, n: usize) -> f64 {
    if n <= 1 {
        0.0
    } else {
        -1.0 + 2.0 * k as f64 / (n - 1) as f64
    }
}

fn gaussians(z: f64, n: usize, inv_b2: f64, out: &mut [f64; MAX_GRID]) {
    for (k, o) in out.iter_mut().enumerate().take(n) {
        let d = z - centre(k, n);
        *o = (-d * d * inv_b2).exp();
    }
}

/// phi(Z_i) for each axis i, from the attitude and rate estimates.
pub fn bases(cfg: &RbfConfig, x1: &Vector3<f64>, x2: &Vector3<f64>) -> AxisBases {
    let n1 = cfg.attitude_centres as usize;
    let n2 = cfg.rate_centres as usize;
    let inv_b2 = 1.0 / (cfg.width * cfg.width);
    let mut out = AxisBases {
        phi: [Basis::zeros(); 3],
        active: n1 * n2,
    };
    let mut g1 = [0.0; MAX_GRID];
    let mut g2 = [0.0; MAX_GRID];
    for axis in 0..3 {
        gaussians(x1[axis] / cfg.attitude_span, n1, inv_b2, &mut g1);
        gaussians(x2[axis] / cfg.rate_span, n2, inv_b2, &mut g2);
        let phi = &mut out.phi[axis];
        for i in 0..n1 {
            for j in 0..n2 {
                phi[i * n2 + j] = g1[i] * g2[j];
            }
        }
    }
    out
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

fn output(w: &Weights, b: &AxisBases) -> Vector3<f64> {
    Vector3::from_fn(|axis, _| {
        let col = w.column(axis);
        (0..b.active).map(|j| col[j] * b.phi[axis][j]).sum()
    })
}

fn adapt(
    w: &mut Weights,
    b: &AxisBases,
    err: &Vector3<f64>,
    gamma: f64,
    sigma: f64,
    limit: f64,
    dt: f64,
) {
    for axis in 0..3 {
        for j in 0..b.active {
            let wij = w[(j, axis)];
            let next = wij + dt * gamma * (b.phi[axis][j] * err[axis] - sigma * wij);
            // Projection onto the box |w| <= limit keeps the weights bounded
            // even when sigma is zero.
            w[(j, axis)] = next.clamp(-limit, limit);
        }
    }
}

impl RbfNetworks {
    /// W1^T phi per axis (before the output weight A1).
    pub fn kinematic(&self, b: &AxisBases) -> Vector3<f64> {
        output(&self.w1, b)
    }

    /// W2^T phi per axis (before the output weight A2).
    pub fn dynamic(&self, b: &AxisBases) -> Vector3<f64> {
        output(&self.w2, b)
    }

    /// One Euler step of both adaptive laws.
    pub fn adapt(
        &mut self,
        cfg: &RbfConfig,
        b: &AxisBases,
        err1: &Vector3<f64>,
        err2: &Vector3<f64>,
        dt: f64,
    ) {
        adapt(
            &mut self.w1,
            b,
            err1,
            cfg.gamma1,
            cfg.sigma1,
            cfg.weight_limit,
            dt,
        );
        adapt(
            &mut self.w2,
            b,
            err2,
            cfg.gamma2,
            cfg.sigma2,
            cfg.weight_limit,
            dt,
        );
    }
}
