//! The camera renderer: one ray per column (two with anti-aliasing) through the forest's grid,
//! textured and shaded trunks, a textured ground plane and a sky gradient, with distance fog.
//!
//! All tables (textures, per-row ground depth and fog, per-column ray directions) are built in
//! [`Renderer::new`]; [`Renderer::render`] allocates nothing.

use super::fan::{cast_fan, Fan};
use super::forest::{Appearance, Forest, RayHit};
use super::lens::{Lens, LensRemap};
use super::settings::CameraSettings;
use super::texture::{texture_rng, tileable_noise, to_gray, Mip, PADDED};
use crate::flight::SimPose;
use crate::geometry::{heading_axes, Point2, Vector2};
use crate::image::GrayFrame;
use crate::{Error, Result};

/// Bark texture columns around a trunk (a power of two).
const BARK_U: usize = 128;
/// Bark texture rows along the trunk (a power of two).
const BARK_V: usize = 256;
/// Bark texel height, metres.
const BARK_TEXEL_M: f64 = 0.025;
/// Fine ground texture side (a power of two) and texel size, metres.
const FINE_N: usize = 256;
const FINE_TEXEL_M: f64 = 0.03;
/// Coarse ground texture side (a power of two) and texel size, metres.
const COARSE_N: usize = 128;
const COARSE_TEXEL_M: f64 = 0.5;
/// Nearest depth used for shading (the camera inside a trunk after a collision).
const MIN_DEPTH_M: f64 = 0.05;

/// One ray's trunk span, ready to draw.
#[derive(Clone, Copy, Debug, Default)]
struct Span {
    /// Rows `0..rows` show the trunk (0 = no trunk).
    rows: usize,
    /// Trunk index, or `usize::MAX`.
    trunk: usize,
    /// Offset of the bark column in the texture.
    ubase: usize,
    /// Bark row of row 0, 16.16 fixed point.
    v0: u32,
    /// Bark rows per image row, 16.16 fixed point (wrapping).
    dv: u32,
    /// Gain on the texel, 8.8 fixed point.
    a: u32,
    /// Fog term, 8.8 fixed point.
    b: u32,
    /// Depth of the hit, metres (infinite when nothing was hit).
    depth: f32,
}

/// Per-row ground parameters (rows below the horizon).
#[derive(Clone, Copy, Debug)]
struct GroundRow {
    depth: f64,
    fine_level: usize,
    coarse_level: usize,
    a: u32,
    b: u32,
}

/// A reusable renderer for one camera and one forest look.
#[derive(Clone, Debug)]
pub struct Renderer {
    width: usize,
    height: usize,
    focal: f64,
    cy: f64,
    altitude: f64,
    max_range: f64,
    fog_half: f64,
    fog_level: f32,
    light: Vector2<f64>,
    ambient: f32,
    diffuse: f32,
    antialias: bool,
    /// Horizontal tangent of each sub-ray, and its cosine factor `1 / sqrt(1 + t^2)`.
    ray_tan: Vec<f64>,
    ray_cos: Vec<f64>,
    /// Each sub-ray's length, `max_range / cos`.
    ray_max_t: Vec<f64>,
    /// Workspace: each sub-ray's world direction this frame, and its nearest trunk hit.
    ray_dir: Vec<Vector2<f64>>,
    hits: Vec<Option<RayHit>>,
    /// First ground row.
    horizon_row: usize,
    sky: Vec<u8>,
    ground: Vec<GroundRow>,
    bark: Box<[u8; BARK_U * BARK_V]>,
    fine: Mip,
    coarse: Mip,
    spans: Vec<Span>,
    coverage: Vec<f32>,
    depth: Vec<f32>,
    trunk: Vec<usize>,
    /// A calibrated lens: the pinhole view is rendered into its scratch frame, then remapped.
    lens: Option<Box<LensStage>>,
}

/// The remap of a calibrated lens and the pinhole view it reads.
#[derive(Clone, Debug)]
struct LensStage {
    remap: LensRemap,
    scratch: GrayFrame,
}

impl Renderer {
    /// A renderer for `camera` at `altitude_m` above the ground, drawing a forest of look `look`.
    pub fn new(camera: &CameraSettings, altitude_m: f64, look: &Appearance) -> Result<Renderer> {
        if let Some(cal) = camera.lens.calibration(camera.width, camera.height) {
            let remap = LensRemap::new(&cal)?;
            let (sw, sh) = remap.source;
            let pinhole = CameraSettings {
                width: sw,
                height: sh,
                hfov_deg: remap.source_hfov_deg(),
                lens: Lens::Pinhole,
                ..camera.clone()
            };
            let mut r = Renderer::new(&pinhole, altitude_m, look)?;
            r.lens = Some(Box::new(LensStage {
                remap,
                scratch: GrayFrame::new(sw, sh),
            }));
            return Ok(r);
        }
        let (w, h) = (camera.width, camera.height);
        if w == 0 || h == 0 || !(camera.hfov_deg > 0.0 && camera.hfov_deg < 180.0) {
            return Err(Error::invalid(
                "camera",
                format!("{w} x {h}, {} deg", camera.hfov_deg),
            ));
        }
        if !(altitude_m.is_finite() && altitude_m > 0.0) {
            return Err(Error::invalid(
                "vehicle.altitude_m",
                format!("{altitude_m}"),
            ));
        }
        let focal = (w as f64 / 2.0) / (camera.hfov_deg.to_radians() / 2.0).tan();
        let cx = w as f64 / 2.0;
        let cy = h as f64 / 2.0;
        let subs: &[f64] = if camera.antialias {
            &[0.25, 0.75]
        } else {
            &[0.5]
        };
        let mut ray_tan = Vec::with_capacity(w * subs.len());
        for c in 0..w {
            for s in subs {
                ray_tan.push((c as f64 + s - cx) / focal);
            }
        }
        let ray_cos: Vec<f64> = ray_tan.iter().map(|t| 1.0 / (1.0 + t * t).sqrt()).collect();
        let fog_half = camera.fog_half_m * look.fog_scale as f64;
        let max_range = camera.max_range_m;
        let fog_level = look.fog_level;

        // Sky: a gradient from the top to the fog level at the horizon.
        let horizon_row = (0..h).find(|&r| r as f64 + 0.5 > cy).unwrap_or(h);
        let sky = (0..horizon_row)
            .map(|r| {
                let s = (r as f32 + 0.5) / (cy as f32).max(1.0);
                let s = s.clamp(0.0, 1.0).powf(1.6);
                (look.sky_top * (1.0 - s) + fog_level * s)
                    .round()
                    .clamp(0.0, 255.0) as u8
            })
            .collect();

        // Textures.
        let mut rng = texture_rng(look.texture_seed, 1);
        let bark_noise = tileable_noise(
            &mut rng,
            BARK_V,
            BARK_U,
            &[
                (4, 16, 0.55),
                (8, 32, 0.35),
                (16, 64, 0.25),
                (64, 128, 0.15),
            ],
        );
        // tileable_noise is row-major (u rows of v texels): bark[u * BARK_V + v].
        let mut bark = to_gray(&bark_noise, look.bark_level, look.bark_contrast);
        // Dark cracks: where the streak noise dips, darken.
        for (px, &n) in bark.iter_mut().zip(&bark_noise) {
            if n < -0.45 {
                *px = (*px as f32 * 0.55) as u8;
            }
        }
        let mut rng = texture_rng(look.texture_seed, 2);
        let fine_noise = tileable_noise(
            &mut rng,
            FINE_N,
            FINE_N,
            &[
                (16, 16, 0.35),
                (32, 32, 0.3),
                (64, 64, 0.3),
                (128, 128, 0.3),
                (256, 256, 0.2),
            ],
        );
        let fine = Mip::new(
            to_gray(&fine_noise, look.ground_level, look.ground_contrast),
            FINE_N,
        );
        let mut rng = texture_rng(look.texture_seed, 3);
        let coarse_noise = tileable_noise(
            &mut rng,
            COARSE_N,
            COARSE_N,
            &[(4, 4, 0.5), (8, 8, 0.35), (32, 32, 0.2)],
        );
        // Coarse: a multiplier around 1.0, stored as 64 = 1.0, capped so that no product of a
        // fine and a coarse texel exceeds 255 * 64 (the ground loop then needs no clamping).
        let fine_max = fine.levels[0].iter().copied().max().unwrap_or(255).max(1) as u32;
        let cap = (255 * 64 / fine_max).min(255) as u8;
        let coarse_gray: Vec<u8> = to_gray(&coarse_noise, 64.0, 0.45)
            .into_iter()
            .map(|v| v.min(cap))
            .collect();
        let coarse = Mip::new(coarse_gray, COARSE_N);

        let fog_at = |z: f64| fog_factor(z, fog_half, max_range);
        let ground = (horizon_row..h)
            .map(|r| {
                let below = r as f64 + 0.5 - cy;
                let depth = focal * altitude_m / below;
                let lateral = depth / focal;
                let along = depth * depth / (focal * altitude_m);
                let footprint = (lateral * along).sqrt();
                let level = |texel: f64, max: usize| {
                    let l = (footprint / texel).max(1.0).log2().floor();
                    (l.max(0.0) as usize).min(max)
                };
                let fog = fog_at(depth);
                GroundRow {
                    depth,
                    fine_level: level(FINE_TEXEL_M, fine.max_level()),
                    coarse_level: level(COARSE_TEXEL_M, coarse.max_level()),
                    a: ((1.0 - fog) * 256.0).floor() as u32,
                    b: (fog * fog_level as f64 * 16384.0).floor() as u32,
                }
            })
            .collect();
        let (ls, lc) = look.light_azimuth_rad.sin_cos();
        let n = ray_tan.len();
        Ok(Renderer {
            width: w,
            height: h,
            focal,
            cy,
            altitude: altitude_m,
            max_range,
            fog_half,
            fog_level,
            light: Vector2::new(lc, ls),
            ambient: look.ambient,
            diffuse: look.diffuse,
            antialias: camera.antialias,
            ray_max_t: ray_cos.iter().map(|cs| max_range / cs).collect(),
            ray_dir: vec![Vector2::zeros(); n],
            hits: vec![None; n],
            ray_tan,
            ray_cos,
            horizon_row,
            sky,
            ground,
            bark: bark_array(&bark),
            fine,
            coarse,
            spans: vec![Span::default(); n],
            coverage: vec![0.0; w],
            depth: vec![f32::INFINITY; w],
            trunk: vec![usize::MAX; w],
            lens: None,
        })
    }

    /// The focal length in pixels of the pinhole view, `(width / 2) / tan(hfov / 2)`.
    pub fn focal_px(&self) -> f64 {
        self.focal
    }

    /// Renders the view from `pose` in `forest` into `out` (resized if it is not the camera's size).
    pub fn render(&mut self, forest: &Forest, pose: &SimPose, out: &mut GrayFrame) {
        match self.lens.take() {
            Some(mut stage) => {
                self.render_pinhole(forest, pose, &mut stage.scratch);
                stage.remap.apply(&stage.scratch, out);
                self.lens = Some(stage);
            }
            None => self.render_pinhole(forest, pose, out),
        }
    }

    /// Renders the pinhole view (the whole frame for a pinhole lens) into `out`.
    fn render_pinhole(&mut self, forest: &Forest, pose: &SimPose, out: &mut GrayFrame) {
        #[cfg(target_arch = "x86_64")]
        if crate::cpu::has_x86_64_v3() {
            // SAFETY: the CPU has every feature `render_pinhole_v3` enables, checked just above.
            unsafe { self.render_pinhole_v3(forest, pose, out) };
            return;
        }
        self.render_pinhole_body(forest, pose, out);
    }

    /// [`Renderer::render_pinhole_body`] compiled for x86-64-v3 (the same frame, bit for bit).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma,bmi1,bmi2,lzcnt,f16c,movbe")]
    unsafe fn render_pinhole_v3(&mut self, forest: &Forest, pose: &SimPose, out: &mut GrayFrame) {
        self.render_pinhole_body(forest, pose, out);
    }

    /// The pinhole render itself, inlined into each build of it.
    #[inline(always)]
    fn render_pinhole_body(&mut self, forest: &Forest, pose: &SimPose, out: &mut GrayFrame) {
        let (w, h) = (self.width, self.height);
        if out.width != w || out.height != h || out.data.len() != w * h {
            *out = GrayFrame::new(w, h);
        }
        let (fwd, right) = heading_axes(pose.heading_rad);
        self.cast(forest, pose, fwd, right);
        self.draw_background(pose, fwd, right, &mut out.data);
        self.draw_trunks(&mut out.data);
    }

    /// Fraction of each column of the pinhole view covered by a trunk in the last frame (0, 0.5
    /// or 1 with anti-aliasing).
    pub fn coverage(&self) -> &[f32] {
        &self.coverage
    }

    /// Depth (distance along the camera axis) of the nearest trunk hit in each column of the last
    /// frame, metres; infinite where no trunk was hit.
    pub fn column_depth(&self) -> &[f32] {
        &self.depth
    }

    /// Index of the nearest trunk hit in each column of the last frame (`usize::MAX`: none).
    pub fn column_trunk(&self) -> &[usize] {
        &self.trunk
    }

    #[inline(always)]
    fn cast(&mut self, forest: &Forest, pose: &SimPose, fwd: Vector2<f64>, right: Vector2<f64>) {
        let origin = Point2::new(pose.x_m, pose.y_m);
        let inv_focal = 1.0 / self.focal;
        for ((d, &t), &cs) in self
            .ray_dir
            .iter_mut()
            .zip(&self.ray_tan)
            .zip(&self.ray_cos)
        {
            *d = (fwd + right * t) * cs;
        }
        let fan = Fan {
            origin,
            fwd,
            right,
            tans: &self.ray_tan,
            dirs: &self.ray_dir,
            max_t: &self.ray_max_t,
        };
        cast_fan(forest, &fan, &mut self.hits);
        for k in 0..self.ray_tan.len() {
            let (dir, cs) = (self.ray_dir[k], self.ray_cos[k]);
            let mut span = Span {
                trunk: usize::MAX,
                depth: f32::INFINITY,
                ..Span::default()
            };
            if let Some(hit) = self.hits[k] {
                let tr = &forest.trunks[hit.trunk];
                let depth = (hit.t * cs).max(MIN_DEPTH_M);
                if depth < self.max_range {
                    let surface = origin + dir * hit.t;
                    // The outward unit normal of the trunk where the ray meets it.
                    let normal = (surface - tr.centre()) / tr.r;
                    let angle = normal.y.atan2(normal.x);
                    let u =
                        (angle / std::f64::consts::TAU * BARK_U as f64).rem_euclid(BARK_U as f64);
                    let u = (u as usize + tr.phase as usize) % BARK_U;
                    let lambert = normal.dot(&self.light).max(0.0) as f32;
                    let facing = (-normal.dot(&dir)).clamp(0.0, 1.0) as f32;
                    let shade =
                        (self.ambient + self.diffuse * lambert) * (0.7 + 0.3 * facing) * tr.tone;
                    let fog = fog_factor(depth, self.fog_half, self.max_range) as f32;
                    let base_row = self.cy + self.focal * self.altitude / depth;
                    let rows = (base_row - 0.5).ceil().clamp(0.0, self.height as f64) as usize;
                    let rows_per_m = depth * inv_focal / BARK_TEXEL_M;
                    // Height above ground of row 0's centre, in bark rows.
                    let v0 = (self.altitude + (self.cy - 0.5) * depth * inv_focal) / BARK_TEXEL_M;
                    let v0 = v0.rem_euclid(BARK_V as f64);
                    span = Span {
                        rows,
                        trunk: hit.trunk,
                        ubase: u * BARK_V,
                        v0: (v0 * 65536.0) as u32,
                        dv: ((-rows_per_m * 65536.0) as i64) as u32,
                        a: (shade * (1.0 - fog) * 256.0).round() as u32,
                        b: (fog * self.fog_level * 256.0).round() as u32,
                        depth: depth as f32,
                    };
                }
            }
            self.spans[k] = span;
        }
        let subs = if self.antialias { 2 } else { 1 };
        for c in 0..self.width {
            let group = &self.spans[c * subs..(c + 1) * subs];
            let hits = group.iter().filter(|s| s.rows > 0).count();
            self.coverage[c] = hits as f32 / subs as f32;
            let nearest = group.iter().min_by(|a, b| a.depth.total_cmp(&b.depth));
            self.depth[c] = nearest.map_or(f32::INFINITY, |s| s.depth);
            self.trunk[c] = nearest.map_or(usize::MAX, |s| s.trunk);
        }
    }

    #[inline(always)]
    fn draw_background(
        &self,
        pose: &SimPose,
        fwd: Vector2<f64>,
        right: Vector2<f64>,
        data: &mut [u8],
    ) {
        let w = self.width;
        for (r, &v) in self.sky.iter().enumerate() {
            data[r * w..(r + 1) * w].fill(v);
        }
        let cx = w as f64 / 2.0;
        let t0 = (0.5 - cx) / self.focal;
        let position = Point2::new(pose.x_m, pose.y_m);
        for (i, row) in self.ground.iter().enumerate() {
            let r = self.horizon_row + i;
            let z = row.depth;
            // World point under column 0's centre, and the step per column.
            let p0 = position + (fwd + right * t0) * z;
            let step = right * z / self.focal;
            let (px, py, sx, sy) = (p0.x, p0.y, step.x, step.y);
            let (fl, fn_, ftex) = level(&self.fine, row.fine_level);
            let (cl, cn, ctex) = level(&self.coarse, row.coarse_level);
            let fscale = 1.0 / (FINE_TEXEL_M * (1u32 << fl) as f64);
            let cscale = 1.0 / (COARSE_TEXEL_M * (1u32 << cl) as f64);
            let (mut fu, mut fv) = (fixed_wrap(px * fscale, fn_), fixed_wrap(py * fscale, fn_));
            let (dfu, dfv) = (fixed_step(sx * fscale), fixed_step(sy * fscale));
            let (mut cu, mut cv) = (fixed_wrap(px * cscale, cn), fixed_wrap(py * cscale, cn));
            let (dcu, dcv) = (fixed_step(sx * cscale), fixed_step(sy * cscale));
            let fmask = (fn_ - 1) as u32;
            let cmask = (cn - 1) as u32;
            let fshift = fn_.trailing_zeros();
            let cshift = cn.trailing_zeros();
            let (a, b) = (row.a, row.b);
            let out = &mut data[r * w..(r + 1) * w];
            for px in out.iter_mut() {
                // Masked to the padded level size: no bounds checks, and no clamping (see new()).
                let fi =
                    (((((fv >> 16) & fmask) << fshift) | ((fu >> 16) & fmask)) & 0xffff) as usize;
                let ci =
                    (((((cv >> 16) & cmask) << cshift) | ((cu >> 16) & cmask)) & 0xffff) as usize;
                let g = ftex[fi] as u32 * ctex[ci] as u32;
                *px = ((g * a + b) >> 14) as u8;
                fu = fu.wrapping_add(dfu);
                fv = fv.wrapping_add(dfv);
                cu = cu.wrapping_add(dcu);
                cv = cv.wrapping_add(dcv);
            }
        }
    }

    #[inline(always)]
    fn draw_trunks(&self, data: &mut [u8]) {
        let w = self.width;
        if self.antialias {
            for c in 0..w {
                let (sa, sb) = (&self.spans[2 * c], &self.spans[2 * c + 1]);
                if sa.rows == 0 && sb.rows == 0 {
                    continue;
                }
                if sa.trunk == sb.trunk {
                    draw_span(&self.bark, sa, data, c, w);
                } else {
                    let (mut va, mut vb) = (sa.v0, sb.v0);
                    for r in 0..sa.rows.max(sb.rows) {
                        let i = r * w + c;
                        let bg = data[i] as u32;
                        let pa = if r < sa.rows {
                            texel(&self.bark, sa, va)
                        } else {
                            bg
                        };
                        let pb = if r < sb.rows {
                            texel(&self.bark, sb, vb)
                        } else {
                            bg
                        };
                        data[i] = ((pa + pb + 1) >> 1) as u8;
                        va = va.wrapping_add(sa.dv);
                        vb = vb.wrapping_add(sb.dv);
                    }
                }
            }
        } else {
            for c in 0..w {
                let s = &self.spans[c];
                if s.rows > 0 {
                    draw_span(&self.bark, s, data, c, w);
                }
            }
        }
    }
}

/// The bark texture as a fixed-size array (indices masked to it need no bounds checks).
fn bark_array(bark: &[u8]) -> Box<[u8; BARK_U * BARK_V]> {
    let mut out = Box::new([0u8; BARK_U * BARK_V]);
    let n = out.len().min(bark.len());
    out[..n].copy_from_slice(&bark[..n]);
    out
}

/// The shaded, fogged bark value of span `s` at bark row `v` (16.16).
#[inline(always)]
fn texel(bark: &[u8; BARK_U * BARK_V], s: &Span, v: u32) -> u32 {
    let t = bark[(s.ubase + ((v >> 16) as usize & (BARK_V - 1))) & (BARK_U * BARK_V - 1)] as u32;
    ((t * s.a + s.b) >> 8).min(255)
}

#[inline(always)]
fn draw_span(bark: &[u8; BARK_U * BARK_V], s: &Span, data: &mut [u8], c: usize, w: usize) {
    let mut v = s.v0;
    for r in 0..s.rows {
        data[r * w + c] = texel(bark, s, v) as u8;
        v = v.wrapping_add(s.dv);
    }
}

/// Level `l` of `mip`: its index, side and texels (padded to 65536).
fn level(mip: &Mip, l: usize) -> (usize, usize, &[u8; PADDED]) {
    (l, mip.n >> l, &mip.padded[l])
}

/// `v` texels wrapped into `[0, n)` as 16.16 fixed point.
fn fixed_wrap(v: f64, n: usize) -> u32 {
    (v.rem_euclid(n as f64) * 65536.0) as u32
}

/// A signed 16.16 step as a wrapping `u32` (two's complement).
fn fixed_step(v: f64) -> u32 {
    ((v * 65536.0).round() as i64) as u32
}

/// Fog amount at depth `z`: `1 - 2^(-z / half)`, rescaled to reach 1 at `max_range`.
fn fog_factor(z: f64, half: f64, max_range: f64) -> f64 {
    let f = 1.0 - (-z / half).exp2();
    let at_max = 1.0 - (-max_range / half).exp2();
    (f / at_max).clamp(0.0, 1.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::SimSettings;

    #[test]
    fn the_v3_build_draws_the_baseline_frame_bit_for_bit() {
        if !crate::cpu::has_x86_64_v3() {
            eprintln!("skipped: this CPU is not x86-64-v3");
            return;
        }
        for variation in [false, true] {
            let settings = SimSettings {
                variation,
                ..SimSettings::default()
            };
            let forest = Forest::generate(7, &settings).unwrap();
            let mut r = Renderer::new(
                &settings.camera,
                settings.vehicle.altitude_m,
                &forest.appearance,
            )
            .unwrap();
            let (w, h) = (settings.camera.width, settings.camera.height);
            let (mut plain, mut wide) = (GrayFrame::new(w, h), GrayFrame::new(w, h));
            for i in 0..40 {
                // Along the forest and across it, turned both ways: near and far trunks.
                let pose = SimPose {
                    x_m: settings.forest.start_x_m + 1.3 * i as f64,
                    y_m: settings.forest.start_y_m + 3.0 * (i as f64 * 0.7).sin(),
                    heading_rad: (i as f64 * 0.45).sin() * 1.2,
                };
                r.render_pinhole_body(&forest, &pose, &mut plain);
                #[cfg(target_arch = "x86_64")]
                // SAFETY: the CPU is x86-64-v3, checked above.
                unsafe {
                    r.render_pinhole_v3(&forest, &pose, &mut wide)
                };
                assert!(plain.data == wide.data, "frame {i} differs");
                assert!(plain.data.iter().any(|&p| p != plain.data[0]));
            }
        }
    }
}
