//! The one area-averaging resize: each output pixel is the coverage-weighted mean of the source
//! pixels under it (OpenCV `INTER_AREA` semantics when shrinking), for 8-bit gray and `f32` luma.

use super::GrayFrame;

/// Area-averaging resize by arbitrary factors. Keeps its weight tables and row buffer, so
/// repeated calls of one size allocate nothing (the drone's and the video's per-frame path).
#[derive(Debug, Default)]
pub struct AreaResize {
    key: (usize, usize, usize, usize),
    xs: Vec<Vec<(usize, f32)>>,
    ys: Vec<Vec<(usize, f32)>>,
    /// When every output column covers exactly two neighbouring source columns (halving, as
    /// 640 -> 320): the first column and both weights, for a loop without the nested tables.
    pairs: Vec<(usize, f32, f32)>,
    /// The two weights, when every pair is columns `2k, 2k + 1` with the same ones (halving).
    halving: Option<(f32, f32)>,
    row: Vec<f32>,
}

/// `v.round().clamp(0.0, 255.0) as u8`, bit for bit, without the call to `roundf` that `round`
/// compiles to (a quarter of the conversion's time): for `0 <= v < 2^23` the truncation is
/// exact and `v - trunc(v)` is the exact fraction, so comparing it with one half rounds half
/// away from zero.
#[inline(always)]
fn round_to_u8(v: f32) -> u8 {
    // Rounding commutes with the clamp to [0, 255]; branch-free so the row loop vectorises.
    let c = v.clamp(0.0, 255.0);
    let t = c as i32;
    (t + i32::from(c - t as f32 >= 0.5)) as u8
}

/// For each output index, the source indices under it and their coverage weights.
fn spans(src: usize, dst: usize) -> Vec<Vec<(usize, f32)>> {
    let scale = src as f64 / dst as f64;
    (0..dst)
        .map(|o| {
            let (a, b) = (o as f64 * scale, (o + 1) as f64 * scale);
            let mut v = Vec::new();
            let mut i = a.floor() as usize;
            while (i as f64) < b && i < src {
                let w = (b.min(i as f64 + 1.0) - a.max(i as f64)) / scale;
                if w > 1e-9 {
                    v.push((i, w as f32));
                }
                i += 1;
            }
            v
        })
        .collect()
}

impl AreaResize {
    /// Resizes the `sw` x `sh` image `src` (rows `stride` bytes apart) into `dst` (its size is the
    /// target size), rounding to 8 bits. A source too small for its size gives a black frame.
    pub fn resize(&mut self, src: &[u8], sw: usize, sh: usize, stride: usize, dst: &mut GrayFrame) {
        #[cfg(target_arch = "x86_64")]
        if crate::cpu::has_x86_64_v3() {
            // SAFETY: the CPU has every feature `resize_v3` enables, checked just above.
            unsafe { self.resize_v3(src, sw, sh, stride, dst) };
            return;
        }
        self.resize_body(src, sw, sh, stride, dst);
    }

    /// [`AreaResize::resize_body`] compiled for x86-64-v3 (the same values, bit for bit).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma,bmi1,bmi2,lzcnt,f16c,movbe")]
    unsafe fn resize_v3(
        &mut self,
        src: &[u8],
        sw: usize,
        sh: usize,
        stride: usize,
        dst: &mut GrayFrame,
    ) {
        self.resize_body(src, sw, sh, stride, dst);
    }

    /// The resize itself, inlined into each build of it.
    #[inline(always)]
    fn resize_body(
        &mut self,
        src: &[u8],
        sw: usize,
        sh: usize,
        stride: usize,
        dst: &mut GrayFrame,
    ) {
        let (dw, dh) = (dst.width, dst.height);
        if sw == 0 || sh == 0 || dw == 0 || dh == 0 || src.len() < (sh - 1) * stride + sw {
            dst.data.iter_mut().for_each(|p| *p = 0);
            return;
        }
        dst.data.resize(dw * dh, 0);
        self.rows(src, (sw, sh, stride), (dw, dh), |oy, row| {
            for (p, &v) in dst.data[oy * dw..(oy + 1) * dw].iter_mut().zip(row) {
                *p = round_to_u8(v);
            }
        });
    }

    /// Resizes the row-major `sw` x `sh` luma `src` to `dw` x `dh` into `out` (replaced),
    /// unrounded.
    pub fn resize_f32(
        &mut self,
        src: &[f32],
        (sw, sh): (usize, usize),
        (dw, dh): (usize, usize),
        out: &mut Vec<f32>,
    ) {
        out.clear();
        if sw == 0 || sh == 0 || dw == 0 || dh == 0 || src.len() < sw * sh {
            out.resize(dw * dh, 0.0);
            return;
        }
        out.reserve(dw * dh);
        let (fx, fy) = (sw / dw, sh / dh);
        if fx * dw == sw && fy * dh == sh && (fx, fy) != (2, 2) {
            // Whole blocks: summed in OpenCV's order (row by row, four at a time) and scaled
            // once, as its INTER_AREA does, so the f32 results are bit for bit the same (2 x 2
            // blocks already are, by the weights).
            let scale = 1.0f32 / (fx * fy) as f32;
            for oy in 0..dh {
                for ox in 0..dw {
                    let mut block = (oy * fy..(oy + 1) * fy)
                        .flat_map(|sy| &src[sy * sw + ox * fx..sy * sw + (ox + 1) * fx]);
                    let mut sum = 0.0f32;
                    let mut k = 0;
                    while k + 4 <= fx * fy {
                        let mut four = || block.next().copied().unwrap_or(0.0);
                        sum += four() + four() + four() + four();
                        k += 4;
                    }
                    for &v in block {
                        sum += v;
                    }
                    out.push(sum * scale);
                }
            }
            return;
        }
        self.rows(src, (sw, sh, sw), (dw, dh), |_, row| {
            out.extend_from_slice(row)
        });
    }

    /// Computes the output rows in order and hands each to `emit` (row index, values).
    #[inline(always)]
    fn rows<T: Copy + Into<f32>>(
        &mut self,
        src: &[T],
        (sw, sh, stride): (usize, usize, usize),
        (dw, dh): (usize, usize),
        mut emit: impl FnMut(usize, &[f32]),
    ) {
        if self.key != (sw, sh, dw, dh) {
            self.key = (sw, sh, dw, dh);
            self.xs = spans(sw, dw);
            self.ys = spans(sh, dh);
            let two = |x: &Vec<(usize, f32)>| x.len() == 2 && x[1].0 == x[0].0 + 1;
            self.pairs = if self.xs.iter().all(two) {
                self.xs.iter().map(|x| (x[0].0, x[0].1, x[1].1)).collect()
            } else {
                Vec::new()
            };
            let first = self.pairs.first().map(|p| (p.1, p.2));
            let same =
                |(k, p): (usize, &(usize, f32, f32))| p.0 == 2 * k && Some((p.1, p.2)) == first;
            self.halving = first.filter(|_| self.pairs.iter().enumerate().all(same));
        }
        self.row.resize(dw, 0.0);
        for (oy, ys) in self.ys.iter().enumerate() {
            self.row.iter_mut().for_each(|v| *v = 0.0);
            for &(sy, wy) in ys {
                let line = &src[sy * stride..sy * stride + sw];
                if self.pairs.is_empty() {
                    for (acc, xs) in self.row.iter_mut().zip(&self.xs) {
                        let s: f32 = xs
                            .iter()
                            .map(|&(sx, wx)| wx * Into::<f32>::into(line[sx]))
                            .sum();
                        *acc += wy * s;
                    }
                } else if let Some((w0, w1)) = self.halving {
                    // Columns 2k and 2k + 1 with the same weights everywhere: the pair loop's
                    // operations on contiguous pairs, which the compiler vectorises.
                    let (row, line) = (&mut self.row[..dw], &line[..2 * dw]);
                    for (acc, two) in row.iter_mut().zip(line.chunks_exact(2)) {
                        let s = w0 * Into::<f32>::into(two[0]) + w1 * Into::<f32>::into(two[1]);
                        *acc += wy * s;
                    }
                } else {
                    // The same operations in the same order as the sum above (no fused
                    // multiply-add), so the values are bit for bit the same.
                    for (acc, &(sx, w0, w1)) in self.row.iter_mut().zip(&self.pairs) {
                        let s =
                            w0 * Into::<f32>::into(line[sx]) + w1 * Into::<f32>::into(line[sx + 1]);
                        *acc += wy * s;
                    }
                }
            }
            emit(oy, &self.row);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn area_resize_hand_computed() {
        // 4x3 -> 2x2: factor 2 horizontally, 1.5 vertically.
        let src = [0u8, 10, 20, 30, 40, 50, 60, 70, 80, 90, 100, 110];
        let mut out = GrayFrame::new(2, 2);
        AreaResize::default().resize(&src, 4, 3, 4, &mut out);
        // Top-left: rows 0 (w 1) and 1 (w .5) over cols 0,1: (1*(0+10)/2 + .5*(40+50)/2)/1.5 = 18.33
        assert_eq!(out.data, vec![18, 38, 72, 92]);
        let luma: Vec<f32> = src.iter().map(|&v| f32::from(v)).collect();
        let mut f = Vec::new();
        AreaResize::default().resize_f32(&luma, (4, 3), (2, 2), &mut f);
        assert!((f[0] - 18.333_334).abs() < 1e-4, "{f:?}");
        let rounded: Vec<u8> = f.iter().map(|v| v.round() as u8).collect();
        assert_eq!(rounded, out.data);
    }

    /// `len` pseudo-random bytes from `seed` (a linear congruential generator's top bits).
    fn noise(len: usize, seed: u32) -> Vec<u8> {
        let mut x = seed;
        (0..len)
            .map(|_| {
                x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
                (x >> 24) as u8
            })
            .collect()
    }

    #[test]
    fn the_v3_build_gives_the_baseline_values_bit_for_bit() {
        if !crate::cpu::has_x86_64_v3() {
            eprintln!("skipped: this CPU is not x86-64-v3");
            return;
        }
        let src = noise(641 * 361, 11);
        // The drone's frame (the halving loop), odd sizes (the general and the pair loops).
        for (sw, sh, stride, dw, dh) in [
            (640, 360, 640, 320, 240),
            (641, 361, 641, 320, 240),
            (640, 360, 641, 213, 170),
            (320, 240, 320, 320, 240),
        ] {
            let (mut plain, mut wide) = (GrayFrame::new(dw, dh), GrayFrame::new(dw, dh));
            AreaResize::default().resize_body(&src, sw, sh, stride, &mut plain);
            #[cfg(target_arch = "x86_64")]
            // SAFETY: the CPU is x86-64-v3, checked above.
            unsafe {
                AreaResize::default().resize_v3(&src, sw, sh, stride, &mut wide)
            };
            assert!(
                plain.data == wide.data,
                "{sw} x {sh} -> {dw} x {dh} differs"
            );
        }
    }

    #[test]
    fn area_resize_identity() {
        let src: Vec<u8> = (0..=255).collect();
        let mut out = GrayFrame::new(16, 16);
        AreaResize::default().resize(&src, 16, 16, 16, &mut out);
        assert_eq!(out.data, src);
    }

    #[test]
    fn the_two_column_loop_gives_the_general_loops_values() {
        // 640 x 360 -> 320 x 240 takes the two-column loop; the same weights through the
        // general loop (a copy whose pair table is cleared after each table build) must agree.
        let src = noise(640 * 360, 7);
        let mut fast = AreaResize::default();
        let mut a = GrayFrame::new(320, 240);
        fast.resize(&src, 640, 360, 640, &mut a);
        assert!(fast.halving.is_some());
        let mut general = AreaResize {
            key: (640, 360, 320, 240),
            xs: spans(640, 320),
            ys: spans(360, 240),
            ..AreaResize::default()
        };
        let mut b = GrayFrame::new(320, 240);
        general.resize(&src, 640, 360, 640, &mut b);
        assert!(general.pairs.is_empty());
        assert_eq!(a, b);
    }

    #[test]
    fn round_to_u8_is_round_then_clamp_bit_for_bit() {
        let reference = |v: f32| v.round().clamp(0.0, 255.0) as u8;
        // Every f32 between -2 and 258 whose fraction is near a half or an integer, and a sweep.
        let mut cases = vec![
            -0.0f32, 0.0, 0.5, 254.5, 255.0, 255.49, 300.0, -3.0, 1e30, -1e30,
        ];
        for i in -2..258 {
            let h = i as f32 + 0.5;
            let n = i as f32;
            for v in [h, n] {
                cases.extend([
                    v,
                    f32::from_bits(v.to_bits() + 1),
                    f32::from_bits(v.to_bits().wrapping_sub(1)),
                ]);
            }
        }
        cases.extend((0..200_000).map(|k| -5.0 + k as f32 * 0.001_31));
        for v in cases {
            assert_eq!(round_to_u8(v), reference(v), "{v:e}");
        }
    }
}
