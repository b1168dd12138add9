//! Feature standardisation: training mean and standard deviation, with a floor for constant features.

use serde::{Deserialize, Serialize};

/// Per-feature affine map `x -> (x - mean) / std` learnt from the training frames.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Scaler {
    /// Training mean of each feature.
    pub mean: Vec<f64>,
    /// Training standard deviation of each feature (population, ddof = 0), floored.
    pub std: Vec<f64>,
}

impl Scaler {
    /// Learns mean and standard deviation from `n = x.len() / d` rows of `x` (row-major).
    ///
    /// Constant (or nearly constant) features would divide by zero: every standard deviation is
    /// floored at `1e-3` times the median positive standard deviation (1 if there is none), so a
    /// feature that never varied in training cannot blow up a distance at prediction time.
    pub fn fit(x: &[f32], d: usize) -> Scaler {
        let n = if d == 0 { 0 } else { x.len() / d };
        let mut mean = vec![0.0f64; d];
        for row in x.chunks_exact(d) {
            for (m, &v) in mean.iter_mut().zip(row) {
                *m += f64::from(v);
            }
        }
        let inv_n = 1.0 / n.max(1) as f64;
        mean.iter_mut().for_each(|m| *m *= inv_n);
        let mut var = vec![0.0f64; d];
        for row in x.chunks_exact(d) {
            for ((s, &v), &m) in var.iter_mut().zip(row).zip(&mean) {
                let c = f64::from(v) - m;
                *s += c * c;
            }
        }
        let mut std: Vec<f64> = var.iter().map(|s| (s * inv_n).sqrt()).collect();
        let mut positive: Vec<f64> = std.iter().copied().filter(|s| *s > 0.0).collect();
        let floor = if positive.is_empty() {
            1.0
        } else {
            let mid = positive.len() / 2;
            let (_, median, _) = positive.select_nth_unstable_by(mid, f64::total_cmp);
            1e-3 * *median
        };
        std.iter_mut().for_each(|s| *s = s.max(floor));
        Scaler { mean, std }
    }

    /// The identity map on `d` features (what `--no-standardize` uses).
    pub fn identity(d: usize) -> Scaler {
        Scaler {
            mean: vec![0.0; d],
            std: vec![1.0; d],
        }
    }

    /// Number of features.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Whether this is the identity map (then transforming is a plain copy).
    pub fn is_identity(&self) -> bool {
        self.mean.iter().all(|m| *m == 0.0) && self.std.iter().all(|s| *s == 1.0)
    }

    /// Standardises one row into `out` (same length as the row).
    #[inline]
    pub fn transform_into(&self, row: &[f32], out: &mut [f32]) {
        for (((o, &v), &m), &s) in out.iter_mut().zip(row).zip(&self.mean).zip(&self.std) {
            *o = ((f64::from(v) - m) / s) as f32;
        }
    }

    /// Standardises many rows (row-major) into a new vector of `f32`.
    pub fn transform_rows(&self, x: &[f32]) -> Vec<f32> {
        let d = self.dim();
        let mut out = vec![0.0f32; x.len()];
        if d == 0 {
            return out;
        }
        for (o, row) in out.chunks_exact_mut(d).zip(x.chunks_exact(d)) {
            self.transform_into(row, o);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hand_computed_mean_std_and_floor() {
        // two features: [1, 3] -> mean 2, std 1; constant 5 -> std floored to 1e-3 * 1.
        let x = [1.0f32, 5.0, 3.0, 5.0];
        let s = Scaler::fit(&x, 2);
        assert_eq!(s.mean, vec![2.0, 5.0]);
        assert_eq!(s.std, vec![1.0, 1e-3]);
        let mut out = [0.0f32; 2];
        s.transform_into(&[3.0, 5.0], &mut out);
        assert_eq!(out, [1.0, 0.0]);
    }
}
