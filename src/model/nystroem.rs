//! Nystroem fit with `M` landmark frames `z_j`: `f(x) = sum_j beta_j k(z_j, x) + mean`, with
//! `beta` minimising `sum_i w_i (y_i - f(x_i))^2 + lambda beta^T K_mm beta`, i.e.
//! `(K_mn W K_nm + lambda K_mm) beta = K_mn W y`. `K_nm` is built and consumed in blocks of
//! rows (one GEMM and one SYRK per block), so memory is `O(M^2 + block M)`, never `n x n`, and
//! time `O(n M (d + M))`. With `M = n` (all frames) it is the exact fit.
//!
//! Unless given, gamma is the median heuristic over all frames and lambda is chosen by exact
//! leave-one-out on the landmark frames alone.

use std::time::Instant;

use faer::linalg::matmul::matmul;
use faer::linalg::matmul::triangular::{self, BlockStructure};
use faer::{Accum, MatMut, MatRef};
use rand::seq::index::sample;
use rand::SeedableRng;

use super::fit::{check_memory, chol_in_place, chol_solve, with_jitter};
use super::kernel::{rbf_block, rbf_gram_lower, Rows};
use super::simd_state;
use super::{
    gamma_candidates, loo, scaler_for, weighted_mean, FitOptions, FitReport, Model, Provenance,
};
use crate::{Error, Result};

/// Training frames per block of `K_nm`.
const BLOCK: usize = 1024;

/// The landmarks of a Nystroem fit and the kernel widths it may use.
pub(crate) struct Basis {
    /// The scaler of every row, if the fit standardises.
    pub scaler: Option<super::Scaler>,
    /// Indices of the landmark frames, ascending.
    pub idx: Vec<usize>,
    /// The landmark rows, standardised, row-major.
    pub support: Vec<f32>,
    /// The same rows for the kernel blocks.
    pub zrows: Rows,
    /// Candidate gammas.
    pub gammas: Vec<f64>,
    /// Where they came from.
    pub gamma_source: String,
}

/// Draws `m` (at most `n`) landmark frames of `x` (seeded) and the gammas to try: the median
/// heuristic over a sample of up to 2000 standardised frames, times the multiples asked for.
pub(crate) fn basis(x: &[f32], d: usize, n: usize, opts: &FitOptions, m: usize) -> Result<Basis> {
    let m = m.clamp(1, n);
    let scaler = scaler_for(x, d, opts);
    let mut idx: Vec<usize> = if m == n {
        (0..n).collect()
    } else {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(opts.seed ^ 0x1a2d);
        sample(&mut rng, n, m).into_vec()
    };
    idx.sort_unstable();
    let support = rows_of(x, d, &idx, scaler.as_ref());
    let zrows = Rows::from_f32(&support, d);
    let (gammas, gamma_source) = if opts.gamma.is_some() {
        gamma_candidates(&[], d, opts)?
    } else {
        let sample_rows: Vec<usize> = {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(opts.seed);
            let mut s = sample(&mut rng, n, n.min(2000)).into_vec();
            s.sort_unstable();
            s
        };
        gamma_candidates(&rows_of(x, d, &sample_rows, scaler.as_ref()), d, opts)?
    };
    Ok(Basis {
        scaler,
        idx,
        support,
        zrows,
        gammas,
        gamma_source,
    })
}

/// Rows `idx` of the row-major `x`, standardised by `scaler` if there is one.
fn rows_of(x: &[f32], d: usize, idx: &[usize], scaler: Option<&super::Scaler>) -> Vec<f32> {
    let raw: Vec<f32> = idx
        .iter()
        .flat_map(|&i| x[i * d..(i + 1) * d].iter().copied())
        .collect();
    match scaler {
        Some(s) => s.transform_rows(&raw),
        None => raw,
    }
}

/// Fits with `m` landmarks (clamped to `n`) drawn at random (seeded) from the frames, in order.
/// `w` are validated weights.
pub fn fit(
    x: &[f32],
    d: usize,
    y: &[f64],
    w: &[f64],
    opts: &FitOptions,
    m: usize,
    t0: Instant,
) -> Result<(Model, FitReport)> {
    let mut fits = fit_targets(x, d, &[y], w, opts, m, t0)?;
    Ok(fits.remove(0))
}

/// Fits one model per target in `ys` (each of `n` labels) on the same frames, landmarks, gamma
/// and lambda (chosen on the first target): `K_nm`, `A` and its Cholesky are computed once, so
/// a second target costs one more right-hand side.
pub fn fit_targets(
    x: &[f32],
    d: usize,
    ys: &[&[f64]],
    w: &[f64],
    opts: &FitOptions,
    m: usize,
    t0: Instant,
) -> Result<Vec<(Model, FitReport)>> {
    let y = *ys
        .first()
        .ok_or_else(|| Error::invalid("labels", "no target to fit"))?;
    let n = y.len();
    if ys.iter().any(|t| t.len() != n) {
        return Err(Error::invalid(
            "labels",
            "every target needs one label per frame",
        ));
    }
    let m = m.clamp(1, n);
    let par = opts.par();
    let mm = (m as u64) * (m as u64) * 8;
    let need = 3 * mm + (BLOCK as u64) * (m as u64 + d as u64) * 8 + (m as u64) * (d as u64) * 12;
    check_memory(need, opts.memory_available, n, "the Nystroem fit")?;
    let Basis {
        scaler,
        idx,
        support,
        zrows,
        gammas,
        gamma_source,
    } = basis(x, d, n, opts, m)?;
    let label_means: Vec<f64> = ys
        .iter()
        .map(|t| {
            if opts.center {
                weighted_mean(t, w)
            } else {
                0.0
            }
        })
        .collect();
    let ycs: Vec<Vec<f64>> = ys
        .iter()
        .zip(&label_means)
        .map(|(t, mean)| t.iter().map(|v| v - mean).collect())
        .collect();
    let yc = &ycs[0];
    let mut report = FitReport {
        n,
        d,
        landmarks: Some(m),
        ..FitReport::default()
    };
    let zy: Vec<f64> = idx.iter().map(|&i| yc[i]).collect();
    let zw: Vec<f64> = idx.iter().map(|&i| w[i]).collect();
    let (gamma, lambda_req) = loo::choose(
        &zrows,
        &gammas,
        &gamma_source,
        opts,
        &zw,
        &zy,
        " on landmarks",
        &mut report,
    )?;

    // A = lambda K_mm + sum_blocks Kb^T W Kb, b = sum_blocks Kb^T W y (lower triangles).
    let mut a = vec![0.0; m * m];
    rbf_gram_lower(&zrows, gamma, &mut a, par);
    a.iter_mut().for_each(|v| *v *= lambda_req);
    let k = ys.len();
    let mut b = vec![0.0; m * k];
    let mut wy = vec![0.0; BLOCK.min(n) * k];
    let mut kb = vec![0.0; BLOCK.min(n) * m];
    for start in (0..n).step_by(BLOCK) {
        let c = BLOCK.min(n - start);
        let raw = &x[start * d..(start + c) * d];
        let st = match &scaler {
            Some(s) => s.transform_rows(raw),
            None => raw.to_vec(),
        };
        let qrows = Rows::from_f32(&st, d);
        let kc = &mut kb[..c * m];
        rbf_block(&qrows, &zrows, gamma, kc, par);
        // W y for every target, one column each.
        for (t, yc) in ycs.iter().enumerate() {
            for i in 0..c {
                wy[t * c + i] = w[start + i] * yc[start + i];
            }
        }
        matmul(
            MatMut::from_column_major_slice_mut(&mut b, m, k),
            Accum::Add,
            MatRef::from_column_major_slice(kc, c, m).transpose(),
            MatRef::from_column_major_slice(&wy[..c * k], c, k),
            1.0,
            par,
        );
        simd_state::after(par);
        if w.iter().skip(start).take(c).any(|v| *v != 1.0) {
            for j in 0..m {
                for i in 0..c {
                    kc[j * c + i] *= w[start + i].sqrt();
                }
            }
        }
        let km = MatRef::from_column_major_slice(kc, c, m);
        triangular::matmul(
            MatMut::from_column_major_slice_mut(&mut a, m, m),
            BlockStructure::TriangularLower,
            Accum::Add,
            km.transpose(),
            BlockStructure::Rectangular,
            km,
            BlockStructure::Rectangular,
            1.0,
            par,
        );
        simd_state::after(par);
    }
    drop(kb);

    // Cholesky; a numerically singular A gets a growing jitter on its diagonal (the one
    // recovery of every fit), where `lambda K_mm` has lambda (`k(z, z) = 1`): a multiple of
    // K_mm alone could not separate duplicate landmarks.
    let scale: f64 = (0..m).map(|i| a[i * m + i]).sum::<f64>() / m as f64;
    let solved = with_jitter(scale, |jitter| {
        let mut f = a.clone();
        for i in 0..m {
            f[i * m + i] += jitter;
        }
        if !chol_in_place(&mut f, m, par) {
            return None;
        }
        let mut sol = b.clone();
        chol_solve(&f, m, m, &mut sol, par);
        sol.iter().all(|v| v.is_finite()).then_some(sol)
    });
    let (beta, jitter) = solved.map_err(|_| {
        Error::invalid("lambda", format!("the Nystroem system stays singular (lambda = {lambda_req:e}, gamma = {gamma:e}); raise --lambda"))
    })?;
    let lam = lambda_req + jitter;
    report.gamma = gamma;
    report.lambda = lam;
    report.lambda_requested = lambda_req;
    report.seconds = t0.elapsed().as_secs_f64();
    let norms = zrows.norms().to_vec();
    let fits = beta
        .chunks_exact(m)
        .zip(&label_means)
        .map(|(alpha, &label_mean)| {
            let model = Model {
                d,
                spec: opts.spec.clone(),
                gamma,
                lambda: lam,
                scaler: scaler.clone(),
                label_mean,
                center: opts.center,
                clamp: opts.clamp,
                support: support.clone(),
                norms: norms.clone(),
                alpha: alpha.to_vec(),
                exact: None,
                half: Default::default(),
                provenance: Provenance::default(),
                report: report.clone(),
            };
            (model, report.clone())
        })
        .collect();
    Ok(fits)
}
