//! A symmetric N x N matrix kept as its upper triangle: a session's
//! least-squares covariance and normal equations are symmetric to the bit
//! (each update is symmetrised or a sum of outer products `h h^T`, whose
//! `h_i h_j` and `h_j h_i` round alike), so the lower half is a copy that
//! every resident session would otherwise carry (288 B of a 9 x 9).
//!
//! The arithmetic stays on the full `SMatrix`: read it with `matrix`, work,
//! store it back with `from_matrix`. The results are those of the full
//! matrix bit for bit, and it serialises as the full matrix, so stored
//! sessions read and write the same bytes as before.

use nalgebra::SMatrix;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// `L` is the triangle's length, `N (N + 1) / 2` (checked when one is made:
/// a stable const generic cannot compute it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Symmetric<const N: usize, const L: usize> {
    /// Row by row: (0,0), (0,1), .., (0,N-1), (1,1), .., (N-1,N-1).
    upper: [f64; L],
}

impl<const N: usize, const L: usize> Symmetric<N, L> {
    const LENGTH: () = assert!(L == N * (N + 1) / 2, "L must be N (N + 1) / 2");

    pub(crate) fn zeros() -> Self {
        let () = Self::LENGTH;
        Self { upper: [0.0; L] }
    }

    /// The upper triangle of `m`; its lower triangle is not read (the
    /// callers' matrices are symmetric to the bit).
    pub(crate) fn from_matrix(m: &SMatrix<f64, N, N>) -> Self {
        let mut s = Self::zeros();
        let mut k = 0;
        for i in 0..N {
            for j in i..N {
                s.upper[k] = m[(i, j)];
                k += 1;
            }
        }
        s
    }

    pub(crate) fn matrix(&self) -> SMatrix<f64, N, N> {
        let mut m = SMatrix::zeros();
        let mut k = 0;
        for i in 0..N {
            for j in i..N {
                m[(i, j)] = self.upper[k];
                m[(j, i)] = self.upper[k];
                k += 1;
            }
        }
        m
    }
}

impl<const N: usize, const L: usize> Default for Symmetric<N, L> {
    fn default() -> Self {
        Self::zeros()
    }
}

impl<const N: usize, const L: usize> Serialize for Symmetric<N, L> {
    fn serialize<S: Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        self.matrix().serialize(serializer)
    }
}

impl<'de, const N: usize, const L: usize> Deserialize<'de> for Symmetric<N, L> {
    fn deserialize<D: Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        SMatrix::<f64, N, N>::deserialize(deserializer).map(|m| Self::from_matrix(&m))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_symmetric_matrix_comes_back_bit_for_bit_and_serialises_as_the_full_one() {
        let h = nalgebra::SVector::<f64, 6>::from_fn(|i, _| (i as f64 + 0.3).sin() * 1e-3);
        let m = h * h.transpose() + SMatrix::<f64, 6, 6>::identity() * -0.0;
        assert_eq!(m, m.transpose(), "an outer product is symmetric to the bit");
        let s = Symmetric::<6, 21>::from_matrix(&m);
        assert_eq!(s.matrix(), m);
        let packed = serde_json::to_string(&s).unwrap();
        assert_eq!(
            packed,
            serde_json::to_string(&m).unwrap(),
            "the full matrix's form"
        );
        let back: Symmetric<6, 21> = serde_json::from_str(&packed).unwrap();
        assert_eq!(back, s);
        assert_eq!(std::mem::size_of::<Symmetric<9, 45>>(), 45 * 8);
    }
}
