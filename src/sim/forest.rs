//! The forest: trunk positions and radii from a seed, the look of the forest, and a uniform grid
//! for ray casts and neighbourhood queries.
//!
//! World frame: `x` along the forest (the goal is at `x = length`), `y` across it, and headings
//! measured from `+x` with positive angles turning towards `+y`. Seen from above with `x` to the
//! right and `y` downwards (as in the top-down plot), positive headings turn clockwise, so at
//! heading 0 the vehicle's right-hand side is `+y`.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::settings::SimSettings;
use crate::geometry::{Point2, Vector2};
use crate::{Error, Result};

/// One vertical trunk.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Trunk {
    /// Axis position along the forest, metres.
    pub x: f64,
    /// Axis position across the forest, metres.
    pub y: f64,
    /// Radius, metres.
    pub r: f64,
    /// Brightness factor of this trunk's bark (about 1).
    pub tone: f32,
    /// Offset of the bark texture around the trunk, in texture columns.
    pub phase: u32,
}

impl Trunk {
    /// A plain trunk at `(x, y)` with radius `r` (average tone, no texture offset).
    pub fn new(x: f64, y: f64, r: f64) -> Self {
        Trunk {
            x,
            y,
            r,
            tone: 1.0,
            phase: 0,
        }
    }

    /// The axis position as a point.
    #[inline]
    pub fn centre(&self) -> Point2<f64> {
        Point2::new(self.x, self.y)
    }
}

/// How the forest looks: texture seed, light, tones (fixed, or from the seed with variation).
#[derive(Clone, Debug, PartialEq)]
pub struct Appearance {
    /// Seed of the bark and ground textures.
    pub texture_seed: u64,
    /// Direction towards the light in the ground plane, radians (world heading convention).
    pub light_azimuth_rad: f64,
    /// Light on a trunk's side facing away from the light (0..1).
    pub ambient: f32,
    /// Extra light on the side facing the light (0..1).
    pub diffuse: f32,
    /// Mean bark gray level (0..255).
    pub bark_level: f32,
    /// Bark texture contrast (0..1).
    pub bark_contrast: f32,
    /// Mean ground gray level (0..255).
    pub ground_level: f32,
    /// Ground texture contrast (0..1).
    pub ground_contrast: f32,
    /// Sky gray level at the top of the frame.
    pub sky_top: f32,
    /// Sky (and fog) gray level at the horizon.
    pub fog_level: f32,
    /// Multiplier of the fog distance.
    pub fog_scale: f32,
}

impl Default for Appearance {
    fn default() -> Self {
        Appearance {
            texture_seed: 0x5eed_f0e5,
            light_azimuth_rad: 2.3,
            ambient: 0.45,
            diffuse: 0.55,
            bark_level: 92.0,
            bark_contrast: 0.55,
            ground_level: 105.0,
            ground_contrast: 0.55,
            sky_top: 235.0,
            fog_level: 190.0,
            fog_scale: 1.0,
        }
    }
}

impl Appearance {
    /// A random look drawn from `rng` (used with `variation`).
    fn random(rng: &mut ChaCha8Rng) -> Self {
        Appearance {
            texture_seed: rng.gen(),
            light_azimuth_rad: rng.gen_range(-std::f64::consts::PI..std::f64::consts::PI),
            ambient: rng.gen_range(0.30..0.65),
            diffuse: rng.gen_range(0.25..0.70),
            bark_level: rng.gen_range(55.0..140.0),
            bark_contrast: rng.gen_range(0.30..0.75),
            ground_level: rng.gen_range(65.0..150.0),
            ground_contrast: rng.gen_range(0.30..0.75),
            sky_top: rng.gen_range(170.0..250.0),
            fog_level: rng.gen_range(140.0..220.0),
            fog_scale: rng.gen_range(0.6..1.6),
        }
    }
}

/// A forest: its trunks, its look, and a uniform grid over it.
#[derive(Clone, Debug)]
pub struct Forest {
    /// The seed it was generated from (0 for hand-made forests).
    pub seed: u64,
    /// Length along x, metres.
    pub length_m: f64,
    /// Width along y, metres.
    pub width_m: f64,
    /// The trunks.
    pub trunks: Vec<Trunk>,
    /// The look of the forest.
    pub appearance: Appearance,
    grid: Grid,
}

/// Uniform grid: each cell lists every trunk whose disc overlaps it (CSR layout).
#[derive(Clone, Debug)]
struct Grid {
    cell: f64,
    nx: usize,
    ny: usize,
    start: Vec<u32>,
    items: Vec<u32>,
}

impl Grid {
    fn build(trunks: &[Trunk], length: f64, width: f64, cell: f64) -> Grid {
        let nx = ((length / cell).ceil() as usize).max(1);
        let ny = ((width / cell).ceil() as usize).max(1);
        let mut lists: Vec<Vec<u32>> = vec![Vec::new(); nx * ny];
        for (i, t) in trunks.iter().enumerate() {
            let (x0, x1) = Self::span(t.x - t.r, t.x + t.r, cell, nx);
            let (y0, y1) = Self::span(t.y - t.r, t.y + t.r, cell, ny);
            for iy in y0..=y1 {
                for ix in x0..=x1 {
                    lists[iy * nx + ix].push(i as u32);
                }
            }
        }
        let mut start = Vec::with_capacity(nx * ny + 1);
        let mut items = Vec::new();
        start.push(0);
        for list in &lists {
            items.extend_from_slice(list);
            start.push(items.len() as u32);
        }
        Grid {
            cell,
            nx,
            ny,
            start,
            items,
        }
    }

    /// The (clamped) cell index range covering `[lo, hi]`.
    fn span(lo: f64, hi: f64, cell: f64, n: usize) -> (usize, usize) {
        let clamp = |v: f64| ((v / cell).floor().max(0.0) as usize).min(n - 1);
        (clamp(lo), clamp(hi))
    }

    fn cell_items(&self, ix: usize, iy: usize) -> &[u32] {
        let k = iy * self.nx + ix;
        &self.items[self.start[k] as usize..self.start[k + 1] as usize]
    }
}

/// Result of a ray cast against the trunks.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RayHit {
    /// Distance along the (unit) ray to the trunk surface, metres.
    pub t: f64,
    /// Index of the trunk in [`Forest::trunks`].
    pub trunk: usize,
}

impl Forest {
    /// Generates the forest of `seed`: non-overlapping trunks, uniformly placed, a clear start.
    pub fn generate(seed: u64, settings: &SimSettings) -> Result<Forest> {
        settings.validate()?;
        let f = &settings.forest;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let (appearance, rmin, rmax) = if settings.variation {
            let appearance = Appearance::random(&mut rng);
            let rmin = f.radius_min_m * rng.gen_range(0.7..1.2);
            let rmax = (f.radius_max_m * rng.gen_range(0.8..1.25)).clamp(rmin, f.grid_cell_m);
            (appearance, rmin, rmax)
        } else {
            (Appearance::default(), f.radius_min_m, f.radius_max_m)
        };
        // A coarse grid used only while placing, for the overlap checks.
        let cell = (2.0 * rmax).max(1.0);
        let nx = ((f.length_m / cell).ceil() as usize).max(1);
        let ny = ((f.width_m / cell).ceil() as usize).max(1);
        let mut placed: Vec<Vec<u32>> = vec![Vec::new(); nx * ny];
        let mut trunks: Vec<Trunk> = Vec::with_capacity(f.trunks);
        let max_attempts = 1000 + 200 * f.trunks;
        let mut attempts = 0;
        while trunks.len() < f.trunks {
            attempts += 1;
            if attempts > max_attempts {
                return Err(Error::invalid(
                    "forest.trunks",
                    format!(
                        "could place only {} of {} non-overlapping trunks in {} x {} m",
                        trunks.len(),
                        f.trunks,
                        f.length_m,
                        f.width_m
                    ),
                ));
            }
            let x = rng.gen_range(0.0..f.length_m);
            let y = rng.gen_range(0.0..f.width_m);
            let r = if rmax > rmin {
                rng.gen_range(rmin..rmax)
            } else {
                rmin
            };
            let tone = rng.gen_range(0.75f32..1.25);
            let phase = rng.gen_range(0..1024u32);
            if (x - f.start_x_m).hypot(y - f.start_y_m) < f.clearing_m + r {
                continue;
            }
            let ix = ((x / cell) as usize).min(nx - 1);
            let iy = ((y / cell) as usize).min(ny - 1);
            let mut free = true;
            'cells: for cy in iy.saturating_sub(1)..=(iy + 1).min(ny - 1) {
                for cx in ix.saturating_sub(1)..=(ix + 1).min(nx - 1) {
                    for &j in &placed[cy * nx + cx] {
                        let o = &trunks[j as usize];
                        if (o.x - x).hypot(o.y - y) < o.r + r {
                            free = false;
                            break 'cells;
                        }
                    }
                }
            }
            if free {
                placed[iy * nx + ix].push(trunks.len() as u32);
                trunks.push(Trunk {
                    x,
                    y,
                    r,
                    tone,
                    phase,
                });
            }
        }
        let mut forest = Forest::from_trunks(trunks, settings)?;
        forest.seed = seed;
        forest.appearance = appearance;
        Ok(forest)
    }

    /// A hand-made forest of the settings' size holding exactly `trunks` (default look).
    pub fn from_trunks(trunks: Vec<Trunk>, settings: &SimSettings) -> Result<Forest> {
        settings.validate()?;
        let f = &settings.forest;
        for (i, t) in trunks.iter().enumerate() {
            if !(t.x.is_finite() && t.y.is_finite() && t.r.is_finite() && t.r > 0.0) {
                return Err(Error::invalid(
                    format!("trunk {i}"),
                    format!("({}, {}, r {})", t.x, t.y, t.r),
                ));
            }
            if t.r > f.grid_cell_m {
                return Err(Error::invalid(
                    format!("trunk {i}"),
                    format!("radius {} exceeds the grid cell {}", t.r, f.grid_cell_m),
                ));
            }
        }
        let grid = Grid::build(&trunks, f.length_m, f.width_m, f.grid_cell_m);
        Ok(Forest {
            seed: 0,
            length_m: f.length_m,
            width_m: f.width_m,
            trunks,
            appearance: Appearance::default(),
            grid,
        })
    }

    /// The same forest mirrored across its middle line (`y -> width - y`), same look.
    pub fn mirrored_y(&self) -> Forest {
        let trunks: Vec<Trunk> = self
            .trunks
            .iter()
            .map(|t| Trunk {
                y: self.width_m - t.y,
                ..*t
            })
            .collect();
        let grid = Grid::build(&trunks, self.length_m, self.width_m, self.grid.cell);
        let mut appearance = self.appearance.clone();
        appearance.light_azimuth_rad = -appearance.light_azimuth_rad;
        Forest {
            trunks,
            grid,
            appearance,
            ..self.clone()
        }
    }

    /// Calls `f` for every trunk whose grid cell meets the square of half-side `reach` around
    /// `(x, y)` (a trunk may be visited more than once).
    pub fn for_each_near(&self, x: f64, y: f64, reach: f64, f: impl FnMut(usize, &Trunk)) {
        self.for_each_in_box(x - reach, x + reach, y - reach, y + reach, f);
    }

    /// The extent of the grid the ray casts walk, `(x, y)` metres from the origin: the forest
    /// rounded up to whole cells.
    pub fn grid_extent(&self) -> (f64, f64) {
        let g = &self.grid;
        (g.nx as f64 * g.cell, g.ny as f64 * g.cell)
    }

    /// Calls `f` for every trunk whose grid cell meets the box `[x0, x1] x [y0, y1]` (a trunk
    /// may be visited more than once).
    pub fn for_each_in_box(
        &self,
        x0: f64,
        x1: f64,
        y0: f64,
        y1: f64,
        mut f: impl FnMut(usize, &Trunk),
    ) {
        let g = &self.grid;
        if x1 < 0.0 || y1 < 0.0 {
            return;
        }
        if x0 > g.nx as f64 * g.cell || y0 > g.ny as f64 * g.cell {
            return;
        }
        let (x0, x1) = Grid::span(x0, x1, g.cell, g.nx);
        let (y0, y1) = Grid::span(y0, y1, g.cell, g.ny);
        for iy in y0..=y1 {
            for ix in x0..=x1 {
                for &i in g.cell_items(ix, iy) {
                    f(i as usize, &self.trunks[i as usize]);
                }
            }
        }
    }

    /// The smallest distance from `(x, y)` to a trunk surface within `reach` metres, and that
    /// trunk (`None` when no trunk is that close).
    pub fn nearest_surface(&self, x: f64, y: f64, reach: f64) -> Option<(f64, usize)> {
        let mut best: Option<(f64, usize)> = None;
        self.for_each_near(x, y, reach, |i, t| {
            let d = (t.x - x).hypot(t.y - y) - t.r;
            if d <= reach && best.is_none_or(|(b, _)| d < b) {
                best = Some((d, i));
            }
        });
        best
    }

    /// The first trunk hit by the ray from `origin` along the unit vector `dir` within `max_t`
    /// metres (grid traversal, Amanatides & Woo).
    pub fn cast_ray(&self, origin: Point2<f64>, dir: Vector2<f64>, max_t: f64) -> Option<RayHit> {
        let g = &self.grid;
        // The traversal steps each axis on its own: scalars from here on.
        let (ox, oy, dx, dy) = (origin.x, origin.y, dir.x, dir.y);
        let (w, h) = (g.nx as f64 * g.cell, g.ny as f64 * g.cell);
        // Clip the ray to the grid's box.
        let mut t0 = 0.0f64;
        let mut t1 = max_t;
        for (o, d, hi) in [(ox, dx, w), (oy, dy, h)] {
            if d.abs() < 1e-12 {
                if o < 0.0 || o > hi {
                    return None;
                }
            } else {
                let (a, b) = ((0.0 - o) / d, (hi - o) / d);
                t0 = t0.max(a.min(b));
                t1 = t1.min(a.max(b));
            }
        }
        if t0 > t1 {
            return None;
        }
        let (sx, sy) = (ox + dx * t0, oy + dy * t0);
        let mut ix = ((sx / g.cell).floor().max(0.0) as usize).min(g.nx - 1) as isize;
        let mut iy = ((sy / g.cell).floor().max(0.0) as usize).min(g.ny - 1) as isize;
        let step_x: isize = if dx >= 0.0 { 1 } else { -1 };
        let step_y: isize = if dy >= 0.0 { 1 } else { -1 };
        let next_boundary =
            |i: isize, step: isize| (i + if step > 0 { 1 } else { 0 }) as f64 * g.cell;
        let mut t_max_x = if dx.abs() < 1e-12 {
            f64::INFINITY
        } else {
            (next_boundary(ix, step_x) - ox) / dx
        };
        let mut t_max_y = if dy.abs() < 1e-12 {
            f64::INFINITY
        } else {
            (next_boundary(iy, step_y) - oy) / dy
        };
        let t_delta_x = if dx.abs() < 1e-12 {
            f64::INFINITY
        } else {
            g.cell / dx.abs()
        };
        let t_delta_y = if dy.abs() < 1e-12 {
            f64::INFINITY
        } else {
            g.cell / dy.abs()
        };
        let mut best: Option<RayHit> = None;
        loop {
            for &i in g.cell_items(ix as usize, iy as usize) {
                let tr = &self.trunks[i as usize];
                if let Some(t) = ray_circle(origin, dir, tr.centre(), tr.r) {
                    if t <= max_t && best.is_none_or(|b| t < b.t) {
                        best = Some(RayHit {
                            t,
                            trunk: i as usize,
                        });
                    }
                }
            }
            let t_exit = t_max_x.min(t_max_y);
            if let Some(b) = best {
                if b.t <= t_exit {
                    return best;
                }
            }
            if t_exit > t1 {
                return best;
            }
            if t_max_x < t_max_y {
                ix += step_x;
                t_max_x += t_delta_x;
                if ix < 0 || ix >= g.nx as isize {
                    return best;
                }
            } else {
                iy += step_y;
                t_max_y += t_delta_y;
                if iy < 0 || iy >= g.ny as isize {
                    return best;
                }
            }
        }
    }
}

/// Distance along the unit ray to the circle, if the ray enters it ahead (0 when starting inside).
#[inline]
pub fn ray_circle(
    origin: Point2<f64>,
    dir: Vector2<f64>,
    centre: Point2<f64>,
    r: f64,
) -> Option<f64> {
    let p = centre - origin;
    let s = p.dot(&dir);
    let e2 = p.norm_squared() - s * s;
    let r2 = r * r;
    if e2 >= r2 {
        return None;
    }
    let half = (r2 - e2).sqrt();
    let t = s - half;
    if t >= 0.0 {
        Some(t)
    } else if s + half >= 0.0 {
        Some(0.0)
    } else {
        None
    }
}
