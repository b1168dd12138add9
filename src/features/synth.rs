//! Seeded synthetic forest-like frames (sky, ground, canopy, shaded trunks with bark, noise)
//! for benchmarks and tests that need realistic texture without data files.

use crate::image::GrayFrame;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Smooth noise in about `[-1, 1]`: a coarse random grid bilinearly upsampled to `w x h`.
fn smooth_noise(rng: &mut ChaCha8Rng, w: usize, h: usize, cells: usize) -> Vec<f32> {
    let n = cells + 1;
    let grid: Vec<f32> = (0..n * n).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let mut out = vec![0.0; w * h];
    for y in 0..h {
        let gy = y as f32 / h as f32 * cells as f32;
        let (y0, fy) = (gy as usize, gy.fract());
        for x in 0..w {
            let gx = x as f32 / w as f32 * cells as f32;
            let (x0, fx) = (gx as usize, gx.fract());
            let g = |i: usize, j: usize| grid[i.min(cells) * n + j.min(cells)];
            let top = g(y0, x0) * (1.0 - fx) + g(y0, x0 + 1) * fx;
            let bottom = g(y0 + 1, x0) * (1.0 - fx) + g(y0 + 1, x0 + 1) * fx;
            out[y * w + x] = top * (1.0 - fy) + bottom * fy;
        }
    }
    out
}

/// One `width x height` frame drawn from `rng`.
pub fn forest_frame(rng: &mut ChaCha8Rng, width: usize, height: usize) -> GrayFrame {
    let (w, h) = (width, height);
    let horizon = rng.gen_range(0.35..0.6) * h as f32;
    let sky = rng.gen_range(0.75..0.95f32);
    let ground = rng.gen_range(0.30..0.50f32);
    let clouds = smooth_noise(rng, w, h, 6);
    let leaves = smooth_noise(rng, w, h, 24);
    let canopy_edge = smooth_noise(rng, w, h, 8);
    let canopy_depth = rng.gen_range(0.1..0.3) * h as f32;
    let mut img = vec![0.0f32; w * h];
    for y in 0..h {
        let t = 1.0 / (1.0 + (-(y as f32 - horizon) / 12.0).exp());
        for x in 0..w {
            let i = y * w + x;
            let mut v =
                (1.0 - t) * (sky - 0.15 * y as f32 / h as f32) + t * ground + 0.06 * clouds[i];
            v += t * 0.05 * rng.gen_range(-1.0..1.0f32);
            if (y as f32) < canopy_depth + 15.0 * canopy_edge[i] && leaves[i] > 0.0 {
                v = 0.25 + 0.1 * leaves[i] + 0.05 * rng.gen_range(-1.0..1.0f32);
            }
            img[i] = v;
        }
    }
    let bark: Vec<f32> = (0..w).map(|_| rng.gen_range(-1.0..1.0)).collect();
    let mut depths: Vec<f32> = (0..rng.gen_range(6..16))
        .map(|_| rng.gen_range(0.0..0.4))
        .collect();
    depths.extend((0..rng.gen_range(2..7)).map(|_| rng.gen_range(0.5..1.0f32)));
    depths.sort_by(f32::total_cmp);
    for depth in depths {
        let half = (3.0 + depth * depth * rng.gen_range(25.0..45.0f32)) / 2.0;
        let x0 = rng.gen_range(-0.1..1.1) * w as f32;
        let tilt = rng.gen_range(-0.06..0.06f32);
        let bottom = horizon + 15.0 + depth * (h as f32 - horizon);
        let tone = 0.55 - 0.45 * depth + rng.gen_range(-0.03..0.03f32);
        for y in 0..h.min(bottom.max(0.0) as usize) {
            let centre = x0 + tilt * (y as f32 - h as f32 / 2.0);
            let lo = (centre - half).floor().max(0.0) as usize;
            let hi = ((centre + half).ceil().max(0.0) as usize).min(w);
            for x in lo..hi {
                let d = (x as f32 - centre) / half;
                if d.abs() < 1.0 {
                    let shade = 0.75 + 0.25 * (1.0 - d * d).max(0.0).sqrt();
                    img[y * w + x] = tone * shade + 0.05 * (0.3 + depth) * bark[x];
                }
            }
        }
    }
    // Slight blur (3 x 3 binomial) and sensor noise, then 8 bits.
    let mut data = vec![0u8; w * h];
    for y in 0..h {
        for x in 0..w {
            let mut s = 0.0;
            for (dy, ky) in [(-1isize, 1.0f32), (0, 2.0), (1, 1.0)] {
                for (dx, kx) in [(-1isize, 1.0f32), (0, 2.0), (1, 1.0)] {
                    let yy = (y as isize + dy).clamp(0, h as isize - 1) as usize;
                    let xx = (x as isize + dx).clamp(0, w as isize - 1) as usize;
                    s += ky * kx * img[yy * w + xx];
                }
            }
            let v = s / 16.0 + rng.gen_range(-0.025..0.025f32);
            data[y * w + x] = (v * 255.0).round().clamp(0.0, 255.0) as u8;
        }
    }
    GrayFrame {
        width,
        height,
        data,
    }
}

/// `n` frames of `width x height` from seed `seed` (the same seed always gives the same frames).
///
/// ```
/// let frames = sudav::features::synth::forest_frames(2, 320, 240, 7);
/// assert_eq!(frames.len(), 2);
/// assert_eq!(frames[0], sudav::features::synth::forest_frames(1, 320, 240, 7)[0]);
/// ```
pub fn forest_frames(n: usize, width: usize, height: usize, seed: u64) -> Vec<GrayFrame> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..n)
        .map(|_| forest_frame(&mut rng, width, height))
        .collect()
}
