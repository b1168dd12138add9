//! Radon projections of each window: a precomputed sparse linear map from window pixels to the
//! bin means of every angle (exact bilinear rotation, zeros outside), applied to all windows of
//! one size at once with the windows as SIMD lanes.

use super::windows::{Window, Windows};

/// Lanes per block: windows processed together (4 AVX vectors).
const BLOCK: usize = 32;

/// The linear map of one window size: for each `(angle, bin)`, weighted window pixels.
#[derive(Clone, Debug)]
pub struct RadonTable {
    /// Window width.
    pub width: usize,
    /// Window height.
    pub height: usize,
    /// Number of angles.
    pub angles: usize,
    /// Bins per projection.
    pub bins: usize,
    /// Entry range of group `angle * bins + bin` is `starts[g]..starts[g + 1]`.
    starts: Vec<usize>,
    /// Window pixel index (`row * width + column`) of each entry.
    pixel: Vec<u32>,
    /// Weight of each entry.
    weight: Vec<f32>,
}

/// Bin edges `floor(b * len / bins)`, `bins + 1` of them.
pub fn bin_edges(len: usize, bins: usize) -> Vec<usize> {
    (0..=bins).map(|b| b * len / bins).collect()
}

impl RadonTable {
    /// Builds the map for `width x height` windows.
    pub fn new(width: usize, height: usize, angles: usize, bins: usize) -> Self {
        let n = width * height;
        let edges = bin_edges(width, bins);
        let mut colbin = vec![0usize; width];
        for b in 0..bins {
            colbin[edges[b]..edges[b + 1]].fill(b);
        }
        let (cx, cy) = ((width as f64 - 1.0) / 2.0, (height as f64 - 1.0) / 2.0);
        let mut starts = vec![0usize];
        let mut pixel = Vec::new();
        let mut weight = Vec::new();
        let mut dense = vec![0.0f64; bins * n];
        for k in 0..angles {
            let t = (k as f64 * 180.0 / angles as f64).to_radians();
            let (s, c) = t.sin_cos();
            dense.fill(0.0);
            for y in 0..height {
                for x in 0..width {
                    let (dx, dy) = (x as f64 - cx, y as f64 - cy);
                    let sx = cx + c * dx + s * dy;
                    let sy = cy - s * dx + c * dy;
                    let (x0, y0) = (sx.floor(), sy.floor());
                    let (fx, fy) = (sx - x0, sy - y0);
                    let b = colbin[x];
                    let norm = 1.0 / (edges[b + 1] - edges[b]) as f64;
                    let taps = [
                        (x0, y0, (1.0 - fx) * (1.0 - fy)),
                        (x0 + 1.0, y0, fx * (1.0 - fy)),
                        (x0, y0 + 1.0, (1.0 - fx) * fy),
                        (x0 + 1.0, y0 + 1.0, fx * fy),
                    ];
                    for (tx, ty, wt) in taps {
                        if wt != 0.0
                            && tx >= 0.0
                            && ty >= 0.0
                            && tx < width as f64
                            && ty < height as f64
                        {
                            dense[b * n + ty as usize * width + tx as usize] += wt * norm;
                        }
                    }
                }
            }
            for b in 0..bins {
                for (p, &v) in dense[b * n..(b + 1) * n].iter().enumerate() {
                    if v != 0.0 {
                        pixel.push(p as u32);
                        weight.push(v as f32);
                    }
                }
                starts.push(pixel.len());
            }
        }
        RadonTable {
            width,
            height,
            angles,
            bins,
            starts,
            pixel,
            weight,
        }
    }

    /// Number of nonzero weights (multiply-adds per window).
    pub fn entries(&self) -> usize {
        self.pixel.len()
    }
}

/// Windows of one size and their transposed pixels.
#[derive(Clone, Debug)]
struct SizeClass {
    table: RadonTable,
    /// Indices of the windows of this size.
    members: Vec<usize>,
    /// Blocks of `BLOCK` lanes: `x[block][pixel][lane]`.
    x: Vec<f32>,
    /// Bin means, `[block][group][lane]`.
    means: Vec<f32>,
}

/// Buffers and tables of the Radon family.
#[derive(Clone, Debug)]
pub struct RadonStage {
    classes: Vec<SizeClass>,
}

#[inline(always)]
fn apply_block<const V: usize>(table: &RadonTable, x: &[f32], means: &mut [f32]) {
    let groups = table.angles * table.bins;
    for g in 0..groups {
        let mut acc = [[0.0f32; 8]; V];
        for e in table.starts[g]..table.starts[g + 1] {
            let wt = table.weight[e];
            let base = table.pixel[e] as usize * BLOCK;
            let row = &x[base..base + 8 * V];
            for v in 0..V {
                for l in 0..8 {
                    acc[v][l] += wt * row[8 * v + l];
                }
            }
        }
        let dst = &mut means[g * BLOCK..g * BLOCK + 8 * V];
        for v in 0..V {
            dst[8 * v..8 * v + 8].copy_from_slice(&acc[v]);
        }
    }
}

impl RadonStage {
    /// Tables and buffers for the windows of `windows`.
    pub fn new(windows: &Windows, angles: usize, bins: usize) -> Self {
        let mut classes: Vec<SizeClass> = Vec::new();
        for (i, w) in windows.windows.iter().enumerate() {
            match classes
                .iter_mut()
                .find(|c| c.table.width == w.width() && c.table.height == w.height())
            {
                Some(c) => c.members.push(i),
                None => classes.push(SizeClass {
                    table: RadonTable::new(w.width(), w.height(), angles, bins),
                    members: vec![i],
                    x: Vec::new(),
                    means: Vec::new(),
                }),
            }
        }
        for c in &mut classes {
            let blocks = c.members.len().div_ceil(BLOCK);
            c.x = vec![0.0; blocks * c.table.width * c.table.height * BLOCK];
            c.means = vec![0.0; blocks * angles * bins * BLOCK];
        }
        RadonStage { classes }
    }

    /// Total multiply-adds per window summed over the size classes' tables.
    pub fn entries(&self) -> usize {
        self.classes.iter().map(|c| c.table.entries()).sum()
    }

    /// Computes the family from the padded (by 1) image `pad` into `out[w * stride + offset + j]`.
    #[inline(always)]
    pub fn run(
        &mut self,
        pad: &[f32],
        frame_width: usize,
        windows: &Windows,
        out: &mut [f32],
        stride: usize,
        offset: usize,
    ) {
        let pw = frame_width + 2;
        for c in &mut self.classes {
            let (ww, wh) = (c.table.width, c.table.height);
            let npix = ww * wh;
            let groups = c.table.angles * c.table.bins;
            for (bi, chunk) in c.members.chunks(BLOCK).enumerate() {
                let x = &mut c.x[bi * npix * BLOCK..(bi + 1) * npix * BLOCK];
                let mut origin = [0usize; BLOCK];
                for (l, &wi) in chunk.iter().enumerate() {
                    let w: &Window = &windows.windows[wi];
                    origin[l] = (w.y0 + 1) * pw + w.x0 + 1;
                }
                let lanes = chunk.len();
                for j in 0..wh {
                    for i in 0..ww {
                        let dst = &mut x[(j * ww + i) * BLOCK..(j * ww + i) * BLOCK + lanes];
                        let off = j * pw + i;
                        for (d, &o) in dst.iter_mut().zip(origin.iter()) {
                            *d = pad[o + off];
                        }
                    }
                }
                let means = &mut c.means[bi * groups * BLOCK..(bi + 1) * groups * BLOCK];
                match lanes.div_ceil(8) {
                    1 => apply_block::<1>(&c.table, x, means),
                    2 => apply_block::<2>(&c.table, x, means),
                    3 => apply_block::<3>(&c.table, x, means),
                    _ => apply_block::<4>(&c.table, x, means),
                }
                for (l, &wi) in chunk.iter().enumerate() {
                    for k in 0..c.table.angles {
                        let (mut m1, mut m2) = (f32::NEG_INFINITY, f32::NEG_INFINITY);
                        for b in 0..c.table.bins {
                            let v = means[(k * c.table.bins + b) * BLOCK + l];
                            if v > m1 {
                                m2 = m1;
                                m1 = v;
                            } else if v > m2 {
                                m2 = v;
                            }
                        }
                        out[wi * stride + offset + 2 * k] = m1;
                        out[wi * stride + offset + 2 * k + 1] = m2;
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn edges_match_the_spec() {
        assert_eq!(
            bin_edges(80, 15),
            vec![0, 5, 10, 16, 21, 26, 32, 37, 42, 48, 53, 58, 64, 69, 74, 80]
        );
    }

    #[test]
    fn angle_zero_is_plain_column_sums() {
        let t = RadonTable::new(80, 60, 15, 15);
        // Group (0, 0): columns 0..5, every row, weight 1/5.
        let g = t.starts[0]..t.starts[1];
        assert_eq!(g.len(), 5 * 60);
        for e in g {
            assert!((t.weight[e] - 0.2).abs() < 1e-7);
            assert!(t.pixel[e] as usize % 80 < 5);
        }
    }
}
