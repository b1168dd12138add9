//! Structure-tensor orientation histogram: Sobel gradients, box-averaged tensor, per-pixel larger
//! eigenvalue added into its orientation bin, summed per cell and then per window.

use super::windows::Windows;
use std::f32::consts::{FRAC_PI_2, PI};

/// Bin coordinates this close to a bin edge are recomputed exactly in `f64`.
const EDGE_EPS: f32 = 1e-3;

/// Flag bit of a pixel whose bin coordinate is within [`EDGE_EPS`] of a bin edge.
const NEAR_EDGE: u32 = 1 << 31;

/// Rows between exact recomputations of the running vertical box sums.
const RESYNC: usize = 16;

/// Buffers of the structure-tensor family.
#[derive(Clone, Debug)]
pub struct TensorStage {
    width: usize,
    height: usize,
    bins: usize,
    radius: usize,
    /// `Ix^2`, `Ix Iy`, `Iy^2` of the last `2 radius + 2` rows (a ring indexed by row modulo its
    /// size), each `width * (2 radius + 2)`.
    prod: [Vec<f32>; 3],
    /// Vertical box sums of one row, padded by `radius` on both sides (reflect-101).
    vsum: [Vec<f32>; 3],
    /// One row of averaged tensor entries.
    jrow: [Vec<f32>; 3],
    /// Larger eigenvalue of one row.
    l1: Vec<f32>,
    /// Histogram index (interleave lane, cell column, bin) of each pixel of one row, with
    /// [`NEAR_EDGE`] set when the bin must be recomputed exactly.
    code: Vec<u32>,
    /// Histogram offset of each column: interleave lane and cell column.
    col_off: Vec<u32>,
    /// Four interleaved per-cell histograms, each `cells * bins`.
    hist: Vec<f64>,
    /// Length of one of the four histograms.
    hist_lane: usize,
}

/// `dst[x] = sum over k < n of src(k)[x]`, fused for the default 7-wide box.
#[inline(always)]
fn box_sum<'a, F: Fn(usize) -> &'a [f32]>(dst: &mut [f32], src: F, n: usize) {
    let w = dst.len();
    if n == 7 {
        let (a, b, c, d, e, f, g) = (
            &src(0)[..w],
            &src(1)[..w],
            &src(2)[..w],
            &src(3)[..w],
            &src(4)[..w],
            &src(5)[..w],
            &src(6)[..w],
        );
        for x in 0..w {
            dst[x] = ((a[x] + b[x]) + (c[x] + d[x])) + ((e[x] + f[x]) + g[x]);
        }
        return;
    }
    dst.copy_from_slice(&src(0)[..w]);
    for k in 1..n {
        for (d, s) in dst.iter_mut().zip(&src(k)[..w]) {
            *d += *s;
        }
    }
}

/// `atan2(y, x)` in `(-pi, pi]` to within about 1e-5 rad, branch-free so that loops vectorise.
#[inline(always)]
pub fn atan2_approx(y: f32, x: f32) -> f32 {
    let ax = x.abs();
    let ay = y.abs();
    let mx = ax.max(ay);
    let mn = ax.min(ay);
    let a = mn / mx.max(f32::MIN_POSITIVE);
    let s = a * a;
    let p = -0.011_721_2_f32;
    let p = p * s + 0.052_653_32;
    let p = p * s - 0.116_432_87;
    let p = p * s + 0.193_543_46;
    let p = p * s - 0.332_623_47;
    let p = p * s + 0.999_977_26;
    let mut r = p * a;
    r = if ay > ax { FRAC_PI_2 - r } else { r };
    r = if x < 0.0 { PI - r } else { r };
    r.copysign(y)
}

/// Exact orientation bin of tensor `(a, b, c)` = `(Ixx, Ixy, Iyy)`, as `docs/features.md` says.
pub fn exact_bin(a: f32, b: f32, c: f32, bins: usize) -> usize {
    let theta =
        (0.5 * (2.0 * b as f64).atan2(a as f64 - c as f64)).rem_euclid(std::f64::consts::PI);
    ((theta / (std::f64::consts::PI / bins as f64)) as usize).min(bins - 1)
}

fn reflect(i: isize, n: usize) -> usize {
    let n = n as isize;
    let mut i = i;
    loop {
        if i < 0 {
            i = -i;
        } else if i >= n {
            i = 2 * (n - 1) - i;
        } else {
            return i as usize;
        }
    }
}

impl TensorStage {
    /// Buffers for `width x height` frames, `bins` orientation bins, a `neighbourhood`-wide box.
    pub fn new(
        width: usize,
        height: usize,
        bins: usize,
        neighbourhood: usize,
        windows: &Windows,
    ) -> Self {
        let cells = windows.cells();
        let radius = neighbourhood / 2;
        let plane = || vec![0.0f32; width * (2 * radius + 2)];
        let prow = || vec![0.0f32; width + 2 * radius];
        let row = || vec![0.0f32; width];
        TensorStage {
            width,
            height,
            bins,
            radius,
            prod: [plane(), plane(), plane()],
            vsum: [prow(), prow(), prow()],
            jrow: [row(), row(), row()],
            l1: row(),
            code: vec![0; width],
            hist: vec![0.0; 4 * cells * bins],
            hist_lane: cells * bins,
            col_off: (0..width)
                .map(|x| ((x & 3) * cells * bins + windows.col_cell[x] * bins) as u32)
                .collect(),
        }
    }

    /// Gradients and their products of frame row `y`, into ring slot `y % (2 radius + 2)`.
    #[inline(always)]
    fn products_row(&mut self, pad: &[f32], y: usize) {
        let (w, r) = (self.width, self.radius);
        let pw = w + 2;
        let slot = y % (2 * r + 2);
        let up = &pad[y * pw..(y + 1) * pw];
        let mid = &pad[(y + 1) * pw..(y + 2) * pw];
        let down = &pad[(y + 2) * pw..(y + 3) * pw];
        let (u0, u1, u2) = (&up[..w], &up[1..w + 1], &up[2..w + 2]);
        let (m0, m2) = (&mid[..w], &mid[2..w + 2]);
        let (d0, d1, d2) = (&down[..w], &down[1..w + 1], &down[2..w + 2]);
        let [pxx, pxy, pyy] = &mut self.prod;
        let range = slot * w..(slot + 1) * w;
        let (pxx, pxy, pyy) = (
            &mut pxx[range.clone()],
            &mut pxy[range.clone()],
            &mut pyy[range],
        );
        for x in 0..w {
            let ix = (u2[x] - u0[x]) + 2.0 * (m2[x] - m0[x]) + (d2[x] - d0[x]);
            let iy = (d0[x] + 2.0 * d1[x] + d2[x]) - (u0[x] + 2.0 * u1[x] + u2[x]);
            pxx[x] = ix * ix;
            pxy[x] = ix * iy;
            pyy[x] = iy * iy;
        }
    }

    /// Computes the family from the reflect-101 padded (by 1) image `pad` into
    /// `out[w * stride + offset + k]`.
    #[inline(always)]
    pub fn run(
        &mut self,
        pad: &[f32],
        windows: &Windows,
        out: &mut [f32],
        stride: usize,
        offset: usize,
    ) {
        let (w, h, r) = (self.width, self.height, self.radius);
        let ring = 2 * r + 2;
        self.hist.fill(0.0);
        for y in 0..=r.min(h - 1) {
            self.products_row(pad, y);
        }
        let inv = 1.0 / ((2 * r + 1) * (2 * r + 1)) as f32;
        let tscale = self.bins as f32 / (2.0 * PI);
        let ncx = windows.cells_x();
        let slot_of = |q: isize| reflect(q, h) % ring;
        for y in 0..h {
            if y + r < h && y + r > r {
                self.products_row(pad, y + r);
            }
            // Vertical box sums (rows y - r ..= y + r, reflected at the borders): updated by
            // one row in, one row out, and recomputed every RESYNC rows to bound f32 drift.
            for (prod, vs) in self.prod.iter().zip(self.vsum.iter_mut()) {
                let row = |q: isize| {
                    let s = slot_of(q);
                    &prod[s * w..(s + 1) * w]
                };
                let dst = &mut vs[r..r + w];
                if y % RESYNC == 0 {
                    box_sum(
                        dst,
                        |k| row(y as isize - r as isize + k as isize),
                        2 * r + 1,
                    );
                } else {
                    let (add, sub) = (row((y + r) as isize), row(y as isize - r as isize - 1));
                    for ((d, a), s) in dst.iter_mut().zip(add).zip(sub) {
                        *d = (*d + *a) - *s;
                    }
                }
                for k in 1..=r {
                    vs[r - k] = vs[r + reflect(-(k as isize), w)];
                    vs[r + w - 1 + k] = vs[r + reflect((w - 1 + k) as isize, w)];
                }
            }
            // Horizontal box sums: the averaged tensor entries of row y.
            for (vs, jr) in self.vsum.iter().zip(self.jrow.iter_mut()) {
                box_sum(jr, |k| &vs[k..k + w], 2 * r + 1);
                for v in jr.iter_mut() {
                    *v *= inv;
                }
            }
            let [ja, jb, jc] = &self.jrow;
            let (ja, jb, jc) = (&ja[..w], &jb[..w], &jc[..w]);
            let (l1, code) = (&mut self.l1[..w], &mut self.code[..w]);
            let col_off = &self.col_off[..w];
            let top = (self.bins - 1) as f32;
            for x in 0..w {
                let (a, b, c) = (ja[x], jb[x], jc[x]);
                let half = 0.5 * (a - c);
                l1[x] = 0.5 * (a + c) + (half * half + b * b).sqrt();
                let phi = atan2_approx(2.0 * b, a - c);
                let phi = if phi < 0.0 { phi + 2.0 * PI } else { phi };
                let t = phi * tscale;
                let fl = t.floor();
                let frac = t - fl;
                let near = if (EDGE_EPS..=1.0 - EDGE_EPS).contains(&frac) {
                    0
                } else {
                    NEAR_EDGE
                };
                // Never NaN (max/min return the other operand), and within 0 ..= bins - 1.
                let bin = fl.max(0.0).min(top);
                // SAFETY: `bin` is finite and in 0 ..= bins - 1 (<= 359), which fits in a u32.
                let bin: u32 = unsafe { bin.to_int_unchecked() };
                code[x] = (col_off[x] + bin) | near;
            }
            let hist = &mut self.hist[windows.row_cell[y] * ncx * self.bins..];
            let bins = self.bins;
            for x in 0..w {
                let cx = code[x];
                // Four interleaved histograms (by x mod 4) break the add-store-load chain of
                // equal bins.
                let idx = if cx & NEAR_EDGE != 0 {
                    if l1[x] == 0.0 {
                        continue;
                    }
                    col_off[x] as usize + exact_bin(ja[x], jb[x], jc[x], bins)
                } else {
                    cx as usize
                };
                hist[idx] += l1[x] as f64;
            }
        }
        let (first, rest) = self.hist.split_at_mut(self.hist_lane);
        for lane in rest.chunks_exact(self.hist_lane) {
            for (d, s) in first.iter_mut().zip(lane) {
                *d += *s;
            }
        }
        for (wi, win) in windows.windows.iter().enumerate() {
            let n = win.pixels() as f64;
            for k in 0..self.bins {
                out[wi * stride + offset + k] =
                    (windows.window_sum(win, &self.hist, self.bins, k) / n) as f32;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn atan2_approx_is_close() {
        let mut worst = 0.0f32;
        for i in 0..2000 {
            for j in 0..50 {
                let ang = i as f32 / 2000.0 * 2.0 * PI - PI;
                let rad = 1e-3 + j as f32;
                let (y, x) = (rad * ang.sin(), rad * ang.cos());
                worst = worst.max((atan2_approx(y, x) - y.atan2(x)).abs());
            }
        }
        assert!(worst < 2e-5, "worst {worst}");
        assert_eq!(atan2_approx(0.0, 0.0), 0.0);
        assert_eq!(atan2_approx(0.0, -1.0), PI);
    }

    #[test]
    fn exact_bin_edges() {
        assert_eq!(exact_bin(1.0, 0.0, 0.0, 15), 0);
        assert_eq!(exact_bin(1.0, -1e-10, 0.0, 15), 14);
        assert_eq!(exact_bin(0.0, 0.0, 1.0, 15), 7);
    }

    #[test]
    fn reflect_101() {
        assert_eq!(reflect(-1, 5), 1);
        assert_eq!(reflect(-3, 5), 3);
        assert_eq!(reflect(5, 5), 3);
        assert_eq!(reflect(7, 5), 1);
    }
}
