//! A top-down PNG of a flight: forest bounds, trunks as discs, the flown path, start and the
//! point of failure. `x` runs to the right and `y` downwards, so a right turn (positive yaw)
//! curves clockwise on the plot.

use std::path::Path;

use image::{Rgb, RgbImage};

use super::forest::Forest;
use crate::{Error, Result};

/// Pixels per metre of the plot.
pub const PX_PER_M: f64 = 5.0;
/// Border around the forest, pixels.
const BORDER: f64 = 12.0;

/// Writes the top-down plot of `forest` with `path` (positions in metres) and, if the flight
/// failed, a cross at `failure`, as a PNG at `path_png` (atomically, [`crate::atomic`]).
pub fn write_png(
    path_png: &Path,
    forest: &Forest,
    path: &[(f64, f64)],
    failure: Option<(f64, f64)>,
) -> Result<()> {
    let img = draw(forest, path, failure);
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| Error::Image {
            path: path_png.to_path_buf(),
            reason: e.to_string(),
        })?;
    crate::atomic::write(path_png, &png)
}

/// The plot as an image.
pub fn draw(forest: &Forest, path: &[(f64, f64)], failure: Option<(f64, f64)>) -> RgbImage {
    let w = (forest.length_m * PX_PER_M + 2.0 * BORDER).ceil() as u32;
    let h = (forest.width_m * PX_PER_M + 2.0 * BORDER).ceil() as u32;
    let mut img = RgbImage::from_pixel(w, h, Rgb([250, 250, 245]));
    let to_px = |x: f64, y: f64| (BORDER + x * PX_PER_M, BORDER + y * PX_PER_M);
    // Forest floor and bounds.
    let (x0, y0) = to_px(0.0, 0.0);
    let (x1, y1) = to_px(forest.length_m, forest.width_m);
    for py in y0 as u32..(y1 as u32).min(h) {
        for px in x0 as u32..(x1 as u32).min(w) {
            img.put_pixel(px, py, Rgb([226, 236, 214]));
        }
    }
    let frame = Rgb([60, 60, 60]);
    line(&mut img, (x0, y0), (x1, y0), 1.0, frame);
    line(&mut img, (x0, y1), (x1, y1), 1.0, frame);
    line(&mut img, (x0, y0), (x0, y1), 1.0, frame);
    line(&mut img, (x1, y0), (x1, y1), 2.0, Rgb([40, 160, 60]));
    for t in &forest.trunks {
        let (cx, cy) = to_px(t.x, t.y);
        disc(
            &mut img,
            cx,
            cy,
            (t.r * PX_PER_M).max(1.2),
            Rgb([110, 78, 48]),
        );
    }
    for pair in path.windows(2) {
        let a = to_px(pair[0].0, pair[0].1);
        let b = to_px(pair[1].0, pair[1].1);
        line(&mut img, a, b, 1.6, Rgb([30, 90, 220]));
    }
    if let Some(&(sx, sy)) = path.first() {
        let (cx, cy) = to_px(sx, sy);
        disc(&mut img, cx, cy, 3.5, Rgb([40, 160, 60]));
    }
    if let Some((fx, fy)) = failure {
        let (cx, cy) = to_px(fx, fy);
        let red = Rgb([220, 30, 30]);
        line(
            &mut img,
            (cx - 6.0, cy - 6.0),
            (cx + 6.0, cy + 6.0),
            2.0,
            red,
        );
        line(
            &mut img,
            (cx - 6.0, cy + 6.0),
            (cx + 6.0, cy - 6.0),
            2.0,
            red,
        );
    }
    img
}

/// A filled disc of radius `r` pixels at `(cx, cy)`.
fn disc(img: &mut RgbImage, cx: f64, cy: f64, r: f64, color: Rgb<u8>) {
    let (w, h) = (img.width() as i64, img.height() as i64);
    let (xa, xb) = ((cx - r).floor() as i64, (cx + r).ceil() as i64);
    let (ya, yb) = ((cy - r).floor() as i64, (cy + r).ceil() as i64);
    for py in ya.max(0)..=yb.min(h - 1) {
        for px in xa.max(0)..=xb.min(w - 1) {
            let (dx, dy) = (px as f64 + 0.5 - cx, py as f64 + 0.5 - cy);
            if dx * dx + dy * dy <= r * r {
                img.put_pixel(px as u32, py as u32, color);
            }
        }
    }
}

/// A line of width `width` pixels from `a` to `b` (stamped discs).
fn line(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), width: f64, color: Rgb<u8>) {
    let len = (b.0 - a.0).hypot(b.1 - a.1);
    let n = (len * 2.0).ceil().max(1.0) as usize;
    for i in 0..=n {
        let s = i as f64 / n as f64;
        disc(
            img,
            a.0 + (b.0 - a.0) * s,
            a.1 + (b.1 - a.1) * s,
            width / 2.0 + 0.3,
            color,
        );
    }
}
