//! Exact leave-one-out selection of lambda (and optionally gamma) from one self-adjoint
//! eigendecomposition per gamma.
//!
//! With weights the system is `(K + lambda W^-1) alpha = y`. Writing `K~ = W^1/2 K W^1/2 =
//! Q diag(s) Q^T` gives `H = (K + lambda W^-1)^-1 = W^1/2 Q diag(1/(s + lambda)) Q^T W^1/2`, so
//! for every lambda `alpha = H y` and `H_ii` cost two GEMMs with `Q` (one with `Q` squared in
//! place), and the LOO residual is `alpha_i / H_ii` (the residual `lambda alpha_i / w_i` over
//! `1 - S_ii = lambda H_ii / w_i`). The LOO error is the weighted RMSE of those residuals.

use faer::diag::Diag;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::evd::{self_adjoint_evd, self_adjoint_evd_scratch, ComputeEigenvectors};
use faer::linalg::matmul::matmul;
use faer::{Accum, MatMut, MatRef, Par};

use super::kernel::{mirror_lower, rbf_gram_lower, Rows};
use super::simd_state;
use super::{FitOptions, FitReport};
use crate::{Error, Result};

/// The default lambda grid: 10^-6 .. 10^2, four points per decade.
pub fn default_lambda_grid() -> Vec<f64> {
    (0..=32)
        .map(|k| 10f64.powf(-6.0 + 0.25 * k as f64))
        .collect()
}

/// One evaluated (gamma, lambda) pair.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct LooPoint {
    /// Kernel width.
    pub gamma: f64,
    /// Ridge.
    pub lambda: f64,
    /// Weighted LOO root mean squared error.
    pub rmse: f64,
}

/// LOO RMSE for every lambda in `lambdas` at one gamma. `y` is centred already.
pub fn loo_curve(
    x: &Rows,
    gamma: f64,
    lambdas: &[f64],
    w: &[f64],
    y: &[f64],
    par: Par,
) -> Result<Vec<LooPoint>> {
    let n = x.nrows();
    let nl = lambdas.len();
    let mut k = vec![0.0; n * n];
    rbf_gram_lower(x, gamma, &mut k, par);
    mirror_lower(&mut k, n);
    let sw: Vec<f64> = w.iter().map(|v| v.sqrt()).collect();
    let uniform = w.iter().all(|v| *v == 1.0);
    if !uniform {
        for j in 0..n {
            for i in 0..n {
                k[j * n + i] *= sw[i] * sw[j];
            }
        }
    }
    let mut s = Diag::<f64>::zeros(n);
    let mut q = vec![0.0; n * n];
    {
        let mut mem = MemBuffer::new(self_adjoint_evd_scratch::<f64>(
            n,
            ComputeEigenvectors::Yes,
            par,
            Default::default(),
        ));
        let stack = MemStack::new(&mut mem);
        let a = MatRef::from_column_major_slice(&k, n, n);
        let u = MatMut::from_column_major_slice_mut(&mut q, n, n);
        self_adjoint_evd(a, s.as_mut(), Some(u), par, stack, Default::default()).map_err(|e| {
            Error::invalid(
                "kernel matrix",
                format!("eigendecomposition failed: {e:?} (gamma = {gamma:e})"),
            )
        })?;
    }
    simd_state::after(par);
    drop(k);
    let s: Vec<f64> = s.column_vector().iter().map(|v| v.max(0.0)).collect();
    // c = Q^T (W^1/2 y)
    let yw: Vec<f64> = y.iter().zip(&sw).map(|(a, b)| a * b).collect();
    let mut c = vec![0.0; n];
    let qm = MatRef::from_column_major_slice(&q, n, n);
    matmul(
        MatMut::from_column_major_slice_mut(&mut c, n, 1),
        Accum::Replace,
        qm.transpose(),
        MatRef::from_column_major_slice(&yw, n, 1),
        1.0,
        par,
    );
    simd_state::after(par);
    // v[k, l] = 1 / (s_k + lambda_l), b[k, l] = c_k v[k, l]
    let mut v = vec![0.0; n * nl];
    let mut b = vec![0.0; n * nl];
    for (l, &lam) in lambdas.iter().enumerate() {
        for kk in 0..n {
            let inv = 1.0 / (s[kk] + lam);
            v[l * n + kk] = inv;
            b[l * n + kk] = c[kk] * inv;
        }
    }
    let mut a = vec![0.0; n * nl];
    matmul(
        MatMut::from_column_major_slice_mut(&mut a, n, nl),
        Accum::Replace,
        qm,
        MatRef::from_column_major_slice(&b, n, nl),
        1.0,
        par,
    );
    simd_state::after(par);
    q.iter_mut().for_each(|e| *e *= *e);
    let mut h = vec![0.0; n * nl];
    matmul(
        MatMut::from_column_major_slice_mut(&mut h, n, nl),
        Accum::Replace,
        MatRef::from_column_major_slice(&q, n, n),
        MatRef::from_column_major_slice(&v, n, nl),
        1.0,
        par,
    );
    simd_state::after(par);
    let wsum: f64 = w.iter().sum();
    let mut out = Vec::with_capacity(nl);
    for (l, &lam) in lambdas.iter().enumerate() {
        let mut se = 0.0;
        for i in 0..n {
            // alpha_i = sw_i A_il, H_ii = w_i Hd_il -> residual = A_il / (sw_i Hd_il)
            let e = a[l * n + i] / (sw[i] * h[l * n + i]);
            se += w[i] * e * e;
        }
        let rmse = (se / wsum).sqrt();
        out.push(LooPoint {
            gamma,
            lambda: lam,
            rmse: if rmse.is_finite() {
                rmse
            } else {
                f64::INFINITY
            },
        });
    }
    Ok(out)
}

/// The (gamma, lambda) of a fit, with where they came from in `report`: the given pair, or the
/// pair of smallest LOO error over `gammas` x (the given lambda, or the grid) on `rows` with
/// weights `w` and centred labels `y` — the training frames of an exact fit, the landmarks of a
/// Nystroem fit, which `on` names in the sources (`""` or `" on landmarks"`). `gamma_source`
/// says where a single gamma came from.
#[allow(clippy::too_many_arguments)]
pub(crate) fn choose(
    rows: &Rows,
    gammas: &[f64],
    gamma_source: &str,
    opts: &FitOptions,
    w: &[f64],
    y: &[f64],
    on: &str,
    report: &mut FitReport,
) -> Result<(f64, f64)> {
    report.gamma_source = if gammas.len() > 1 {
        format!("loo{on}")
    } else {
        gamma_source.into()
    };
    report.lambda_source = match opts.lambda {
        Some(_) => "given".into(),
        None => format!("loo{on}"),
    };
    match opts.lambda {
        Some(l) if gammas.len() == 1 => Ok((gammas[0], l)),
        _ => {
            let lambdas = opts
                .lambda
                .map_or_else(|| opts.lambda_grid.clone(), |l| vec![l]);
            let (best, table) = select(rows, gammas, &lambdas, w, y, opts.par())?;
            report.loo_rmse = Some(best.rmse);
            report.loo_table = table;
            Ok((best.gamma, best.lambda))
        }
    }
}

/// Picks the (gamma, lambda) with the smallest LOO RMSE over `gammas x lambdas`.
/// Returns the best point and the whole table.
pub fn select(
    x: &Rows,
    gammas: &[f64],
    lambdas: &[f64],
    w: &[f64],
    y: &[f64],
    par: Par,
) -> Result<(LooPoint, Vec<LooPoint>)> {
    let mut table = Vec::new();
    for &g in gammas {
        table.extend(loo_curve(x, g, lambdas, w, y, par)?);
    }
    let best = table
        .iter()
        .filter(|p| p.rmse.is_finite())
        .min_by(|a, b| a.rmse.total_cmp(&b.rmse))
        .cloned()
        .ok_or_else(|| {
            Error::invalid(
                "lambda grid",
                "no (gamma, lambda) gave a finite leave-one-out error",
            )
        })?;
    Ok((best, table))
}
