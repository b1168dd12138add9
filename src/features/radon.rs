//! Radon projections of each window.
//!
//! The bin means of every angle are a linear function of the window's pixels, so they are one
//! precomputed sparse map (exact bilinear rotation, neighbours outside the window count as 0),
//! applied to all windows of one size at once with the windows as SIMD lanes. The map is split
//! into tiles of a few window rows so that the tile's transposed pixels stay in L1 cache.

use super::windows::{Window, Windows};

/// Lanes per block: windows processed together (4 AVX vectors).
const BLOCK: usize = 32;

/// Bytes of transposed pixels per tile (kept in L1 cache).
const TILE_BYTES: usize = 40 * 1024;

/// A run of entries of one `(angle, bin)` group inside one tile.
#[derive(Clone, Copy, Debug)]
struct Segment {
    group: u32,
    start: u32,
    end: u32,
}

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
    /// Window rows per tile.
    tile_rows: usize,
    /// Segment range of tile `t` is `tile_starts[t]..tile_starts[t + 1]`.
    tile_starts: Vec<usize>,
    /// Segments, tile by tile.
    segments: Vec<Segment>,
    /// Pixel index inside its tile (`row_in_tile * width + column`) of each entry.
    pixel: Vec<u32>,
    /// Weight of each entry.
    weight: Vec<f32>,
}

/// Bin edges `floor(b * len / bins)`, `bins + 1` of them.
pub fn bin_edges(len: usize, bins: usize) -> Vec<usize> {
    (0..=bins).map(|b| b * len / bins).collect()
}

/// The weights of one angle: `dense[bin * n + pixel]` for a `width x height` window.
fn angle_weights(width: usize, height: usize, theta_deg: f64, edges: &[usize], dense: &mut [f64]) {
    let n = width * height;
    let bins = edges.len() - 1;
    let mut colbin = vec![0usize; width];
    for b in 0..bins {
        colbin[edges[b]..edges[b + 1]].fill(b);
    }
    let (cx, cy) = ((width as f64 - 1.0) / 2.0, (height as f64 - 1.0) / 2.0);
    let (s, c) = theta_deg.to_radians().sin_cos();
    dense.fill(0.0);
    for y in 0..height {
        for (x, &b) in colbin.iter().enumerate() {
            let (dx, dy) = (x as f64 - cx, y as f64 - cy);
            let sx = cx + c * dx + s * dy;
            let sy = cy - s * dx + c * dy;
            let (x0, y0) = (sx.floor(), sy.floor());
            let (fx, fy) = (sx - x0, sy - y0);
            let norm = 1.0 / (edges[b + 1] - edges[b]) as f64;
            let taps = [
                (x0, y0, (1.0 - fx) * (1.0 - fy)),
                (x0 + 1.0, y0, fx * (1.0 - fy)),
                (x0, y0 + 1.0, (1.0 - fx) * fy),
                (x0 + 1.0, y0 + 1.0, fx * fy),
            ];
            for (tx, ty, wt) in taps {
                if wt != 0.0 && tx >= 0.0 && ty >= 0.0 && tx < width as f64 && ty < height as f64 {
                    dense[b * n + ty as usize * width + tx as usize] += wt * norm;
                }
            }
        }
    }
}

impl RadonTable {
    /// Builds the map for `width x height` windows, `angles` angles `k * 180 / angles` degrees and
    /// `bins` column bins.
    pub fn new(width: usize, height: usize, angles: usize, bins: usize) -> Self {
        let n = width * height;
        let edges = bin_edges(width, bins);
        let tile_rows = (TILE_BYTES / (width * BLOCK * 4)).clamp(1, height);
        let tiles = height.div_ceil(tile_rows);
        // (tile, group, pixel in tile, weight)
        let mut all: Vec<(u32, u32, u32, f32)> = Vec::new();
        let mut dense = vec![0.0f64; bins * n];
        for k in 0..angles {
            angle_weights(
                width,
                height,
                k as f64 * 180.0 / angles as f64,
                &edges,
                &mut dense,
            );
            for b in 0..bins {
                for (p, &v) in dense[b * n..(b + 1) * n].iter().enumerate() {
                    if v != 0.0 {
                        let tile = p / width / tile_rows;
                        let local = p - tile * tile_rows * width;
                        all.push((tile as u32, (k * bins + b) as u32, local as u32, v as f32));
                    }
                }
            }
        }
        all.sort_by_key(|&(t, g, p, _)| (t, g, p));
        let mut segments: Vec<Segment> = Vec::new();
        let mut seg_tile: Vec<u32> = Vec::new();
        let mut prev = None;
        for (e, &(t, g, _, _)) in all.iter().enumerate() {
            let e = e as u32;
            if prev == Some((t, g)) {
                if let Some(s) = segments.last_mut() {
                    s.end = e + 1;
                }
            } else {
                segments.push(Segment {
                    group: g,
                    start: e,
                    end: e + 1,
                });
                seg_tile.push(t);
                prev = Some((t, g));
            }
        }
        let tile_starts = (0..=tiles as u32)
            .map(|t| seg_tile.partition_point(|&st| st < t))
            .collect();
        RadonTable {
            width,
            height,
            angles,
            bins,
            tile_rows,
            tile_starts,
            segments,
            pixel: all.iter().map(|a| a.2).collect(),
            weight: all.iter().map(|a| a.3).collect(),
        }
    }

    /// Number of nonzero weights (multiply-adds per window).
    pub fn entries(&self) -> usize {
        self.pixel.len()
    }

    /// Bin means of one angle for one window given as `height` rows of `width` values, by the
    /// table, in plain scalar code (for tests).
    pub fn apply_scalar(&self, window: &[f32], angle: usize) -> Vec<f64> {
        let mut means = vec![0.0f64; self.bins];
        for (t, pair) in self.tile_starts.windows(2).enumerate() {
            for s in &self.segments[pair[0]..pair[1]] {
                let g = s.group as usize;
                if g / self.bins != angle {
                    continue;
                }
                for e in s.start as usize..s.end as usize {
                    let p = t * self.tile_rows * self.width + self.pixel[e] as usize;
                    means[g % self.bins] += self.weight[e] as f64 * window[p] as f64;
                }
            }
        }
        means
    }
}

/// Windows of one size and their buffers.
#[derive(Clone, Debug)]
struct SizeClass {
    /// Shared between clones of a workspace (it is read-only and costly to build).
    table: std::sync::Arc<RadonTable>,
    /// Indices of the windows of this size.
    members: Vec<usize>,
    /// Transposed pixels of one tile: `x[pixel_in_tile][lane]`.
    x: Vec<f32>,
    /// Bin means of one block, `[group][lane]`.
    means: Vec<f32>,
}

/// Buffers and tables of the Radon family.
#[derive(Clone, Debug)]
pub struct RadonStage {
    classes: Vec<SizeClass>,
}

/// Applies one tile's segments to the tile's transposed pixels, accumulating into `means`.
#[inline(always)]
fn apply_tile<const V: usize, const FMA: bool>(
    table: &RadonTable,
    segs: &[Segment],
    x: &[f32],
    means: &mut [f32],
) {
    for s in segs {
        let dst = &mut means[s.group as usize * BLOCK..s.group as usize * BLOCK + 8 * V];
        // A fresh partial sum per segment, added to the running total at the end: short f32
        // sums keep the rounding error small.
        let mut acc = [[0.0f32; 8]; V];
        let (pix, wts) = (
            &table.pixel[s.start as usize..s.end as usize],
            &table.weight[s.start as usize..s.end as usize],
        );
        for (&p, &wt) in pix.iter().zip(wts) {
            let base = p as usize * BLOCK;
            let row = &x[base..base + 8 * V];
            for v in 0..V {
                for l in 0..8 {
                    acc[v][l] = if FMA {
                        wt.mul_add(row[8 * v + l], acc[v][l])
                    } else {
                        acc[v][l] + wt * row[8 * v + l]
                    };
                }
            }
        }
        for v in 0..V {
            for (d, a) in dst[8 * v..8 * v + 8].iter_mut().zip(&acc[v]) {
                *d += *a;
            }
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
                    table: std::sync::Arc::new(RadonTable::new(
                        w.width(),
                        w.height(),
                        angles,
                        bins,
                    )),
                    members: vec![i],
                    x: Vec::new(),
                    means: Vec::new(),
                }),
            }
        }
        for c in &mut classes {
            c.x = vec![0.0; c.table.tile_rows * c.table.width * BLOCK];
            c.means = vec![0.0; angles * bins * BLOCK];
        }
        RadonStage { classes }
    }

    /// Total multiply-adds per window summed over the size classes' tables.
    pub fn entries(&self) -> usize {
        self.classes.iter().map(|c| c.table.entries()).sum()
    }

    /// Computes the family from the padded (by 1) image `pad` into `out[w * stride + offset + j]`;
    /// `FMA` only where the CPU has fused multiply-add (else `mul_add` is a slow library call).
    #[inline(always)]
    pub fn run<const FMA: bool>(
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
            let (ww, wh, tr) = (c.table.width, c.table.height, c.table.tile_rows);
            for chunk in c.members.chunks(BLOCK) {
                let mut origin = [0usize; BLOCK];
                for (l, &wi) in chunk.iter().enumerate() {
                    let w: &Window = &windows.windows[wi];
                    origin[l] = (w.y0 + 1) * pw + w.x0 + 1;
                }
                let lanes = chunk.len();
                let origin = &origin[..lanes];
                c.means.fill(0.0);
                for (t, pair) in c.table.tile_starts.windows(2).enumerate() {
                    let rows = (t * tr)..((t + 1) * tr).min(wh);
                    for (jt, j) in rows.enumerate() {
                        let xrow = &mut c.x[jt * ww * BLOCK..(jt + 1) * ww * BLOCK];
                        for (l, &o) in origin.iter().enumerate() {
                            let src = &pad[o + j * pw..o + j * pw + ww];
                            for (xr, &v) in xrow.chunks_exact_mut(BLOCK).zip(src) {
                                xr[l & (BLOCK - 1)] = v;
                            }
                        }
                    }
                    let segs = &c.table.segments[pair[0]..pair[1]];
                    match lanes.div_ceil(8) {
                        1 => apply_tile::<1, FMA>(&c.table, segs, &c.x, &mut c.means),
                        2 => apply_tile::<2, FMA>(&c.table, segs, &c.x, &mut c.means),
                        3 => apply_tile::<3, FMA>(&c.table, segs, &c.x, &mut c.means),
                        _ => apply_tile::<4, FMA>(&c.table, segs, &c.x, &mut c.means),
                    }
                }
                for (l, &wi) in chunk.iter().enumerate() {
                    for k in 0..c.table.angles {
                        let (mut m1, mut m2) = (f32::NEG_INFINITY, f32::NEG_INFINITY);
                        for b in 0..c.table.bins {
                            let v = c.means[(k * c.table.bins + b) * BLOCK + l];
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
    fn angle_zero_is_plain_column_means() {
        let t = RadonTable::new(80, 60, 15, 15);
        let window: Vec<f32> = (0..4800).map(|p| (p % 80) as f32).collect();
        let means = t.apply_scalar(&window, 0);
        // Bin 0 holds columns 0..5: mean of column sums = 60 * mean(0..5) = 120.
        assert!((means[0] - 120.0).abs() < 1e-3, "{}", means[0]);
        // Bin 14 holds columns 74..80: 60 * 76.5.
        assert!((means[14] - 60.0 * 76.5).abs() < 1e-2, "{}", means[14]);
    }

    #[test]
    fn every_entry_is_in_one_tile_segment() {
        let t = RadonTable::new(80, 60, 15, 15);
        let covered: usize = t.segments.iter().map(|s| (s.end - s.start) as usize).sum();
        assert_eq!(covered, t.entries());
        assert_eq!(*t.tile_starts.last().unwrap(), t.segments.len());
        for pair in t.tile_starts.windows(2) {
            assert!(pair[0] <= pair[1]);
        }
    }

    #[test]
    fn angle_ninety_of_a_square_sums_rows() {
        // Rotating a square window by 90 degrees turns rows into columns.
        let t = RadonTable::new(30, 30, 2, 2);
        let window: Vec<f32> = (0..900)
            .map(|p| if p / 30 < 15 { 1.0 } else { 0.0 })
            .collect();
        let means = t.apply_scalar(&window, 1);
        let total: f64 = means.iter().map(|m| m * 15.0).sum();
        assert!((total - 450.0).abs() < 1e-3, "{total}");
        assert!(
            means[0].min(means[1]) < 1e-3 && means[0].max(means[1]) > 29.9,
            "{means:?}"
        );
    }
}
