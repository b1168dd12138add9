//! The support rows in half precision for the one-frame prediction of the flight loop.
//!
//! One prediction reads every support row once: at n = 5000 frames of d = 2646 features that is
//! 53 MB of `f32`, a memory-bound 2 ms a frame. Here each feature is first centred and scaled by
//! the support's own mean and spread (so every stored value is of order 1 and `f16` keeps 11
//! significant bits of it whatever the raw units), then stored as `f16`: half the bytes. The
//! squared distance to a query is `||u||^2 - 2 (s * u) . z_i + ||s * z_i||^2` with `u` the
//! centred query, `s` the spreads and `z_i` the stored row, the norms taken of the rounded rows
//! so that the distance is exact for the rounded support point.

use half::f16;

/// Support rows stored as `f16` after per-feature centring and scaling.
#[derive(Clone, Debug)]
pub struct HalfRows {
    /// Row-major `n x d`: `(support - center) / scale`, rounded to `f16`.
    data: Vec<f16>,
    /// Per-feature mean of the support rows.
    center: Vec<f32>,
    /// Per-feature spread (standard deviation, 1 where it is 0).
    scale: Vec<f32>,
    /// `||scale * z_i||^2` of the rounded rows.
    norms: Vec<f64>,
    /// Row length.
    d: usize,
}

impl HalfRows {
    /// Rounds the row-major `support` rows (`support.len() / d` of them) to half precision.
    pub fn new(support: &[f32], d: usize) -> HalfRows {
        let n = support.len().checked_div(d).unwrap_or(0);
        let mut center = vec![0.0f64; d];
        let mut sq = vec![0.0f64; d];
        for row in support.chunks_exact(d.max(1)) {
            for ((c, s), &v) in center.iter_mut().zip(&mut sq).zip(row) {
                *c += f64::from(v);
                *s += f64::from(v) * f64::from(v);
            }
        }
        let nf = n.max(1) as f64;
        let scale: Vec<f32> = center
            .iter()
            .zip(&sq)
            .map(|(&c, &s)| {
                let var = (s / nf - (c / nf).powi(2)).max(0.0);
                let sd = var.sqrt() as f32;
                if sd.is_finite() && sd > 0.0 {
                    sd
                } else {
                    1.0
                }
            })
            .collect();
        let center: Vec<f32> = center.iter().map(|&c| (c / nf) as f32).collect();
        let mut data = Vec::with_capacity(n * d);
        let mut norms = Vec::with_capacity(n);
        for row in support.chunks_exact(d.max(1)) {
            let mut norm = 0.0f64;
            for ((&v, &c), &s) in row.iter().zip(&center).zip(&scale) {
                let z = f16::from_f32((v - c) / s);
                let back = f64::from(z.to_f32()) * f64::from(s);
                norm += back * back;
                data.push(z);
            }
            norms.push(norm);
        }
        HalfRows {
            data,
            center,
            scale,
            norms,
            d,
        }
    }

    /// Number of rows.
    pub fn nrows(&self) -> usize {
        self.norms.len()
    }

    /// Squared distances from the query `q` (raw support coordinates, length `d`) to every
    /// row, into `out` (length [`HalfRows::nrows`]); `v` is a scratch buffer of length `d`.
    pub fn sq_distances(&self, q: &[f32], v: &mut [f32], out: &mut [f64]) {
        let d = self.d;
        let mut uu = 0.0f64;
        for (((vi, &qi), &c), &s) in v.iter_mut().zip(q).zip(&self.center).zip(&self.scale) {
            let u = qi - c;
            uu += f64::from(u) * f64::from(u);
            *vi = s * u;
        }
        let dot = dot_kernel();
        for ((o, row), &norm) in out
            .iter_mut()
            .zip(self.data.chunks_exact(d.max(1)))
            .zip(&self.norms)
        {
            *o = (uu - 2.0 * f64::from(dot(row, v)) + norm).max(0.0);
        }
    }
}

/// A dot product of `f16` values with `f32` values.
type DotFn = fn(&[f16], &[f32]) -> f32;

/// The fastest dot product this CPU runs (AVX-512, else AVX2 + FMA + F16C, where present); all
/// but the portable one give the same value, bit for bit.
fn dot_kernel() -> DotFn {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2")
        && std::arch::is_x86_feature_detected!("fma")
        && std::arch::is_x86_feature_detected!("f16c")
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            return dot_avx512;
        }
        return dot_avx2;
    }
    dot_portable
}

/// `sum z_i v_i` in plain Rust.
pub fn dot_portable(z: &[f16], v: &[f32]) -> f32 {
    let n = z.len().min(v.len());
    let (z, v) = (&z[..n], &v[..n]);
    let mut acc = [0.0f32; 8];
    let (zc, vc) = (z.chunks_exact(8), v.chunks_exact(8));
    let (zr, vr) = (zc.remainder(), vc.remainder());
    for (a, b) in zc.zip(vc) {
        for k in 0..8 {
            acc[k] += a[k].to_f32() * b[k];
        }
    }
    let mut s: f32 = acc.iter().sum();
    for (a, b) in zr.iter().zip(vr) {
        s += a.to_f32() * b;
    }
    s
}

/// [`dot_portable`] with AVX2, FMA and F16C (checked by [`dot_kernel`] before it is chosen).
#[cfg(target_arch = "x86_64")]
fn dot_avx2(z: &[f16], v: &[f32]) -> f32 {
    // SAFETY: only returned by `dot_kernel` after checking the three CPU features.
    unsafe { dot_avx2_impl(z, v) }
}

/// The AVX2 body: 32 values per step into four FMA accumulators.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,f16c")]
unsafe fn dot_avx2_impl(z: &[f16], v: &[f32]) -> f32 {
    use core::arch::x86_64::*;
    let n = z.len().min(v.len());
    let steps = n / 32;
    let (zp, vp) = (z.as_ptr(), v.as_ptr());
    let mut acc = [_mm256_setzero_ps(); 4];
    for i in 0..steps {
        for (k, a) in acc.iter_mut().enumerate() {
            let at = i * 32 + k * 8;
            // SAFETY: at + 8 <= steps * 32 <= n, within both slices; unaligned loads.
            let (h, f) = unsafe {
                (
                    _mm_loadu_si128(zp.add(at) as *const __m128i),
                    _mm256_loadu_ps(vp.add(at)),
                )
            };
            *a = _mm256_fmadd_ps(_mm256_cvtph_ps(h), f, *a);
        }
    }
    let sum = _mm256_add_ps(_mm256_add_ps(acc[0], acc[1]), _mm256_add_ps(acc[2], acc[3]));
    let mut lanes = [0.0f32; 8];
    // SAFETY: `lanes` holds 8 f32.
    unsafe { _mm256_storeu_ps(lanes.as_mut_ptr(), sum) };
    let mut s: f32 = lanes.iter().sum();
    for (a, b) in z[steps * 32..n].iter().zip(&v[steps * 32..n]) {
        s += a.to_f32() * b;
    }
    s
}

/// [`dot_portable`] with AVX-512 (checked by [`dot_kernel`] before it is chosen).
#[cfg(target_arch = "x86_64")]
fn dot_avx512(z: &[f16], v: &[f32]) -> f32 {
    // SAFETY: only returned by `dot_kernel` after checking the four CPU features.
    unsafe { dot_avx512_impl(z, v) }
}

/// The AVX2 body's sums in 512-bit registers: each holds two of its accumulators, which get the
/// same products in the same order, and they are reduced as it reduces them. So the value is
/// the AVX2 kernel's, bit for bit (a flight is the same on either CPU), about 15 % faster on an
/// AMD Zen 5 core (half the conversions and multiply-adds).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma,f16c")]
unsafe fn dot_avx512_impl(z: &[f16], v: &[f32]) -> f32 {
    use core::arch::x86_64::*;
    let n = z.len().min(v.len());
    let steps = n / 32;
    let (zp, vp) = (z.as_ptr(), v.as_ptr());
    // acc[0] is the AVX2 kernel's acc[0] and acc[1] side by side, acc[1] its acc[2] and acc[3].
    let mut acc = [_mm512_setzero_ps(); 2];
    for i in 0..steps {
        for (k, a) in acc.iter_mut().enumerate() {
            let at = i * 32 + k * 16;
            // SAFETY: at + 16 <= steps * 32 <= n, within both slices; unaligned loads.
            let (h, f) = unsafe {
                (
                    _mm256_loadu_si256(zp.add(at) as *const __m256i),
                    _mm512_loadu_ps(vp.add(at)),
                )
            };
            *a = _mm512_fmadd_ps(_mm512_cvtph_ps(h), f, *a);
        }
    }
    let lo = |a: __m512| _mm512_castps512_ps256(a);
    let hi = |a: __m512| _mm256_castpd_ps(_mm512_extractf64x4_pd::<1>(_mm512_castps_pd(a)));
    let sum = _mm256_add_ps(
        _mm256_add_ps(lo(acc[0]), hi(acc[0])),
        _mm256_add_ps(lo(acc[1]), hi(acc[1])),
    );
    let mut lanes = [0.0f32; 8];
    // SAFETY: `lanes` holds 8 f32.
    unsafe { _mm256_storeu_ps(lanes.as_mut_ptr(), sum) };
    let mut s: f32 = lanes.iter().sum();
    for (a, b) in z[steps * 32..n].iter().zip(&v[steps * 32..n]) {
        s += a.to_f32() * b;
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kernels_agree_with_an_f64_dot() {
        let z: Vec<f16> = (0..1003)
            .map(|i| f16::from_f32(((i * 37 % 101) as f32 - 50.0) / 17.0))
            .collect();
        let v: Vec<f32> = (0..1003)
            .map(|i| ((i * 13 % 29) as f32 - 14.0) / 7.0)
            .collect();
        let want: f64 = z
            .iter()
            .zip(&v)
            .map(|(a, &b)| f64::from(a.to_f32()) * f64::from(b))
            .sum();
        let scale: f64 = z
            .iter()
            .zip(&v)
            .map(|(a, &b)| (f64::from(a.to_f32()) * f64::from(b)).abs())
            .sum();
        for f in [dot_portable, dot_kernel()] {
            let got = f64::from(f(&z, &v));
            assert!((got - want).abs() < 1e-5 * scale, "{got} vs {want}");
        }
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn the_wide_kernels_give_the_same_bits() {
        // The features `dot_kernel` checks before choosing the AVX-512 kernel.
        let wide = std::arch::is_x86_feature_detected!("avx2")
            && std::arch::is_x86_feature_detected!("fma")
            && std::arch::is_x86_feature_detected!("f16c")
            && std::arch::is_x86_feature_detected!("avx512f");
        if !wide {
            eprintln!("skipped: this CPU has no AVX-512");
            return;
        }
        // Lengths around the 32-value step, and the default feature length.
        for n in [0, 1, 31, 32, 33, 63, 64, 95, 1003, 2646] {
            let z: Vec<f16> = (0..n)
                .map(|i| f16::from_f32(((i * 7919 % 211) as f32 - 105.0) / 13.0))
                .collect();
            let v: Vec<f32> = (0..n)
                .map(|i| ((i * 104_729 % 97) as f32 - 48.0) / 3.0 + 1e-3 * i as f32)
                .collect();
            let (a, b) = (dot_avx2(&z, &v), dot_avx512(&z, &v));
            assert_eq!(a.to_bits(), b.to_bits(), "n = {n}: {a} vs {b}");
        }
    }

    #[test]
    fn distances_match_f64_to_half_precision() {
        // Raw units far from zero with tiny spread: the centring keeps the precision.
        let d = 50;
        let rows: Vec<f32> = (0..7 * d)
            .map(|i| 30.0 + ((i * 7919 % 113) as f32) * 1e-3)
            .collect();
        let h = HalfRows::new(&rows, d);
        let q: Vec<f32> = (0..d).map(|j| 30.05 + (j as f32) * 1e-4).collect();
        let mut v = vec![0.0; d];
        let mut out = vec![0.0; 7];
        h.sq_distances(&q, &mut v, &mut out);
        for (i, &got) in out.iter().enumerate() {
            let want: f64 = rows[i * d..(i + 1) * d]
                .iter()
                .zip(&q)
                .map(|(&a, &b)| (f64::from(a) - f64::from(b)).powi(2))
                .sum();
            assert!((got - want).abs() < 2e-3 * want, "row {i}: {got} vs {want}");
        }
    }
}
