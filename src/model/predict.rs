//! Prediction: one frame without allocation (half-precision support rows, then `exp`), or
//! batches in f64 (one GEMM per block of frames).

use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

use super::half_rows::HalfRows;
use super::kernel::{rbf_block, Rows};
use super::simd_state;
use super::Model;
use crate::{Error, Result};

/// Reusable buffers for [`Model::predict_one`]: make one per thread with [`Model::workspace`].
#[derive(Clone, Debug)]
pub struct PredictWorkspace {
    q: Vec<f32>,
    v: Vec<f32>,
    d2: Vec<f64>,
}

/// Frames per block in batch prediction.
const BLOCK: usize = 512;

impl Model {
    /// Buffers sized for this model (and the half-precision support made, if not yet).
    pub fn workspace(&self) -> PredictWorkspace {
        self.half_rows();
        PredictWorkspace {
            q: vec![0.0; self.d],
            v: vec![0.0; self.d],
            d2: vec![0.0; self.n_support()],
        }
    }

    /// The support in half precision, made on first use.
    fn half_rows(&self) -> &HalfRows {
        self.half
            .get_or_init(|| HalfRows::new(&self.support, self.d))
    }

    /// Yaw in `[-1, 1]` for one frame's raw features (length [`Model::dim`]); allocates nothing.
    ///
    /// Single-threaded: squared distances to the support rows stored in half precision (see
    /// [`super::half_rows`]), then `sum_i alpha_i exp(-gamma d_i^2)` in f64. Agrees with
    /// [`Model::predict_batch`] (all f64) to about 1e-4. Returns 0 (fly straight) if the
    /// features have the wrong length or are not finite; [`Model::try_predict_one`] reports
    /// those instead.
    pub fn predict_one(&self, features: &[f32], ws: &mut PredictWorkspace) -> f32 {
        self.try_predict_one(features, ws).unwrap_or(0.0)
    }

    /// [`Model::predict_one`] that says why it cannot predict.
    pub fn try_predict_one(&self, features: &[f32], ws: &mut PredictWorkspace) -> Result<f32> {
        let (n, d) = (self.n_support(), self.d);
        if features.len() != d {
            return Err(Error::invalid(
                "features",
                format!("{} values, model expects {d}", features.len()),
            ));
        }
        if ws.q.len() != d || ws.v.len() != d || ws.d2.len() != n {
            *ws = self.workspace();
        }
        match &self.scaler {
            Some(s) => s.transform_into(features, &mut ws.q),
            None => ws.q.copy_from_slice(features),
        }
        if !ws.q.iter().all(|v| v.is_finite()) {
            return Err(Error::invalid("features", "not finite"));
        }
        self.half_rows().sq_distances(&ws.q, &mut ws.v, &mut ws.d2);
        Ok(self.predict_again(ws))
    }

    /// The prediction for the frame whose support distances `ws` holds (from the last
    /// [`Model::try_predict_one`] on `ws`, by this model or by one it
    /// [shares its support](Model::shares_support) with), without computing them again.
    pub fn predict_again(&self, ws: &PredictWorkspace) -> f32 {
        let g = self.gamma;
        let acc: f64 = ws
            .d2
            .iter()
            .zip(&self.alpha)
            .map(|(&d2, &a)| a * (-g * d2).exp())
            .sum();
        self.finish(acc + self.label_mean) as f32
    }

    /// Whether `other` has this model's support rows, scaler and kernel width (models fitted
    /// together by [`KernelRidge::fit_targets`](super::KernelRidge::fit_targets) do), so one's
    /// kernel distances serve the other's [`Model::predict_again`].
    pub fn shares_support(&self, other: &Model) -> bool {
        self.d == other.d
            && self.gamma == other.gamma
            && self.support == other.support
            && match (&self.scaler, &other.scaler) {
                (Some(a), Some(b)) => a.mean == b.mean && a.std == b.std,
                (None, None) => true,
                _ => false,
            }
    }

    /// Clamps to `[-1, 1]` when the model does.
    fn finish(&self, v: f64) -> f64 {
        if self.clamp {
            v.clamp(-1.0, 1.0)
        } else {
            v
        }
    }

    /// Yaw for many frames (row-major `m x d` raw features), clamped when the model clamps.
    pub fn predict_batch(&self, x: &[f32]) -> Result<Vec<f32>> {
        Ok(self
            .raw_batch(x)?
            .into_iter()
            .map(|v| self.finish(v) as f32)
            .collect())
    }

    /// [`Model::predict_batch`] in f64 (clamped when the model clamps).
    pub fn predict_batch_f64(&self, x: &[f32]) -> Result<Vec<f64>> {
        Ok(self
            .raw_batch(x)?
            .into_iter()
            .map(|v| self.finish(v))
            .collect())
    }

    /// Unclamped `f(x)` in f64 for many frames (what scikit-learn's `predict` returns).
    pub fn raw_batch(&self, x: &[f32]) -> Result<Vec<f64>> {
        let d = self.d;
        if !x.len().is_multiple_of(d) {
            return Err(Error::invalid(
                "features",
                format!(
                    "{} values is not a whole number of {d}-feature frames",
                    x.len()
                ),
            ));
        }
        if let Some(p) = x.iter().position(|v| !v.is_finite()) {
            return Err(Error::invalid(
                "features",
                format!("frame {} feature {} is {}", p / d, p % d, x[p]),
            ));
        }
        let q = match &self.scaler {
            Some(s) => s.transform_rows(x),
            None => x.to_vec(),
        };
        self.raw_from_standardised(&q)
    }

    /// Unclamped predictions for standardised rows (row-major).
    pub(crate) fn raw_from_standardised(&self, q: &[f32]) -> Result<Vec<f64>> {
        let (n, d) = (self.n_support(), self.d);
        let m = q.len() / d;
        let srows = Rows::from_f32(&self.support, d);
        let mut out = vec![0.0; m];
        let mut k = vec![0.0; BLOCK.min(m.max(1)) * n];
        let par = Par::rayon(0);
        for (b, ob) in out.chunks_mut(BLOCK).enumerate() {
            let c = ob.len();
            let qb = &q[b * BLOCK * d..(b * BLOCK + c) * d];
            let qrows = Rows::from_f32(qb, d);
            let kb = &mut k[..c * n];
            rbf_block(&qrows, &srows, self.gamma, kb, par);
            matmul(
                MatMut::from_column_major_slice_mut(ob, c, 1),
                Accum::Replace,
                MatRef::from_column_major_slice(kb, c, n),
                MatRef::from_column_major_slice(&self.alpha, n, 1),
                1.0,
                par,
            );
            simd_state::after(par);
            ob.iter_mut().for_each(|v| *v += self.label_mean);
        }
        Ok(out)
    }
}
