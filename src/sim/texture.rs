//! Procedural textures for the renderer: tileable value noise and box-filtered mip pyramids.
//! Built once per forest look; nothing here runs per frame.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// A `w x h` tileable value-noise field in about `[-1, 1]`: the sum of octaves, each a lattice
/// of `(cells_u, cells_v)` random values (dividing `w` and `h`) with smooth interpolation.
pub fn tileable_noise(
    rng: &mut ChaCha8Rng,
    w: usize,
    h: usize,
    octaves: &[(usize, usize, f32)],
) -> Vec<f32> {
    let mut out = vec![0.0f32; w * h];
    for &(cu, cv, amp) in octaves {
        let cu = cu.clamp(1, w);
        let cv = cv.clamp(1, h);
        let lattice: Vec<f32> = (0..cu * cv).map(|_| rng.gen_range(-1.0f32..1.0)).collect();
        for y in 0..h {
            let fy = y as f32 * cv as f32 / h as f32;
            let y0 = fy.floor() as usize % cv;
            let y1 = (y0 + 1) % cv;
            let sy = smooth(fy - fy.floor());
            for x in 0..w {
                let fx = x as f32 * cu as f32 / w as f32;
                let x0 = fx.floor() as usize % cu;
                let x1 = (x0 + 1) % cu;
                let sx = smooth(fx - fx.floor());
                let a = lattice[y0 * cu + x0] * (1.0 - sx) + lattice[y0 * cu + x1] * sx;
                let b = lattice[y1 * cu + x0] * (1.0 - sx) + lattice[y1 * cu + x1] * sx;
                out[y * w + x] += amp * (a * (1.0 - sy) + b * sy);
            }
        }
    }
    out
}

fn smooth(t: f32) -> f32 {
    t * t * (3.0 - 2.0 * t)
}

/// A seeded generator for one texture of a look (`salt` separates the textures).
pub fn texture_rng(seed: u64, salt: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed ^ salt.wrapping_mul(0x9e37_79b9_7f4a_7c15))
}

/// Size every mip level is padded to, so that indices masked with `0xffff` need no bounds check.
pub const PADDED: usize = 65536;

/// A square power-of-two texture (at most 256 x 256) with its box-filtered mip levels, 8-bit.
#[derive(Clone, Debug)]
pub struct Mip {
    /// Level 0 side `n`, level `l` side `n >> l`.
    pub levels: Vec<Vec<u8>>,
    /// The levels, each padded with zeros to [`PADDED`] texels.
    pub padded: Vec<Box<[u8; PADDED]>>,
    /// Side of level 0.
    pub n: usize,
}

impl Mip {
    /// Builds the pyramid from a square `n x n` level 0 (`n` a power of two).
    pub fn new(base: Vec<u8>, n: usize) -> Mip {
        let mut levels = vec![base];
        let mut side = n;
        while side > 1 {
            let prev = &levels[levels.len() - 1];
            let half = side / 2;
            let mut next = vec![0u8; half * half];
            for y in 0..half {
                for x in 0..half {
                    let s = prev[2 * y * side + 2 * x] as u32
                        + prev[2 * y * side + 2 * x + 1] as u32
                        + prev[(2 * y + 1) * side + 2 * x] as u32
                        + prev[(2 * y + 1) * side + 2 * x + 1] as u32;
                    next[y * half + x] = ((s + 2) / 4) as u8;
                }
            }
            levels.push(next);
            side = half;
        }
        let padded = levels
            .iter()
            .map(|l| {
                let mut p = Box::new([0u8; PADDED]);
                let k = l.len().min(PADDED);
                p[..k].copy_from_slice(&l[..k]);
                p
            })
            .collect();
        Mip { levels, padded, n }
    }

    /// The deepest level index.
    pub fn max_level(&self) -> usize {
        self.levels.len() - 1
    }
}

/// Maps noise in about `[-1, 1]` to gray levels `level * (1 + contrast * noise)`, clamped.
pub fn to_gray(noise: &[f32], level: f32, contrast: f32) -> Vec<u8> {
    noise
        .iter()
        .map(|&v| (level * (1.0 + contrast * v)).round().clamp(0.0, 255.0) as u8)
        .collect()
}
