//! The nearest trunk hit of every ray in a fan from one point, as a camera casts them.
//!
//! [`Forest::cast_ray`] walks the grid once per ray, so a frame of 1280 rays visits the same
//! cells and tests the same trunks hundreds of times. [`cast_fan`] visits each trunk near the
//! view once, works out from its disc which rays of the fan can meet it, and runs the same
//! ray-circle test ([`ray_circle`]) on those rays only. Each hit is the one `cast_ray` finds,
//! bit for bit, with one exception: where two trunks are hit at exactly the same distance, the
//! traversal keeps the one it meets first and the fan the one it visits first. A ray whose
//! nearest hit lies outside the grid's box (the traversal stops at the box) is cast by
//! `cast_ray` itself.

use super::forest::{ray_circle, Forest, RayHit};
use crate::geometry::{Point2, Vector2};

/// One frame's fan of rays from `origin`: ray `k` runs along the unit vector `dirs[k]`, a
/// positive multiple of `fwd + right * tans[k]`, for at most `max_t[k]` metres.
#[derive(Clone, Copy, Debug)]
pub struct Fan<'a> {
    /// Where every ray starts.
    pub origin: Point2<f64>,
    /// Straight ahead (unit).
    pub fwd: Vector2<f64>,
    /// To the right of `fwd` (unit, perpendicular to it).
    pub right: Vector2<f64>,
    /// Each ray's tangent from straight ahead towards `right`, in ascending order.
    pub tans: &'a [f64],
    /// Each ray's unit direction.
    pub dirs: &'a [Vector2<f64>],
    /// Each ray's length, metres.
    pub max_t: &'a [f64],
}

/// Sets `hits[k]` to the first trunk ray `k` of `fan` meets (`None`: none within its length),
/// what `forest.cast_ray(fan.origin, fan.dirs[k], fan.max_t[k])` gives (see the module notes).
///
/// ```
/// use sudav::geometry::{Point2, Vector2};
/// use sudav::sim::fan::{cast_fan, Fan};
/// use sudav::sim::{Forest, SimSettings};
///
/// let forest = Forest::generate(7, &SimSettings::default()).unwrap();
/// let origin = Point2::new(20.0, 50.0);
/// let (fwd, right) = (Vector2::new(1.0, 0.0), Vector2::new(0.0, 1.0));
/// let tans: Vec<f64> = (0..64).map(|i| -0.8 + 1.6 * i as f64 / 63.0).collect();
/// let dirs: Vec<_> = tans.iter().map(|t| (fwd + right * *t).normalize()).collect();
/// let max_t = vec![40.0; 64];
/// let mut hits = vec![None; 64];
/// cast_fan(&forest, &Fan { origin, fwd, right, tans: &tans, dirs: &dirs, max_t: &max_t }, &mut hits);
/// for k in 0..64 {
///     assert_eq!(hits[k], forest.cast_ray(origin, dirs[k], max_t[k]));
/// }
/// ```
pub fn cast_fan(forest: &Forest, fan: &Fan, hits: &mut [Option<RayHit>]) {
    let n = hits.len().min(fan.dirs.len()).min(fan.max_t.len());
    let hits = &mut hits[..n];
    let (w, h) = forest.grid_extent();
    let o = fan.origin;
    let inside = |p: Point2<f64>| p.x >= 0.0 && p.x <= w && p.y >= 0.0 && p.y <= h;
    if !inside(o) || fan.tans.len() < n || n == 0 {
        // Outside the grid the traversal starts where the ray enters it: cast each ray.
        for (k, hit) in hits.iter_mut().enumerate() {
            *hit = forest.cast_ray(o, fan.dirs[k], fan.max_t[k]);
        }
        return;
    }
    hits.fill(None);
    let tans = &fan.tans[..n];
    let reach = fan.max_t[..n].iter().fold(0.0f64, |a, &b| a.max(b));
    // The fan's edge rays: a disc that meets a ray lies within its radius of the wedge between.
    let (left, right_edge) = (fan.dirs[0], fan.dirs[n - 1]);
    let (x0, x1, y0, y1) = wedge_box(o, left, right_edge, fan.fwd, reach);
    forest.for_each_in_box(x0, x1, y0, y1, |i, t| {
        let p = t.centre() - o;
        let (a, b) = (p.dot(&fan.fwd), p.dot(&fan.right));
        let r = t.r;
        // Behind the camera, beyond every ray's length, or outside the wedge by more than r.
        let far = reach + r + 1e-6;
        if a < -r - 1e-9 || a * a + b * b > far * far {
            return;
        }
        let outside = -r * (1.0 + 1e-9) - 1e-9;
        if cross(left, p) < outside || cross(p, right_edge) < outside {
            return;
        }
        // The rays (1, tau) in body axes that pass within r of (a, b) are those with
        // tau^2 (a^2 - r^2) - 2 a b tau + b^2 - r^2 < 0: between the two roots when a > r.
        let q = a * a - r * r;
        let (k0, k1) = if a > r && q > 1e-12 {
            let disc = (a * a + b * b - r * r).max(0.0).sqrt() * r;
            let (lo, hi) = ((a * b - disc) / q, (a * b + disc) / q);
            // Widened a little: the exact test below decides, so extra rays cost only time.
            let pad = 1e-9 + 1e-7 * (lo.abs() + hi.abs());
            let (lo, hi) = (lo - pad, hi + pad);
            let k1 = tans.partition_point(|&t| t <= hi);
            (tans.partition_point(|&t| t < lo).min(k1), k1)
        } else {
            (0, n)
        };
        let rays = fan.dirs[k0..k1].iter().zip(&fan.max_t[k0..k1]);
        for (hit, (&dir, &max_t)) in hits[k0..k1].iter_mut().zip(rays) {
            if let Some(d) = ray_circle(o, dir, t.centre(), r) {
                if d <= max_t && hit.is_none_or(|h| d < h.t) {
                    *hit = Some(RayHit { t: d, trunk: i });
                }
            }
        }
    });
    for (k, hit) in hits.iter_mut().enumerate() {
        if let Some(found) = *hit {
            if !inside(o + fan.dirs[k] * found.t) {
                *hit = forest.cast_ray(o, fan.dirs[k], fan.max_t[k]);
            }
        }
    }
}

/// The 2-D cross product `u x v` (positive when `v` is clockwise of `u` in the world frame,
/// where `right` is `fwd` turned towards `+y`).
fn cross(u: Vector2<f64>, v: Vector2<f64>) -> f64 {
    u.x * v.y - u.y * v.x
}

/// The box `(x0, x1, y0, y1)` around the wedge from `o` between the unit rays `left` and
/// `right` (through `fwd`) out to `reach`.
fn wedge_box(
    o: Point2<f64>,
    left: Vector2<f64>,
    right: Vector2<f64>,
    fwd: Vector2<f64>,
    reach: f64,
) -> (f64, f64, f64, f64) {
    let mut b = (o.x, o.x, o.y, o.y);
    let mut take = |p: Point2<f64>| {
        b = (b.0.min(p.x), b.1.max(p.x), b.2.min(p.y), b.3.max(p.y));
    };
    take(o + left * reach);
    take(o + right * reach);
    // The arc's extremes along the axes it crosses.
    for axis in [
        Vector2::new(1.0, 0.0),
        Vector2::new(-1.0, 0.0),
        Vector2::new(0.0, 1.0),
        Vector2::new(0.0, -1.0),
    ] {
        if axis.dot(&fwd) > 0.0 && cross(left, axis) >= 0.0 && cross(axis, right) >= 0.0 {
            take(o + axis * reach);
        }
    }
    // A hit on the wedge's edge at its full length must not fall outside by a rounding.
    let pad = 1e-6;
    (b.0 - pad, b.1 + pad, b.2 - pad, b.3 + pad)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::heading_axes;
    use crate::sim::SimSettings;
    use proptest::prelude::*;

    /// The sub-ray tangents of a `width`-pixel pinhole at `hfov_deg`, two per column.
    fn camera_tans(width: usize, hfov_deg: f64) -> Vec<f64> {
        let focal = (width as f64 / 2.0) / (hfov_deg.to_radians() / 2.0).tan();
        let cx = width as f64 / 2.0;
        (0..width)
            .flat_map(|c| [0.25, 0.75].map(|s| (c as f64 + s - cx) / focal))
            .collect()
    }

    /// Every ray of the fan at `(x, y, heading)` against `cast_ray`, as the renderer casts them.
    fn check(forest: &Forest, tans: &[f64], range: f64, x: f64, y: f64, heading: f64) {
        let (fwd, right) = heading_axes(heading);
        let origin = Point2::new(x, y);
        let cos: Vec<f64> = tans.iter().map(|t| 1.0 / (1.0 + t * t).sqrt()).collect();
        let dirs: Vec<_> = tans
            .iter()
            .zip(&cos)
            .map(|(&t, &cs)| (fwd + right * t) * cs)
            .collect();
        let max_t: Vec<f64> = cos.iter().map(|cs| range / cs).collect();
        let mut hits = vec![None; tans.len()];
        let fan = Fan {
            origin,
            fwd,
            right,
            tans,
            dirs: &dirs,
            max_t: &max_t,
        };
        cast_fan(forest, &fan, &mut hits);
        for k in 0..tans.len() {
            assert_eq!(
                hits[k],
                forest.cast_ray(origin, dirs[k], max_t[k]),
                "ray {k} of the fan at ({x}, {y}), heading {heading}"
            );
        }
    }

    fn forests() -> Vec<Forest> {
        let mut dense = SimSettings::default();
        dense.forest.trunks = 2000;
        let varied = SimSettings {
            variation: true,
            ..SimSettings::default()
        };
        vec![
            Forest::generate(3, &SimSettings::default()).expect("forest"),
            Forest::generate(11, &dense).expect("forest"),
            Forest::generate(4, &varied).expect("forest"),
        ]
    }

    #[test]
    fn a_fan_hits_what_each_ray_cast_hits_along_a_flight_line() {
        let forests = forests();
        let tans = camera_tans(640, 81.0);
        for forest in &forests {
            for i in 0..200 {
                let x = i as f64;
                let y = forest.width_m / 2.0 + 7.0 * (i as f64 * 0.37).sin();
                check(forest, &tans, 50.0, x, y, 0.6 * (i as f64 * 0.11).sin());
            }
        }
    }

    #[test]
    fn a_fan_hits_what_each_ray_cast_hits_at_the_edges_and_inside_trunks() {
        let forests = forests();
        let wide = camera_tans(320, 150.0);
        for forest in &forests {
            let (w, h) = (forest.length_m, forest.width_m);
            // Looking out of the forest at each edge, from just inside, on and outside it.
            for &(x, y, heading) in &[
                (50.0, 0.5, -1.2),
                (50.0, 0.0, -1.6),
                (60.0, -3.0, 1.4),
                (80.0, h - 0.5, 1.3),
                (90.0, h + 2.0, -1.5),
                (w - 1.0, 40.0, 0.0),
                (w + 5.0, 40.0, 3.1),
                (-4.0, 50.0, 0.2),
                (0.0, 0.0, 0.7),
            ] {
                check(forest, &wide, 50.0, x, y, heading);
            }
            // From inside a trunk, and just outside its surface.
            for t in forest.trunks.iter().take(20) {
                check(forest, &wide, 50.0, t.x + 0.3 * t.r, t.y, 0.4);
                check(forest, &wide, 50.0, t.x - t.r - 1e-6, t.y, 0.0);
            }
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(300))]
        #[test]
        fn a_fan_hits_what_each_ray_cast_hits_anywhere(
            x in -10.0f64..210.0,
            y in -10.0f64..110.0,
            heading in -3.2f64..3.2,
            range in 1.0f64..80.0,
        ) {
            let forest = Forest::generate(5, &SimSettings::default()).expect("forest");
            check(&forest, &camera_tans(160, 81.0), range, x, y, heading);
        }
    }
}
