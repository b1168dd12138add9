//! Would a sum of kernels over parts of the view help a person-labelled DAgger run? The run's
//! joint design (`y = a(x) + s g(x)`, `s` the hold) uses one RBF kernel on the whole frame's
//! 2646 features: two frames are alike only when every window is alike, so a trunk ahead is
//! learnt anew for every arrangement of the trunks around it. A sum of RBF kernels, one per
//! group of windows (a window column, a pair of neighbouring columns), lets a part of the view
//! carry its share of the command whatever the rest shows. For each iteration K of a run this
//! fits each design on the labelled frames of iterations 0..=K (their stored features) and
//! measures it on iteration K+1's frames (the states K's policy reached, unseen by the fit)
//! against the person's labels and the expert's exact command.
//! `cargo run --release --example additive_r2 -- RUN_DIR [--upto K] [--landmarks M]
//! [--part-weight W] [--gamma-scale X] DESIGN...` with designs `full`, `columns`, `pairs`,
//! `full+columns`, `full+pairs` (landmarks: the total, split evenly between the whole-frame
//! kernel and the parts, and among the parts; `W`: each part's weight in the sum, the
//! whole-frame kernel's being 1).
use std::path::Path;
use std::sync::Arc;

use faer::linalg::matmul::matmul;
use faer::linalg::matmul::triangular::{self, BlockStructure};
use faer::{Accum, MatMut, MatRef, Par};
use rand::seq::index::sample;
use rand::SeedableRng;
use rayon::prelude::*;
use sudav::app::dagger::DaggerOptions;
use sudav::model::fit::{chol_in_place, chol_solve, with_jitter};
use sudav::model::kernel::{median_gamma, rbf_block, rbf_gram_lower, Rows};
use sudav::model::{simd_state, Scaler};
use sudav::session::Session;
use sudav::sim::{Forest, OracleExpert};

mod common;

use common::{last_iteration, r2_columns, run_options, BoxError};

/// Frames summed per block.
const BLOCK: usize = 512;

/// The labelled kept frames of one iteration.
#[derive(Default)]
struct Frames {
    x: Vec<f32>,
    hold: Vec<f64>,
    label: Vec<f64>,
    truth: Vec<f64>,
}

fn frames_of(run: &Path, opts: &DaggerOptions, iteration: usize) -> Result<Frames, BoxError> {
    let hold = opts.hold.ok_or("the run has no heading hold")?;
    let per: Vec<Frames> = (0..opts.train_forests as u64)
        .into_par_iter()
        .map(|i| -> Result<Frames, BoxError> {
            let seed = opts.seed + i;
            let s = Session::open(run.join(format!("iter-{iteration}/train-{seed}")))?;
            let stored = s
                .stored_features()?
                .ok_or("a session without stored features")?;
            let forest = Arc::new(Forest::generate(seed, &opts.sim)?);
            let mut expert = OracleExpert::new(forest, &opts.sim)?;
            let mut out = Frames::default();
            for (i, flown) in s.flown().iter().enumerate() {
                let (Some(label), Some(pose)) = (s.labels().get(&i), flown.pose) else {
                    continue;
                };
                let Some(row) = stored.row(i) else { continue };
                out.x.extend_from_slice(row);
                out.hold.push(f64::from(hold.command(pose.heading_rad)));
                out.label.push(f64::from(label.yaw));
                out.truth.push(f64::from(expert.command_at(&pose)));
            }
            Ok(out)
        })
        .collect::<Result<_, _>>()?;
    let mut all = Frames::default();
    for f in per {
        all.x.extend(f.x);
        all.hold.extend(f.hold);
        all.label.extend(f.label);
        all.truth.extend(f.truth);
    }
    Ok(all)
}

/// One kernel of a sum: the feature columns it reads, its landmarks (standardised, widened
/// once for every block of frames) and its width.
struct Part {
    cols: Vec<usize>,
    landmarks: Rows,
    gamma: f64,
    /// The kernel's weight in the sum (its ridge is `lambda / weight`).
    weight: f64,
}

impl Part {
    fn m(&self) -> usize {
        self.landmarks.nrows()
    }
}

/// A fitted sum-of-kernels joint model.
struct SumFit {
    scaler: Scaler,
    parts: Vec<Part>,
    /// `[alpha (all parts), beta (all parts), a0, g0]`.
    theta: Vec<f64>,
}

fn columns_of(x: &[f32], d: usize, cols: &[usize]) -> Vec<f32> {
    x.chunks(d)
        .flat_map(|r| cols.iter().map(move |&c| r[c]))
        .collect()
}

/// The rows `[k_parts(x), s k_parts(x), 1, s]` of standardised `z` (column-major `c x p`).
fn design_rows(parts: &[Part], z: &[f32], d: usize, s: &[f64], par: Par) -> Vec<f64> {
    let c = s.len();
    let m: usize = parts.iter().map(Part::m).sum();
    let p = 2 * m + 2;
    let mut e = vec![0.0; c * p];
    let mut at = 0;
    for part in parts {
        let q = columns_of(z, d, &part.cols);
        let qr = Rows::from_f32(&q, part.cols.len());
        let mg = part.m();
        rbf_block(
            &qr,
            &part.landmarks,
            part.gamma,
            &mut e[at * c..(at + mg) * c],
            par,
        );
        at += mg;
    }
    let (k, rest) = e.split_at_mut(m * c);
    for j in 0..m {
        for i in 0..c {
            rest[j * c + i] = s[i] * k[j * c + i];
        }
    }
    for i in 0..c {
        rest[m * c + i] = 1.0;
        rest[(m + 1) * c + i] = s[i];
    }
    e
}

/// The numbers every kernel of a fit shares.
struct Shared {
    /// Multiple of each kernel's median-heuristic width.
    gamma_scale: f64,
    /// The ridge.
    lambda: f64,
    /// Seed of the landmark choice and of the median heuristic's pairs.
    seed: u64,
}

fn fit(
    x: &[f32],
    d: usize,
    s: &[f64],
    y: &[f64],
    groups: &[Group],
    shared: &Shared,
) -> Result<SumFit, BoxError> {
    let Shared {
        gamma_scale,
        lambda,
        seed,
    } = *shared;
    let par = Par::rayon(0);
    let n = y.len();
    let scaler = Scaler::fit(x, d);
    let z = scaler.transform_rows(x);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut parts = Vec::new();
    for (cols, m, weight) in groups {
        let zg = columns_of(&z, d, cols);
        let dg = cols.len();
        let gamma = median_gamma(&zg, dg, seed).ok_or("constant features")? * gamma_scale;
        let pick = sample(&mut rng, n, (*m).min(n));
        let mut landmarks = Vec::with_capacity(m * dg);
        for i in pick.iter() {
            landmarks.extend_from_slice(&zg[i * dg..(i + 1) * dg]);
        }
        parts.push(Part {
            cols: cols.clone(),
            landmarks: Rows::from_f32(&landmarks, dg),
            gamma,
            weight: *weight,
        });
    }
    let m: usize = parts.iter().map(Part::m).sum();
    let p = 2 * m + 2;
    let mut gram = vec![0.0; p * p];
    let mut rhs = vec![0.0; p];
    for start in (0..n).step_by(BLOCK) {
        let c = BLOCK.min(n - start);
        let e = design_rows(
            &parts,
            &z[start * d..(start + c) * d],
            d,
            &s[start..start + c],
            par,
        );
        let em = MatRef::from_column_major_slice(&e, c, p);
        matmul(
            MatMut::from_column_major_slice_mut(&mut rhs, p, 1),
            Accum::Add,
            em.transpose(),
            MatRef::from_column_major_slice(&y[start..start + c], c, 1),
            1.0,
            par,
        );
        triangular::matmul(
            MatMut::from_column_major_slice_mut(&mut gram, p, p),
            BlockStructure::TriangularLower,
            Accum::Add,
            em.transpose(),
            BlockStructure::Rectangular,
            em,
            BlockStructure::Rectangular,
            1.0,
            par,
        );
        // faer's kernels leave the AVX upper halves dirty (see sudav::model::simd_state).
        simd_state::after(par);
    }
    // The ridge: each part's K_mm, for the avoidance and for the gate.
    let mut at = 0;
    for part in &parts {
        let mg = part.m();
        let mut kmm = vec![0.0; mg * mg];
        rbf_gram_lower(&part.landmarks, part.gamma, &mut kmm, par);
        for o in [at, m + at] {
            for j in 0..mg {
                for i in j..mg {
                    gram[(o + j) * p + o + i] += lambda / part.weight * kmm[j * mg + i];
                }
            }
        }
        at += mg;
    }
    for i in 2 * m..p {
        gram[i * p + i] += lambda;
    }
    let scale = (0..p).map(|i| gram[i * p + i]).sum::<f64>() / p as f64;
    let (theta, _) = with_jitter(scale, |jitter| {
        let mut f = gram.clone();
        for i in 0..p {
            f[i * p + i] += jitter;
        }
        if !chol_in_place(&mut f, p, par) {
            return None;
        }
        let mut sol = rhs.clone();
        chol_solve(&f, p, p, &mut sol, par);
        sol.iter().all(|v| v.is_finite()).then_some(sol)
    })
    .map_err(|_| "singular system")?;
    Ok(SumFit {
        scaler,
        parts,
        theta,
    })
}

impl SumFit {
    /// The policy's command as flown: `clamp(a + clamp(g, 0, 1) s)`.
    fn command(&self, x: &[f32], d: usize, s: &[f64]) -> Vec<f64> {
        let par = Par::rayon(0);
        let m: usize = self.parts.iter().map(Part::m).sum();
        let n = s.len();
        let mut out = Vec::with_capacity(n);
        for start in (0..n).step_by(BLOCK) {
            let c = BLOCK.min(n - start);
            let z = self.scaler.transform_rows(&x[start * d..(start + c) * d]);
            let sb = &s[start..start + c];
            let e = design_rows(&self.parts, &z, d, sb, par);
            for (i, &si) in sb.iter().enumerate() {
                let mut a = self.theta[2 * m];
                let mut g = self.theta[2 * m + 1];
                for j in 0..m {
                    let k = e[j * c + i];
                    a += self.theta[j] * k;
                    g += self.theta[m + j] * k;
                }
                out.push((a + g.clamp(0.0, 1.0) * si).clamp(-1.0, 1.0));
            }
        }
        out
    }
}

/// The feature columns of the windows in grid columns `cs` (windows are row-major, `per`
/// values each).
fn window_columns(grid: usize, per: usize, cs: &[usize]) -> Vec<usize> {
    let mut out = Vec::new();
    for r in 0..grid {
        for &c in cs {
            let w = r * grid + c;
            out.extend(w * per..(w + 1) * per);
        }
    }
    out.sort_unstable();
    out
}

/// A kernel of a sum: its feature columns, landmarks and weight.
type Group = (Vec<usize>, usize, f64);

/// The kernels of `design`; the parts (not the whole-frame kernel) weigh `weight` each.
fn groups_of(
    design: &str,
    d: usize,
    grid: usize,
    per: usize,
    m: usize,
    weight: f64,
) -> Result<Vec<Group>, BoxError> {
    let columns: Vec<Vec<usize>> = (0..grid).map(|c| window_columns(grid, per, &[c])).collect();
    let pairs: Vec<Vec<usize>> = (0..grid - 1)
        .map(|c| window_columns(grid, per, &[c, c + 1]))
        .collect();
    let full = vec![(0..d).collect::<Vec<_>>()];
    let split = |sets: Vec<Vec<usize>>, total: usize, w: f64| -> Vec<Group> {
        let k = sets.len();
        sets.into_iter().map(|s| (s, total / k, w)).collect()
    };
    Ok(match design {
        "full" => split(full, m, 1.0),
        "columns" => split(columns, m, weight),
        "pairs" => split(pairs, m, weight),
        "full+columns" => {
            let mut g = split(full, m / 2, 1.0);
            g.extend(split(columns, m / 2, weight));
            g
        }
        "full+pairs" => {
            let mut g = split(full, m / 2, 1.0);
            g.extend(split(pairs, m / 2, weight));
            g
        }
        other => return Err(format!("unknown design {other}").into()),
    })
}

fn main() -> Result<(), BoxError> {
    let mut args = std::env::args().skip(1);
    let usage = "usage: additive_r2 RUN_DIR [--upto K] [--landmarks M] [--part-weight W] \
                 [--gamma-scale X] DESIGN...";
    let run = args.next().ok_or(usage)?;
    let run = Path::new(&run);
    let opts = run_options(run)?;
    let (mut upto, mut m, mut designs) = (usize::MAX, opts.landmarks.unwrap_or(2000), Vec::new());
    let (mut weight, mut gamma_scale) = (1.0, opts.gamma_scale);
    while let Some(a) = args.next() {
        let mut value = || args.next().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--upto" => upto = value()?.parse()?,
            "--landmarks" => m = value()?.parse()?,
            "--part-weight" => weight = value()?.parse()?,
            "--gamma-scale" => gamma_scale = value()?.parse()?,
            design => designs.push(design.to_string()),
        }
    }
    if designs.is_empty() {
        return Err(usage.into());
    }
    let d = opts.spec.len();
    let last = last_iteration(run, upto);
    let iterations: Vec<Frames> = (0..=last)
        .map(|k| frames_of(run, &opts, k))
        .collect::<Result<_, _>>()?;
    let lambda = opts.lambda.ok_or("the run has no fixed lambda")?;
    println!(
        "run\tfit on\tdesign\tlandmarks\ttrain n\ttest n\tR2 truth (in)\tR2 truth (next)\tR2 label (next)\tseconds"
    );
    for k in 0..last {
        let test = &iterations[k + 1];
        let (mut x, mut s, mut y, mut truth_in) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for it in &iterations[..=k] {
            x.extend_from_slice(&it.x);
            s.extend_from_slice(&it.hold);
            y.extend_from_slice(&it.label);
            truth_in.extend_from_slice(&it.truth);
        }
        for design in &designs {
            let t0 = std::time::Instant::now();
            let groups = groups_of(design, d, opts.spec.grid, opts.spec.per_window(), m, weight)?;
            let seed = opts.seed.wrapping_add(k as u64);
            let shared = Shared {
                gamma_scale,
                lambda,
                seed,
            };
            let f = fit(&x, d, &s, &y, &groups, &shared)?;
            let inside = f.command(&x, d, &s);
            let next = f.command(&test.x, d, &test.hold);
            println!(
                "{}\t0..={k}\t{design}\t{m}\t{}\t{}\t{}\t{:.0}",
                run.display(),
                y.len(),
                test.label.len(),
                r2_columns(&inside, &truth_in, &next, &test.truth, &test.label),
                t0.elapsed().as_secs_f64()
            );
        }
    }
    Ok(())
}
