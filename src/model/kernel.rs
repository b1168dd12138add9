//! RBF kernel blocks `exp(-gamma ||a - b||^2)`: squared distances from one faer GEMM
//! (`||a||^2 + ||b||^2 - 2 a.b`, clamped at 0), then `exp`; and the median heuristic for gamma.

use faer::linalg::matmul::matmul;
use faer::linalg::matmul::triangular::{self, BlockStructure};
use faer::{Accum, MatMut, MatRef, Par};
use rand::{Rng, SeedableRng};
use rayon::prelude::*;

use super::simd_state;

/// A block of rows widened to `f64`, stored column-major (the layout faer's GEMM is fastest
/// with), with their squared norms.
pub struct Rows {
    /// Column-major `nrows x d` values.
    data: Vec<f64>,
    /// Row length.
    d: usize,
    /// `||row_i||^2`.
    norms: Vec<f64>,
}

impl Rows {
    /// Widens row-major `f32` rows (`x.len() / d` of them) to column-major `f64`.
    pub fn from_f32(x: &[f32], d: usize) -> Rows {
        let n = x.len().checked_div(d).unwrap_or(0);
        let mut data = vec![0.0f64; n * d];
        if n > 0 {
            // 32 columns at a time: contiguous reads of each row's slice, 32 column streams.
            data.par_chunks_mut(32 * n)
                .enumerate()
                .for_each(|(c, block)| {
                    let j0 = 32 * c;
                    let w = block.len() / n;
                    for i in 0..n {
                        let src = &x[i * d + j0..i * d + j0 + w];
                        for (jj, &v) in src.iter().enumerate() {
                            block[jj * n + i] = f64::from(v);
                        }
                    }
                });
        }
        Rows {
            data,
            d,
            norms: sq_norms_f32(x, d),
        }
    }

    /// Number of rows.
    pub fn nrows(&self) -> usize {
        self.norms.len()
    }

    /// Row length.
    pub fn d(&self) -> usize {
        self.d
    }

    /// Squared row norms.
    pub fn norms(&self) -> &[f64] {
        &self.norms
    }

    /// The rows as a faer view.
    pub fn mat(&self) -> MatRef<'_, f64> {
        MatRef::from_column_major_slice(&self.data, self.nrows(), self.d)
    }
}

/// Squared norms (in f64) of the rows of a row-major `f32` matrix.
pub fn sq_norms_f32(x: &[f32], d: usize) -> Vec<f64> {
    if d == 0 {
        return Vec::new();
    }
    x.par_chunks_exact(d)
        .map(|r| r.iter().map(|&v| f64::from(v) * f64::from(v)).sum())
        .collect()
}

/// Turns `-2 a.b` in place into `exp(-gamma max(0, na + nb - 2 a.b))`, column-major `out`
/// (`na.len()` rows, `nb.len()` columns).
fn finish_block(out: &mut [f64], na: &[f64], nb: &[f64], gamma: f64, par: Par) {
    let m = na.len();
    if m == 0 {
        return;
    }
    let body = |(j, col): (usize, &mut [f64])| {
        let nbj = nb[j];
        for (v, &nai) in col.iter_mut().zip(na) {
            *v = (-gamma * (*v + nai + nbj).max(0.0)).exp();
        }
    };
    match par {
        Par::Seq => out.chunks_exact_mut(m).enumerate().for_each(body),
        _ => out.par_chunks_exact_mut(m).enumerate().for_each(body),
    }
}

/// Fills `out` (column-major, `a.nrows() x b.nrows()`) with `k(a_i, b_j)`.
pub fn rbf_block(a: &Rows, b: &Rows, gamma: f64, out: &mut [f64], par: Par) {
    let (m, n) = (a.nrows(), b.nrows());
    debug_assert_eq!(out.len(), m * n);
    {
        let dst = MatMut::from_column_major_slice_mut(out, m, n);
        matmul(dst, Accum::Replace, a.mat(), b.mat().transpose(), -2.0, par);
    }
    simd_state::after(par);
    finish_block(out, &a.norms, &b.norms, gamma, par);
}

/// Fills the lower triangle (diagonal included) of the symmetric `n x n` training kernel
/// `k(x_i, x_j)` in `out` (column-major) with one SYRK; the diagonal is exactly 1 (as
/// scikit-learn sets the self-distance to 0). The strict upper triangle is left unspecified.
pub fn rbf_gram_lower(x: &Rows, gamma: f64, out: &mut [f64], par: Par) {
    let n = x.nrows();
    debug_assert_eq!(out.len(), n * n);
    {
        let dst = MatMut::from_column_major_slice_mut(out, n, n);
        triangular::matmul(
            dst,
            BlockStructure::TriangularLower,
            Accum::Replace,
            x.mat(),
            BlockStructure::Rectangular,
            x.mat().transpose(),
            BlockStructure::Rectangular,
            -2.0,
            par,
        );
    }
    simd_state::after(par);
    let norms = &x.norms;
    let body = |(j, col): (usize, &mut [f64])| {
        let nj = norms[j];
        col[j] = 1.0;
        for i in j + 1..col.len() {
            col[i] = (-gamma * (col[i] + norms[i] + nj).max(0.0)).exp();
        }
    };
    match par {
        Par::Seq => out.chunks_exact_mut(n.max(1)).enumerate().for_each(body),
        _ => out
            .par_chunks_exact_mut(n.max(1))
            .enumerate()
            .for_each(body),
    }
}

/// Copies the lower triangle of a column-major `n x n` matrix into its upper triangle.
pub fn mirror_lower(k: &mut [f64], n: usize) {
    for j in 0..n {
        for i in j + 1..n {
            k[i * n + j] = k[j * n + i];
        }
    }
}

/// The median heuristic: `1 / median ||x_i - x_j||^2` over (up to 4000) random pairs of
/// distinct rows (all pairs when there are fewer). `None` when every sampled distance is 0.
pub fn median_gamma(x: &[f32], d: usize, seed: u64) -> Option<f64> {
    let n = x.len().checked_div(d).unwrap_or(0);
    if n < 2 {
        return None;
    }
    let dist = |i: usize, j: usize| -> f64 {
        let (a, b) = (&x[i * d..(i + 1) * d], &x[j * d..(j + 1) * d]);
        a.iter()
            .zip(b)
            .map(|(&p, &q)| (f64::from(p) - f64::from(q)).powi(2))
            .sum()
    };
    const PAIRS: usize = 4000;
    let mut pairs = Vec::with_capacity(PAIRS);
    if n * (n - 1) / 2 <= PAIRS {
        for i in 0..n {
            for j in i + 1..n {
                pairs.push((i, j));
            }
        }
    } else {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        while pairs.len() < PAIRS {
            let i = rng.gen_range(0..n);
            let j = rng.gen_range(0..n);
            if i != j {
                pairs.push((i, j));
            }
        }
    }
    let mut d2: Vec<f64> = pairs.par_iter().map(|&(i, j)| dist(i, j)).collect();
    let mid = d2.len() / 2;
    let (_, med, _) = d2.select_nth_unstable_by(mid, f64::total_cmp);
    let mut med = *med;
    if med <= 0.0 {
        // Many duplicate frames: fall back to the mean of the positive distances.
        let pos: Vec<f64> = d2.iter().copied().filter(|v| *v > 0.0).collect();
        if pos.is_empty() {
            return None;
        }
        med = pos.iter().sum::<f64>() / pos.len() as f64;
    }
    Some(1.0 / med)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn block_matches_direct_formula() {
        let a = [0.0f32, 0.0, 1.0, 2.0, -1.0, 0.5];
        let b = [1.0f32, 1.0, 3.0, -2.0];
        let (ra, rb) = (Rows::from_f32(&a, 2), Rows::from_f32(&b, 2));
        let (a, b): (Vec<f64>, Vec<f64>) = (
            a.iter().map(|&v| v.into()).collect(),
            b.iter().map(|&v| v.into()).collect(),
        );
        let mut out = vec![0.0; 6];
        rbf_block(&ra, &rb, 0.3, &mut out, Par::Seq);
        for i in 0..3 {
            for j in 0..2 {
                let d2 = (a[2 * i] - b[2 * j]).powi(2) + (a[2 * i + 1] - b[2 * j + 1]).powi(2);
                assert!((out[j * 3 + i] - (-0.3 * d2).exp()).abs() < 1e-14);
            }
        }
        let mut g = vec![0.0; 9];
        rbf_gram_lower(&ra, 0.3, &mut g, Par::Seq);
        mirror_lower(&mut g, 3);
        let d01 = 1.0f64 + 4.0;
        assert!((g[3] - (-0.3 * d01).exp()).abs() < 1e-14);
        assert!((g[1] - g[3]).abs() == 0.0);
        assert_eq!(g[0], 1.0);
    }

    #[test]
    fn median_of_three_points() {
        // distances^2: (0,1)=1, (0,2)=4, (1,2)=1 -> median 1 -> gamma 1
        let x = [0.0f32, 1.0, 0.0, 0.0, 0.0, 2.0];
        let g = median_gamma(&x, 2, 0);
        assert!(g.is_some_and(|g| (g - 1.0).abs() < 1e-12));
        assert_eq!(median_gamma(&[1.0, 1.0, 1.0, 1.0], 2, 0), None);
    }
}
