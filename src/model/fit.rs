//! The exact fit: the kernel matrix `K + lambda W^-1` built in place and factored in place by
//! faer's Cholesky (LLT), so the fit holds one `n x n` matrix; a singular system raises lambda
//! by a growing jitter ([`with_jitter`], the one recovery of every fit).

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt::factor::{
    cholesky_in_place, cholesky_in_place_scratch, LltRegularization,
};
use faer::linalg::triangular_solve::{
    solve_lower_triangular_in_place, solve_upper_triangular_in_place,
};
use faer::{MatMut, MatRef, Par};

use super::kernel::{rbf_gram_lower, Rows};
use super::simd_state;
use crate::{Error, Result};

/// How many growing jitters a singular system is retried with before giving up.
const JITTERS: i32 = 9;

/// The lower Cholesky factor of `K + lambda W^-1` and the lambda actually used.
pub struct Factor {
    /// Column-major `n x n`; the lower triangle is `L`, the strict upper triangle is unspecified.
    pub l: Vec<f64>,
    /// Order.
    pub n: usize,
    /// Lambda used (raised from the requested one if the system was singular).
    pub lambda: f64,
}

/// Factors the `n x n` lower triangle in `a` (column-major) in place; `false` if it is not
/// (numerically) positive definite.
pub fn chol_in_place(a: &mut [f64], n: usize, par: Par) -> bool {
    let mut mem = MemBuffer::new(cholesky_in_place_scratch::<f64>(n, par, Default::default()));
    let stack = MemStack::new(&mut mem);
    let m = MatMut::from_column_major_slice_mut(a, n, n);
    let ok = cholesky_in_place(
        m,
        LltRegularization::default(),
        par,
        stack,
        Default::default(),
    )
    .is_ok();
    simd_state::after(par);
    ok && (0..n).all(|i| a[i * n + i].is_finite() && a[i * n + i] > 0.0)
}

/// Solves `L L^T x = b` in place with the lower factor `l` (column-major, leading dimension
/// `ld`, order `n`); `b` holds one or more right-hand sides, `n` values each, column-major.
pub fn chol_solve(l: &[f64], ld: usize, n: usize, b: &mut [f64], par: Par) {
    let lm = MatRef::from_column_major_slice_with_stride(l, n, n, ld);
    let mut rhs = MatMut::from_column_major_slice_mut(b, n, b.len() / n.max(1));
    solve_lower_triangular_in_place(lm, rhs.as_mut(), par);
    solve_upper_triangular_in_place(lm.transpose(), rhs.as_mut(), par);
    simd_state::after(par);
}

/// Solves a ridge system as it is (`attempt(0.0)`) and, while `attempt` finds it numerically
/// singular (returns `None`), with a jitter of `scale * 1e-12 * 10^k` added to its ridge for
/// `k = 0 .. JITTERS` (`scale`: the system's mean diagonal). Returns the solution and the jitter
/// it needed, or the last jitter tried.
pub fn with_jitter<T>(
    scale: f64,
    mut attempt: impl FnMut(f64) -> Option<T>,
) -> std::result::Result<(T, f64), f64> {
    let mut jitter = 0.0;
    for k in 0..=JITTERS {
        if let Some(t) = attempt(jitter) {
            return Ok((t, jitter));
        }
        if k == JITTERS {
            break;
        }
        jitter = scale * 1e-12 * 10f64.powi(k);
    }
    Err(jitter)
}

/// Builds `K + lambda W^-1` for the rows `x` and factors it, raising lambda by a growing jitter
/// while the system is numerically singular (Cholesky fails, or the solution is not finite;
/// [`with_jitter`]). Returns the factor and `alpha = (K + lambda W^-1)^-1 y`.
pub fn factor_and_solve(
    x: &Rows,
    gamma: f64,
    lambda: f64,
    w: &[f64],
    y: &[f64],
    par: Par,
    reuse: Option<Vec<f64>>,
) -> Result<(Factor, Vec<f64>)> {
    let n = x.nrows();
    let mut buf = reuse.unwrap_or_default();
    let mut fresh = buf.len() == n * n;
    if !fresh {
        buf = vec![0.0; n * n];
    }
    // The mean diagonal of K + lambda W^-1 (the kernel's diagonal is 1).
    let scale = 1.0 + w.iter().map(|wi| lambda / wi).sum::<f64>() / n.max(1) as f64;
    let solved = with_jitter(scale, |jitter| {
        // The factorisation overwrote the kernel of a failed attempt: build it again.
        if !fresh {
            rbf_gram_lower(x, gamma, &mut buf, par);
        }
        fresh = false;
        let lam = lambda + jitter;
        for i in 0..n {
            buf[i * n + i] += lam / w[i];
        }
        if !chol_in_place(&mut buf, n, par) {
            return None;
        }
        let mut alpha = y.to_vec();
        chol_solve(&buf, n, n, &mut alpha, par);
        alpha.iter().all(|a| a.is_finite()).then_some(alpha)
    });
    match solved {
        Ok((alpha, jitter)) => Ok((
            Factor {
                l: buf,
                n,
                lambda: lambda + jitter,
            },
            alpha,
        )),
        Err(jitter) => Err(Error::invalid(
            "lambda",
            format!("K + lambda I stays singular up to lambda = {:e} (gamma = {gamma:e}); check for NaN-free, varied features", lambda + jitter),
        )),
    }
}

/// Bytes of memory available to this process according to `/proc/meminfo` (`MemAvailable`).
pub fn available_memory() -> Option<u64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// Refuses an allocation of about `need` bytes that exceeds 90% of `available` (from
/// `/proc/meminfo` when `None`), before anything is allocated.
pub fn check_memory(need: u64, available: Option<u64>, n: usize, what: &str) -> Result<()> {
    let Some(avail) = available.or_else(available_memory) else {
        return Ok(());
    };
    if need as f64 > 0.9 * avail as f64 {
        let gib = |b: u64| b as f64 / (1u64 << 30) as f64;
        return Err(Error::invalid(
            "memory",
            format!(
                "{what} of {n} frames needs about {:.1} GiB, only {:.1} GiB available (/proc/meminfo MemAvailable); use --landmarks M (e.g. --landmarks 4000) for a Nystroem fit",
                gib(need),
                gib(avail)
            ),
        ));
    }
    Ok(())
}
