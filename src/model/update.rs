//! Incremental update: `m` new frames extend the Cholesky factor of `K + lambda W^-1` in
//! `O(n^2 m)` (one triangular solve `L12 = L11^-1 K12`, then `chol(K22 + lambda W2^-1 - L12^T L12)`),
//! with the model's gamma, lambda and scaler; the label mean is recomputed over all frames.

use std::time::Instant;

use faer::linalg::matmul::triangular::{self, BlockStructure};
use faer::linalg::triangular_solve::solve_lower_triangular_in_place;
use faer::{Accum, MatMut, MatRef, Par};
use rayon::prelude::*;

use super::fit::{check_memory, chol_in_place, chol_solve};
use super::kernel::{rbf_block, rbf_gram_lower, Rows};
use super::simd_state;
use super::{validate, weighted_mean, FitReport, Model};
use crate::{Error, Result};

impl Model {
    /// Adds `m = y_new.len()` frames (row-major raw features, labels, optional weights) to an
    /// exact model. The result predicts as a full refit with the same gamma, lambda and scaler.
    pub fn update(
        &mut self,
        x_new: &[f32],
        y_new: &[f64],
        w_new: Option<&[f64]>,
    ) -> Result<FitReport> {
        self.update_with(x_new, y_new, w_new, Par::rayon(0), None)
    }

    /// [`Model::update`] with explicit parallelism and memory budget (bytes, `None`: ask the OS).
    pub fn update_with(
        &mut self,
        x_new: &[f32],
        y_new: &[f64],
        w_new: Option<&[f64]>,
        par: Par,
        memory_available: Option<u64>,
    ) -> Result<FitReport> {
        let t0 = Instant::now();
        let d = self.d;
        if y_new.is_empty() {
            return Err(Error::invalid("update", "no new labelled frames"));
        }
        let w2 = validate(x_new, d, y_new, w_new, None, 1)?;
        let n = self.n_support();
        let m = y_new.len();
        let big = n + m;
        let Some(state) = self.exact.as_mut() else {
            return Err(Error::invalid(
                "update",
                "this is a Nystroem (--landmarks) model without a Cholesky factor; refit it instead",
            ));
        };
        let need =
            (big as u64).pow(2) * 8 + (n as u64) * (d as u64) * 8 + (n as u64) * (m as u64) * 8;
        check_memory(need, memory_available, big, "the update")?;
        let s_new = match &self.scaler {
            Some(s) => s.transform_rows(x_new),
            None => x_new.to_vec(),
        };
        let new_rows = Rows::from_f32(&s_new, d);
        let old_rows = Rows::from_f32(&self.support, d);

        // L12 = L11^-1 K12  (n x m)
        let mut l12 = vec![0.0; n * m];
        rbf_block(&old_rows, &new_rows, self.gamma, &mut l12, par);
        drop(old_rows);
        let l11 = MatRef::from_column_major_slice(&state.chol, n, n);
        solve_lower_triangular_in_place(
            l11,
            MatMut::from_column_major_slice_mut(&mut l12, n, m),
            par,
        );
        simd_state::after(par);

        // S = K22 + lambda W2^-1 - L12^T L12, then L22 = chol(S)
        let mut l22 = vec![0.0; m * m];
        rbf_gram_lower(&new_rows, self.gamma, &mut l22, par);
        for i in 0..m {
            l22[i * m + i] += self.lambda / w2[i];
        }
        {
            let l12m = MatRef::from_column_major_slice(&l12, n, m);
            triangular::matmul(
                MatMut::from_column_major_slice_mut(&mut l22, m, m),
                BlockStructure::TriangularLower,
                Accum::Add,
                l12m.transpose(),
                BlockStructure::Rectangular,
                l12m,
                BlockStructure::Rectangular,
                -1.0,
                par,
            );
            simd_state::after(par);
        }
        if !chol_in_place(&mut l22, m, par) {
            return Err(Error::invalid(
                "update",
                format!(
                    "the extended system is numerically singular (new frames duplicate old ones?) at lambda = {:e}; refit with a larger --lambda",
                    self.lambda
                ),
            ));
        }

        // Assemble the (n+m) x (n+m) factor [[L11, 0], [L12^T, L22]].
        // In parallel over columns: the copy of ~n^2 values and their first touch dominate.
        let mut l = vec![0.0; big * big];
        let old = &state.chol;
        let assemble = |(j, col): (usize, &mut [f64])| {
            if j < n {
                col[j..n].copy_from_slice(&old[j * n + j..(j + 1) * n]);
                for k in 0..m {
                    col[n + k] = l12[k * n + j];
                }
            } else {
                let k = j - n;
                col[j..].copy_from_slice(&l22[k * m + k..(k + 1) * m]);
            }
        };
        match par {
            Par::Seq => l.chunks_exact_mut(big).enumerate().for_each(assemble),
            _ => l.par_chunks_exact_mut(big).enumerate().for_each(assemble),
        }
        drop(l12);
        state.chol = l;
        state.labels.extend_from_slice(y_new);
        state.weights.extend_from_slice(&w2);
        self.label_mean = if self.center {
            weighted_mean(&state.labels, &state.weights)
        } else {
            0.0
        };
        let mut alpha: Vec<f64> = state.labels.iter().map(|v| v - self.label_mean).collect();
        chol_solve(&state.chol, big, big, &mut alpha, par);
        if !alpha.iter().all(|a| a.is_finite()) {
            return Err(Error::invalid(
                "update",
                "the updated solution is not finite; refit with a larger --lambda",
            ));
        }
        self.alpha = alpha;
        self.support.extend_from_slice(&s_new);
        self.half = Default::default();
        self.norms.extend_from_slice(new_rows.norms());
        let mut report = self.report.clone();
        report.n = big;
        report.loo_rmse = None;
        report.loo_table.clear();
        report.gamma_source = "model".into();
        report.lambda_source = "model".into();
        report.seconds = t0.elapsed().as_secs_f64();
        report.train_rmse = Some(self.train_rmse());
        self.report = report.clone();
        Ok(report)
    }
}
