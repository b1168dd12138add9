//! Structure-tensor orientation histogram: Sobel gradients, box-averaged tensor, per-pixel larger
//! eigenvalue added into its orientation bin, summed per cell and then per window.

use super::windows::Windows;
use std::f32::consts::{FRAC_PI_2, PI};

/// Bin coordinates this close to a bin edge are recomputed exactly in `f64`.
const EDGE_EPS: f32 = 1e-3;

/// Buffers of the structure-tensor family.
#[derive(Clone, Debug)]
pub struct TensorStage {
    width: usize,
    height: usize,
    bins: usize,
    radius: usize,
    /// Horizontally box-summed `Ix^2`, `Ix Iy`, `Iy^2`, each `width * height`.
    hsum: [Vec<f32>; 3],
    /// One row of products, padded by `radius` on both sides.
    prow: [Vec<f32>; 3],
    /// One row of averaged tensor entries.
    jrow: [Vec<f32>; 3],
    /// Larger eigenvalue of one row.
    l1: Vec<f32>,
    /// Fractional bin coordinate of one row.
    tbin: Vec<f32>,
    /// Per-cell histograms, `cells * bins`.
    hist: Vec<f64>,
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
        cells: usize,
    ) -> Self {
        let radius = neighbourhood / 2;
        let plane = || vec![0.0f32; width * height];
        let prow = || vec![0.0f32; width + 2 * radius];
        let row = || vec![0.0f32; width];
        TensorStage {
            width,
            height,
            bins,
            radius,
            hsum: [plane(), plane(), plane()],
            prow: [prow(), prow(), prow()],
            jrow: [row(), row(), row()],
            l1: row(),
            tbin: row(),
            hist: vec![0.0; cells * bins],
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
        let pw = w + 2;
        // Gradients and products, then the horizontal box sum of each product row.
        for y in 0..h {
            let up = &pad[y * pw..(y + 1) * pw];
            let mid = &pad[(y + 1) * pw..(y + 2) * pw];
            let down = &pad[(y + 2) * pw..(y + 3) * pw];
            let [pxx, pxy, pyy] = &mut self.prow;
            let (pxx, pxy, pyy) = (&mut pxx[r..r + w], &mut pxy[r..r + w], &mut pyy[r..r + w]);
            for x in 0..w {
                let ix =
                    (up[x + 2] - up[x]) + 2.0 * (mid[x + 2] - mid[x]) + (down[x + 2] - down[x]);
                let iy = (down[x] + 2.0 * down[x + 1] + down[x + 2])
                    - (up[x] + 2.0 * up[x + 1] + up[x + 2]);
                pxx[x] = ix * ix;
                pxy[x] = ix * iy;
                pyy[x] = iy * iy;
            }
            for (prow, hs) in self.prow.iter_mut().zip(self.hsum.iter_mut()) {
                for k in 1..=r {
                    prow[r - k] = prow[r + reflect(-(k as isize), w)];
                    prow[r + w - 1 + k] = prow[r + reflect((w - 1 + k) as isize, w)];
                }
                let dst = &mut hs[y * w..(y + 1) * w];
                dst.copy_from_slice(&prow[..w]);
                for k in 1..=2 * r {
                    let src = &prow[k..k + w];
                    for x in 0..w {
                        dst[x] += src[x];
                    }
                }
            }
        }
        self.hist.fill(0.0);
        let inv = 1.0 / ((2 * r + 1) * (2 * r + 1)) as f32;
        let tscale = self.bins as f32 / (2.0 * PI);
        let ncx = windows.cells_x();
        for y in 0..h {
            // Vertical box sum: the averaged tensor entries of row y.
            for (hs, jr) in self.hsum.iter().zip(self.jrow.iter_mut()) {
                let first = reflect(y as isize - r as isize, h);
                jr.copy_from_slice(&hs[first * w..(first + 1) * w]);
                for k in 1..=2 * r {
                    let yy = reflect(y as isize - r as isize + k as isize, h);
                    let src = &hs[yy * w..(yy + 1) * w];
                    for x in 0..w {
                        jr[x] += src[x];
                    }
                }
                for v in jr.iter_mut() {
                    *v *= inv;
                }
            }
            let [ja, jb, jc] = &self.jrow;
            for x in 0..w {
                let (a, b, c) = (ja[x], jb[x], jc[x]);
                let half = 0.5 * (a - c);
                self.l1[x] = 0.5 * (a + c) + (half * half + b * b).sqrt();
                let phi = atan2_approx(2.0 * b, a - c);
                let phi = if phi < 0.0 { phi + 2.0 * PI } else { phi };
                self.tbin[x] = phi * tscale;
            }
            let base = windows.row_cell[y] * ncx;
            let bins = self.bins;
            for x in 0..w {
                let t = self.tbin[x];
                let frac = t - t.floor();
                let bin = if frac < EDGE_EPS || frac > 1.0 - EDGE_EPS {
                    exact_bin(ja[x], jb[x], jc[x], bins)
                } else {
                    (t as usize).min(bins - 1)
                };
                self.hist[(base + windows.col_cell[x]) * bins + bin] += self.l1[x] as f64;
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
