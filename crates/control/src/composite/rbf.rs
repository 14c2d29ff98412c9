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
//! Storage is sized to the configuration: the layers in use (A_k not all
//! zero) on the configured grid, allocated with the session, so a 7 x 7 grid
//! with A1 = 0 keeps 147 weights rather than both layers at the MAX_GRID x
//! MAX_GRID capacity (486). Checkpoints keep the capacity layout (`Wide`), so
//! stored sessions read as they did.

use arrayvec::ArrayVec;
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

/// Which layers are stored, and how many centres each has per axis.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Layout {
    centres: usize,
    layers: [bool; 2],
}

impl Layout {
    /// The grid of `cfg` with the layers `used` (kinematic W1, dynamic W2).
    pub fn new(cfg: &RbfConfig, used: [bool; 2]) -> Self {
        // Clamped so that a configuration not yet validated (a snapshot is
        // read before it is checked) still lays out within the capacity.
        let n = |c: u32| (c as usize).clamp(1, MAX_GRID);
        Self {
            centres: n(cfg.attitude_centres) * n(cfg.rate_centres),
            layers: used,
        }
    }

    /// What checkpoints store: both layers at the full capacity.
    const WIDE: Layout = Layout {
        centres: MAX_CENTRES,
        layers: [true, true],
    };

    fn len(&self) -> usize {
        self.layers.iter().filter(|&&l| l).count() * 3 * self.centres
    }

    /// Where the weights of `layer` for `axis` start, if the layer is stored.
    fn start(&self, layer: usize, axis: usize) -> Option<usize> {
        let before = self.layers[..layer].iter().filter(|&&l| l).count();
        self.layers[layer].then_some((before * 3 + axis) * self.centres)
    }
}

/// The two networks (kinematic channel W1, dynamic channel W2) of all axes,
/// layer by layer, axis by axis, centre by centre.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(into = "Wide", from = "Wide")]
pub struct RbfNetworks {
    layout: Layout,
    weights: Box<[f64]>,
}

/// Room for the weights of any layout: a step's copy to roll back to.
pub type SavedWeights = ArrayVec<f64, { 2 * 3 * MAX_CENTRES }>;

/// The weights as checkpoints store them, whatever the configuration uses.
#[derive(Serialize, Deserialize)]
struct Wide {
    w1: Weights,
    w2: Weights,
}

impl From<Wide> for RbfNetworks {
    fn from(w: Wide) -> Self {
        let weights = w.w1.iter().chain(w.w2.iter()).copied().collect();
        Self {
            layout: Layout::WIDE,
            weights,
        }
    }
}

impl From<RbfNetworks> for Wide {
    fn from(n: RbfNetworks) -> Self {
        let wide = n.relaid(Layout::WIDE);
        let (w1, w2) = wide.split_at(3 * MAX_CENTRES);
        Self {
            w1: Weights::from_column_slice(w1),
            w2: Weights::from_column_slice(w2),
        }
    }
}

impl RbfNetworks {
    /// All weights zero.
    pub fn new(layout: Layout) -> Self {
        Self {
            layout,
            weights: vec![0.0; layout.len()].into_boxed_slice(),
        }
    }

    /// The same weights in `layout`: what both hold is kept, what only
    /// `layout` holds starts at zero.
    fn relaid(&self, layout: Layout) -> Box<[f64]> {
        let mut weights = vec![0.0; layout.len()].into_boxed_slice();
        let n = self.layout.centres.min(layout.centres);
        for layer in 0..2 {
            for axis in 0..3 {
                if let (Some(from), Some(to)) =
                    (self.layout.start(layer, axis), layout.start(layer, axis))
                {
                    weights[to..to + n].copy_from_slice(&self.weights[from..from + n]);
                }
            }
        }
        weights
    }

    /// These weights stored as `layout` lays them out (a checkpoint's are
    /// read at the capacity). Weights outside it are dropped: a layer not in
    /// use, and centres past the grid, keep zero weights.
    pub fn conform(self, layout: Layout) -> Self {
        if self.layout == layout {
            return self;
        }
        Self {
            weights: self.relaid(layout),
            layout,
        }
    }

    /// The `n` weights of `layer` for `axis`, if the layer is stored. The
    /// layout is the configuration's (`conform`), so `n` fits; should a
    /// state ever not be, `get` leaves the layer out rather than index past.
    fn slot(&mut self, layer: usize, axis: usize, n: usize) -> Option<&mut [f64]> {
        let start = self.layout.start(layer, axis)?;
        self.weights.get_mut(start..start + n)
    }

    #[cfg(test)]
    pub(crate) fn weights(&self) -> &[f64] {
        &self.weights
    }

    pub fn save(&self, saved: &mut SavedWeights) {
        saved.clear();
        // Never short: no layout holds more than the capacity (`Layout::WIDE`).
        let _ = saved.try_extend_from_slice(&self.weights);
    }

    /// Back to what `save` kept. A step never changes the layout, so the
    /// lengths agree; zipped all the same, because this runs while
    /// unwinding from a panic, where a second one would abort the process.
    pub fn restore(&mut self, saved: &SavedWeights) {
        for (w, s) in self.weights.iter_mut().zip(saved) {
            *w = *s;
        }
    }
}

impl Default for RbfNetworks {
    /// No layers, nothing stored: what a state holds while its weights are
    /// being put back (no allocation).
    fn default() -> Self {
        Self {
            layout: Layout {
                centres: 0,
                layers: [false, false],
            },
            weights: Box::default(),
        }
    }
}

/// The errors that drive the two layers.
pub struct Adaptation<'a> {
    pub err1: &'a Vector3<f64>,
    pub err2: &'a Vector3<f64>,
}

impl RbfNetworks {
    /// One Euler step of the adaptive laws at `Z = (x1, x2)`, then the
    /// outputs `(W1^T phi, W2^T phi)` per axis with the new weights. A layer
    /// not in use (its output weights A are all zero) is not stored, so it is
    /// neither adapted nor evaluated and its output is zero. Basis values are
    /// computed and consumed in one pass.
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
            if let Some(w) = self.slot(0, axis, n) {
                out1[axis] = layer(w, &phi[..n], decay1, dt * cfg.gamma1 * a.err1[axis], limit);
            }
            if let Some(w) = self.slot(1, axis, n) {
                out2[axis] = layer(w, &phi[..n], decay2, dt * cfg.gamma2 * a.err2[axis], limit);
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

    fn grid(n1: u32, n2: u32) -> RbfConfig {
        let mut cfg = crate::presets::composite_default().rbf;
        cfg.attitude_centres = n1;
        cfg.rate_centres = n2;
        cfg
    }

    /// Weights numbered by where they sit: layer, axis, centre.
    fn numbered(layout: Layout) -> RbfNetworks {
        let mut n = RbfNetworks::new(layout);
        for layer in 0..2 {
            for axis in 0..3 {
                if let Some(w) = n.slot(layer, axis, layout.centres) {
                    for (j, w) in w.iter_mut().enumerate() {
                        *w = (layer * 1000 + axis * 100 + j + 1) as f64;
                    }
                }
            }
        }
        n
    }

    #[test]
    fn only_the_layers_in_use_are_stored_at_the_configured_grid() {
        assert_eq!(Layout::new(&grid(7, 7), [false, true]).len(), 3 * 49);
        assert_eq!(Layout::new(&grid(9, 5), [true, true]).len(), 2 * 3 * 45);
        assert_eq!(Layout::new(&grid(3, 4), [false, false]).len(), 0);
        assert_eq!(Layout::WIDE.len(), SavedWeights::new().capacity());
    }

    #[test]
    fn checkpoints_store_the_capacity_layout_and_read_back_the_same_weights() {
        for (n1, n2, used) in [
            (7, 7, [false, true]),
            (9, 9, [true, true]),
            (2, 5, [true, false]),
        ] {
            let layout = Layout::new(&grid(n1, n2), used);
            let networks = numbered(layout);
            let json = serde_json::to_value(&networks).unwrap();
            let w2 = json["w2"].as_array().unwrap();
            assert_eq!(w2.len(), 3 * MAX_CENTRES);
            // Column-major, axis by axis, as the capacity matrices always were.
            let n = layout.centres;
            let want = |axis: usize, j: usize| {
                if used[1] && j < n {
                    (1000 + axis * 100 + j + 1) as f64
                } else {
                    0.0
                }
            };
            for axis in 0..3 {
                for j in 0..MAX_CENTRES {
                    assert_eq!(
                        w2[axis * MAX_CENTRES + j].as_f64(),
                        Some(want(axis, j)),
                        "{n1}x{n2} axis {axis} centre {j}"
                    );
                }
            }
            let back: RbfNetworks = serde_json::from_value(json).unwrap();
            assert_eq!(back.layout, Layout::WIDE);
            assert_eq!(back.conform(layout), networks, "{n1}x{n2} {used:?}");
        }
    }

    #[test]
    fn a_failed_step_puts_back_exactly_the_saved_weights() {
        let layout = Layout::new(&grid(7, 7), [true, true]);
        let mut networks = numbered(layout);
        let mut saved = SavedWeights::new();
        networks.save(&mut saved);
        let cfg = grid(7, 7);
        let err = Vector3::new(0.3, -0.2, 0.1);
        let a = Adaptation {
            err1: &err,
            err2: &err,
        };
        networks.adapt_and_evaluate(&cfg, &err, &err, &a, 0.01);
        assert_ne!(networks, numbered(layout));
        networks.restore(&saved);
        assert_eq!(networks, numbered(layout));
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
