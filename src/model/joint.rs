//! A joint Nystroem fit of `y = a(x) + s g(x)`, where `s` is a known number per frame (the
//! heading hold's command at the frame's heading): one label per frame gives two functions of
//! the view, the avoidance `a` and the gate `g` that scales the hold.
//!
//! With landmarks `z_j` and `k_j(x) = k(z_j, x)`, `a(x) = sum_j alpha_j k_j(x) + a0` and
//! `g(x) = sum_j beta_j k_j(x) + g0`, so each frame is a row `e(x, s) = [k(x), s k(x), 1, s]` of
//! `p = 2M + 2` columns and `theta = [alpha, beta, a0, g0]` solves the weighted ridge
//! `(E^T W E + lambda R) theta = E^T W y`, `R = diag(K_mm, K_mm, 1, 1)`. This is kernel ridge
//! with the product kernel `k(x, x') (1 + s s')`: the heading enters through a kernel of its own
//! (linear in the hold), as the expert's command does (`avoid + gate * hold`).
//!
//! The data part `E^T W E` and `E^T W y` are sums over frames, so [`NormalEquations::add`]
//! takes more frames later and a new solve gives exactly the refit on all of them (same
//! landmarks, scaler, gamma and lambda): `train --update` of such a policy.

use std::time::Instant;

use faer::linalg::matmul::matmul;
use faer::linalg::matmul::triangular::{self, BlockStructure};
use faer::{Accum, MatMut, MatRef, Par};

use super::fit::{check_memory, chol_in_place, chol_solve, with_jitter};
use super::kernel::{rbf_block, rbf_gram_lower, Rows};
use super::nystroem::{basis, Basis};
use super::{simd_state, validate, FitOptions, FitReport, Model, Provenance};
use crate::{Error, Result};

/// Training frames per block of rows.
const BLOCK: usize = 512;

/// The sums a joint fit is solved from, kept so that frames can be added.
#[derive(Clone, Debug, PartialEq)]
pub struct NormalEquations {
    /// Landmarks `M` (the order is `2M + 2`).
    pub landmarks: usize,
    /// `E^T W E`, column-major `p x p`; only the lower triangle is meaningful.
    pub gram: Vec<f64>,
    /// `E^T W y`.
    pub rhs: Vec<f64>,
    /// Frames summed.
    pub frames: usize,
}

impl NormalEquations {
    /// Empty sums for `m` landmarks.
    pub fn new(m: usize) -> Self {
        let p = 2 * m + 2;
        NormalEquations {
            landmarks: m,
            gram: vec![0.0; p * p],
            rhs: vec![0.0; p],
            frames: 0,
        }
    }

    /// The order `p = 2M + 2` of the system.
    pub fn order(&self) -> usize {
        2 * self.landmarks + 2
    }

    /// The lower triangle, packed column by column (what is saved).
    pub fn packed_lower(&self) -> Vec<f64> {
        let p = self.order();
        let mut out = Vec::with_capacity(p * (p + 1) / 2);
        for j in 0..p {
            out.extend_from_slice(&self.gram[j * p + j..(j + 1) * p]);
        }
        out
    }

    /// Sums rebuilt from [`NormalEquations::packed_lower`] and the right-hand side.
    pub fn from_packed(m: usize, packed: &[f64], rhs: Vec<f64>, frames: usize) -> Result<Self> {
        let p = 2 * m + 2;
        if packed.len() != p * (p + 1) / 2 || rhs.len() != p {
            return Err(Error::invalid(
                "joint fit",
                format!(
                    "{} packed values and {} right-hand sides for {m} landmarks (need {} and {p})",
                    packed.len(),
                    rhs.len(),
                    p * (p + 1) / 2
                ),
            ));
        }
        let mut gram = vec![0.0; p * p];
        let mut at = 0;
        for j in 0..p {
            let len = p - j;
            gram[j * p + j..(j + 1) * p].copy_from_slice(&packed[at..at + len]);
            at += len;
        }
        Ok(NormalEquations {
            landmarks: m,
            gram,
            rhs,
            frames,
        })
    }

    /// Adds frames: row-major raw features `x` (`y.len()` rows of `d`), their hold `s` and
    /// label `y`, weights `w`; `model` gives the landmarks, scaler and gamma.
    pub(crate) fn add(
        &mut self,
        model: &Model,
        x: &[f32],
        s: &[f64],
        y: &[f64],
        w: &[f64],
        par: Par,
    ) {
        let m = self.landmarks;
        let p = self.order();
        let d = model.d;
        let n = y.len();
        let zrows = Rows::from_f32(&model.support, d);
        let cap = BLOCK.min(n.max(1));
        let mut e = vec![0.0; cap * p];
        let mut wy = vec![0.0; cap];
        for start in (0..n).step_by(BLOCK) {
            let c = BLOCK.min(n - start);
            let raw = &x[start * d..(start + c) * d];
            let st = match &model.scaler {
                Some(sc) => sc.transform_rows(raw),
                None => raw.to_vec(),
            };
            let qrows = Rows::from_f32(&st, d);
            let e = &mut e[..c * p];
            rbf_block(&qrows, &zrows, model.gamma, &mut e[..c * m], par);
            let (k, rest) = e.split_at_mut(c * m);
            for j in 0..m {
                for i in 0..c {
                    rest[j * c + i] = s[start + i] * k[j * c + i];
                }
            }
            for i in 0..c {
                rest[m * c + i] = 1.0;
                rest[(m + 1) * c + i] = s[start + i];
                wy[i] = w[start + i] * y[start + i];
            }
            matmul(
                MatMut::from_column_major_slice_mut(&mut self.rhs, p, 1),
                Accum::Add,
                MatRef::from_column_major_slice(e, c, p).transpose(),
                MatRef::from_column_major_slice(&wy[..c], c, 1),
                1.0,
                par,
            );
            simd_state::after(par);
            if w[start..start + c].iter().any(|v| *v != 1.0) {
                for j in 0..p {
                    for i in 0..c {
                        e[j * c + i] *= w[start + i].sqrt();
                    }
                }
            }
            let em = MatRef::from_column_major_slice(e, c, p);
            triangular::matmul(
                MatMut::from_column_major_slice_mut(&mut self.gram, p, p),
                BlockStructure::TriangularLower,
                Accum::Add,
                em.transpose(),
                BlockStructure::Rectangular,
                em,
                BlockStructure::Rectangular,
                1.0,
                par,
            );
            simd_state::after(par);
        }
        self.frames += n;
    }

    /// Solves `(E^T W E + lambda R) theta = E^T W y` for the landmarks of `model`; returns
    /// `theta` and the jitter a numerically singular system needed.
    pub(crate) fn solve(&self, model: &Model, lambda: f64, par: Par) -> Result<(Vec<f64>, f64)> {
        let m = self.landmarks;
        let p = self.order();
        let zrows = Rows::from_f32(&model.support, model.d);
        let mut kmm = vec![0.0; m * m];
        rbf_gram_lower(&zrows, model.gamma, &mut kmm, par);
        let mut a = self.gram.clone();
        for block in 0..2 {
            let o = block * m;
            for j in 0..m {
                for i in j..m {
                    a[(o + j) * p + o + i] += lambda * kmm[j * m + i];
                }
            }
        }
        for i in 2 * m..p {
            a[i * p + i] += lambda;
        }
        drop(kmm);
        let scale = (0..p).map(|i| a[i * p + i]).sum::<f64>() / p as f64;
        with_jitter(scale, |jitter| {
            let mut f = a.clone();
            for i in 0..p {
                f[i * p + i] += jitter;
            }
            if !chol_in_place(&mut f, p, par) {
                return None;
            }
            let mut sol = self.rhs.clone();
            chol_solve(&f, p, p, &mut sol, par);
            sol.iter().all(|v| v.is_finite()).then_some(sol)
        })
        .map_err(|_| {
            Error::invalid(
                "lambda",
                format!(
                    "the joint system stays singular (lambda = {lambda:e}, gamma = {:e}); raise \
                     --lambda",
                    model.gamma
                ),
            )
        })
    }
}

/// The two models of a joint fit (sharing landmarks, scaler and gamma) and its sums.
#[derive(Clone, Debug)]
pub struct JointFit {
    /// `a`: the command where the hold is 0 (the avoidance).
    pub avoid: Model,
    /// `g`: how much of the hold the command carries.
    pub gate: Model,
    /// The sums, for adding frames later.
    pub normal: NormalEquations,
    /// What the fit did.
    pub report: FitReport,
}

impl JointFit {
    /// Fits `y = a(x) + s g(x)` on `n = y.len()` frames (row-major raw features `x`, `d` per
    /// frame) with `opts.landmarks` landmarks (all frames without), `opts.lambda` (required)
    /// and one gamma (given, or the median heuristic times the first multiple).
    pub fn fit(
        x: &[f32],
        d: usize,
        s: &[f64],
        y: &[f64],
        weights: Option<&[f64]>,
        opts: &FitOptions,
    ) -> Result<JointFit> {
        let t0 = Instant::now();
        let w = validate(x, d, y, weights, opts.spec.as_ref(), 2)?;
        check_hold(s, y.len())?;
        let n = y.len();
        let lambda = match opts.lambda {
            Some(l) if l.is_finite() && l > 0.0 => l,
            other => {
                return Err(Error::invalid(
                    "lambda",
                    format!(
                        "a joint fit needs a positive ridge lambda (given {other:?}): \
                         leave-one-out selection is not implemented for it"
                    ),
                ))
            }
        };
        let m = opts.landmarks.unwrap_or(n).clamp(1, n);
        let p = 2 * m as u64 + 2;
        let need =
            3 * p * p * 8 + (BLOCK as u64) * (p + d as u64) * 8 + (m as u64) * (d as u64) * 12;
        check_memory(need, opts.memory_available, n, "the joint fit")?;
        let Basis {
            scaler,
            support,
            gammas,
            gamma_source,
            ..
        } = basis(x, d, n, opts, m)?;
        let gamma = gammas[0];
        let par = opts.par();
        let mut report = FitReport {
            n,
            d,
            gamma,
            gamma_source,
            lambda_source: "given".into(),
            lambda_requested: lambda,
            landmarks: Some(m),
            ..FitReport::default()
        };
        let norms = Rows::from_f32(&support, d).norms().to_vec();
        let model = |alpha: Vec<f64>, mean: f64, report: &FitReport| Model {
            d,
            spec: opts.spec.clone(),
            gamma,
            lambda,
            scaler: scaler.clone(),
            label_mean: mean,
            center: true,
            clamp: false,
            support: support.clone(),
            norms: norms.clone(),
            alpha,
            exact: None,
            half: Default::default(),
            provenance: Provenance::default(),
            report: report.clone(),
        };
        let mut avoid = model(vec![0.0; m], 0.0, &report);
        let mut normal = NormalEquations::new(m);
        normal.add(&avoid, x, s, y, &w, par);
        let gate = model(vec![0.0; m], 0.0, &report);
        let (theta, jitter) = normal.solve(&avoid, lambda, par)?;
        report.lambda = lambda + jitter;
        report.seconds = t0.elapsed().as_secs_f64();
        avoid.report = report.clone();
        let mut fit = JointFit {
            avoid,
            gate,
            normal,
            report,
        };
        fit.set(&theta);
        Ok(fit)
    }

    /// Adds frames (as in [`JointFit::fit`]) and solves again with the same landmarks, scaler,
    /// gamma and lambda: the same models as a fit on all frames with them.
    pub fn update(
        &mut self,
        x: &[f32],
        s: &[f64],
        y: &[f64],
        weights: Option<&[f64]>,
        par: Par,
    ) -> Result<FitReport> {
        let t0 = Instant::now();
        if y.is_empty() {
            return Err(Error::invalid("update", "no new labelled frames"));
        }
        let w = validate(x, self.avoid.d, y, weights, None, 1)?;
        check_hold(s, y.len())?;
        let mut normal = self.normal.clone();
        normal.add(&self.avoid, x, s, y, &w, par);
        let lambda = self.report.lambda_requested;
        let (theta, jitter) = normal.solve(&self.avoid, lambda, par)?;
        self.normal = normal;
        self.report.n = self.normal.frames;
        self.report.lambda = lambda + jitter;
        self.report.seconds = t0.elapsed().as_secs_f64();
        self.set(&theta);
        Ok(self.report.clone())
    }

    /// Puts `theta = [alpha, beta, a0, g0]` into the two models.
    fn set(&mut self, theta: &[f64]) {
        let m = self.normal.landmarks;
        self.avoid.alpha = theta[..m].to_vec();
        self.gate.alpha = theta[m..2 * m].to_vec();
        self.avoid.label_mean = theta[2 * m];
        self.gate.label_mean = theta[2 * m + 1];
        self.avoid.lambda = self.report.lambda;
        self.gate.lambda = self.report.lambda;
        self.avoid.report = self.report.clone();
        self.gate.report = self.report.clone();
        self.avoid.half = Default::default();
        self.gate.half = Default::default();
    }
}

fn check_hold(s: &[f64], n: usize) -> Result<()> {
    if s.len() != n {
        return Err(Error::invalid(
            "hold",
            format!("{} hold values for {n} labels", s.len()),
        ));
    }
    if let Some(p) = s.iter().position(|v| !v.is_finite()) {
        return Err(Error::invalid(
            "hold",
            format!("hold of frame {p} is {}", s[p]),
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Frames on a line, `a(x) = sin(x)`, `g(x) = 0.5 + 0.4 cos(x)`, holds in [-1, 1].
    #[allow(clippy::type_complexity)]
    fn data(n: usize, seed: u64) -> (Vec<f32>, Vec<f64>, Vec<f64>, Vec<f64>, Vec<f64>) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut x = Vec::new();
        let (mut s, mut y, mut a, mut g) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for _ in 0..n {
            let v: f64 = rng.gen_range(-3.0..3.0);
            let h: f64 = rng.gen_range(-1.0..1.0);
            x.push(v as f32);
            x.push((0.3 * v) as f32);
            let (ai, gi) = (v.sin(), 0.5 + 0.4 * v.cos());
            s.push(h);
            y.push(ai + gi * h);
            a.push(ai);
            g.push(gi);
        }
        (x, s, y, a, g)
    }

    fn opts(m: usize) -> FitOptions {
        FitOptions {
            lambda: Some(1e-4),
            landmarks: Some(m),
            threads: 1,
            ..FitOptions::default()
        }
    }

    #[test]
    fn recovers_both_functions_from_their_sum() {
        let (x, s, y, _, _) = data(600, 1);
        let fit = JointFit::fit(&x, 2, &s, &y, None, &opts(60)).unwrap();
        let (xt, _, _, a, g) = data(200, 2);
        let pa = fit.avoid.predict_batch_f64(&xt).unwrap();
        let pg = fit.gate.predict_batch_f64(&xt).unwrap();
        let err = |p: &[f64], t: &[f64]| {
            (p.iter().zip(t).map(|(p, t)| (p - t).powi(2)).sum::<f64>() / t.len() as f64).sqrt()
        };
        assert!(err(&pa, &a) < 0.02, "avoidance RMSE {}", err(&pa, &a));
        assert!(err(&pg, &g) < 0.03, "gate RMSE {}", err(&pg, &g));
        assert!(fit.gate.shares_support(&fit.avoid));
    }

    #[test]
    fn update_is_the_refit_with_the_same_landmarks() {
        let (x, s, y, _, _) = data(400, 3);
        let o = opts(40);
        let all = JointFit::fit(&x, 2, &s, &y, None, &o).unwrap();
        // The landmarks of a fit on the first 300 frames are not those of `all`, so the
        // reference is built by hand: the same basis, the sums of all frames.
        let mut part = JointFit::fit(&x[..600], 2, &s[..300], &y[..300], None, &o).unwrap();
        let mut reference = part.clone();
        reference.normal = NormalEquations::new(40);
        let w = vec![1.0; 400];
        reference.normal.add(&part.avoid, &x, &s, &y, &w, Par::Seq);
        let (theta, _) = reference.normal.solve(&part.avoid, 1e-4, Par::Seq).unwrap();
        reference.set(&theta);
        part.update(&x[600..], &s[300..], &y[300..], None, Par::Seq)
            .unwrap();
        assert_eq!(part.normal.frames, 400);
        // Compared by prediction: the coefficients of an ill-conditioned K_mm move with the
        // rounding of the sums (added in other blocks), the functions do not.
        let (xt, _, _, _, _) = data(100, 9);
        for (m, r) in [
            (&part.avoid, &reference.avoid),
            (&part.gate, &reference.gate),
        ] {
            let (pm, pr) = (
                m.predict_batch_f64(&xt).unwrap(),
                r.predict_batch_f64(&xt).unwrap(),
            );
            for (a, b) in pm.iter().zip(&pr) {
                assert!((a - b).abs() < 1e-6, "{a} vs {b}");
            }
        }
        assert!(all.normal.frames == 400);
    }

    #[test]
    fn packed_round_trip() {
        let (x, s, y, _, _) = data(100, 4);
        let fit = JointFit::fit(&x, 2, &s, &y, None, &opts(10)).unwrap();
        let n = &fit.normal;
        let back =
            NormalEquations::from_packed(10, &n.packed_lower(), n.rhs.clone(), n.frames).unwrap();
        assert_eq!(back.packed_lower(), n.packed_lower());
        assert!(NormalEquations::from_packed(11, &n.packed_lower(), n.rhs.clone(), 1).is_err());
    }

    #[test]
    fn refuses_bad_holds_and_no_lambda() {
        let (x, s, y, _, _) = data(50, 5);
        assert!(JointFit::fit(&x, 2, &s[..10], &y, None, &opts(10)).is_err());
        let mut bad = s.clone();
        bad[3] = f64::NAN;
        assert!(JointFit::fit(&x, 2, &bad, &y, None, &opts(10)).is_err());
        let o = FitOptions {
            lambda: None,
            ..opts(10)
        };
        assert!(JointFit::fit(&x, 2, &s, &y, None, &o).is_err());
    }
}
