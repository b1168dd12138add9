//! The camera's lens: an ideal pinhole, or a plumb-bob calibration (radial and tangential
//! distortion, as ROS `camera_info` and OpenCV give it), such as the AR.Drone 2.0 front camera's
//! published one. A distorted frame is drawn by rendering a wider pinhole view and remapping it
//! through a table built once ([`LensRemap`]), so a frame still allocates nothing.

use serde::{Deserialize, Serialize};

use crate::image::GrayFrame;
use crate::{Error, Result};

/// The lens of the simulator's camera.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Lens {
    /// An ideal pinhole whose horizontal field of view is the camera's `hfov_deg`.
    #[default]
    Pinhole,
    /// The AR.Drone 2.0 front camera's published calibration ([`ARDRONE_FRONT`]).
    ArdroneFront,
    /// A plumb-bob calibration of your own.
    PlumbBob(Calibration),
}

/// A plumb-bob (Brown-Conrady) camera calibration, in OpenCV's pixel convention (pixel centres
/// at integer coordinates).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Calibration {
    /// Image width the calibration was made at, pixels.
    pub width: usize,
    /// Image height the calibration was made at, pixels.
    pub height: usize,
    /// Focal length along x, pixels.
    pub fx: f64,
    /// Focal length along y, pixels.
    pub fy: f64,
    /// Principal point x, pixels.
    pub cx: f64,
    /// Principal point y, pixels.
    pub cy: f64,
    /// Radial coefficient of r^2.
    pub k1: f64,
    /// Radial coefficient of r^4.
    pub k2: f64,
    /// Tangential coefficient p1.
    pub p1: f64,
    /// Tangential coefficient p2.
    pub p2: f64,
    /// Radial coefficient of r^6.
    #[serde(default)]
    pub k3: f64,
}

/// The AR.Drone 2.0 front camera at 640 x 360: ardrone_autonomy's
/// `data/camera_info/ardrone_front.yaml` (camera matrix and plumb-bob coefficients). Its
/// horizontal field of view along the principal row is about 70 degrees
/// ([`Calibration::hfov_deg`]).
pub const ARDRONE_FRONT: Calibration = Calibration {
    width: 640,
    height: 360,
    fx: 569.883158064802,
    fy: 568.007065238522,
    cx: 331.403348466206,
    cy: 135.879365106014,
    k1: -0.526629354780687,
    k2: 0.274357114262035,
    p1: 0.0211426202132638,
    p2: -0.0063942451330052,
    k3: 0.0,
};

impl Lens {
    /// The calibration at a camera of `width x height`, `None` for a pinhole.
    pub fn calibration(&self, width: usize, height: usize) -> Option<Calibration> {
        match self {
            Lens::Pinhole => None,
            Lens::ArdroneFront => Some(ARDRONE_FRONT.scaled(width, height)),
            Lens::PlumbBob(c) => Some(c.scaled(width, height)),
        }
    }
}

impl Calibration {
    /// This calibration for the same lens at `width x height` (focal lengths and principal
    /// point scaled per axis).
    pub fn scaled(&self, width: usize, height: usize) -> Calibration {
        let sx = width as f64 / self.width.max(1) as f64;
        let sy = height as f64 / self.height.max(1) as f64;
        Calibration {
            width,
            height,
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: self.cx * sx,
            cy: self.cy * sy,
            ..*self
        }
    }

    /// Checks the numbers; names the first field that is wrong.
    pub fn validate(&self) -> Result<()> {
        let fields = [
            ("fx", self.fx),
            ("fy", self.fy),
            ("cx", self.cx),
            ("cy", self.cy),
            ("k1", self.k1),
            ("k2", self.k2),
            ("p1", self.p1),
            ("p2", self.p2),
            ("k3", self.k3),
        ];
        for (name, v) in fields {
            if !v.is_finite() {
                return Err(Error::invalid(
                    format!("camera.lens.{name}"),
                    format!("must be finite, not {v}"),
                ));
            }
        }
        if !(self.fx > 0.0 && self.fy > 0.0) || self.width == 0 || self.height == 0 {
            return Err(Error::invalid(
                "camera.lens",
                "the focal lengths and the calibration size must be positive",
            ));
        }
        Ok(())
    }

    /// The distorted normalised image point of the undistorted normalised point `(x, y)`.
    pub fn distort(&self, x: f64, y: f64) -> (f64, f64) {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        (
            x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x),
            y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y,
        )
    }

    /// The undistorted normalised point that [`Calibration::distort`] takes to `(xd, yd)`, by
    /// Newton's method; `None` where it does not converge (beyond where the model folds over).
    pub fn undistort(&self, xd: f64, yd: f64) -> Option<(f64, f64)> {
        let (mut x, mut y) = (xd, yd);
        let h = 1e-7;
        for _ in 0..60 {
            let (fx, fy) = self.distort(x, y);
            let (ex, ey) = (fx - xd, fy - yd);
            if ex.hypot(ey) < 1e-12 {
                return Some((x, y));
            }
            let (ax, ay) = self.distort(x + h, y);
            let (bx, by) = self.distort(x, y + h);
            let (j11, j21, j12, j22) = ((ax - fx) / h, (ay - fy) / h, (bx - fx) / h, (by - fy) / h);
            let det = j11 * j22 - j12 * j21;
            if det.is_nan() || det.abs() <= 1e-12 {
                return None;
            }
            x -= (j22 * ex - j12 * ey) / det;
            y -= (j11 * ey - j21 * ex) / det;
        }
        let (fx, fy) = self.distort(x, y);
        ((fx - xd).hypot(fy - yd) < 1e-9).then_some((x, y))
    }

    /// The undistorted normalised point seen at pixel `(u, v)`.
    pub fn pixel_ray(&self, u: f64, v: f64) -> Option<(f64, f64)> {
        self.undistort((u - self.cx) / self.fx, (v - self.cy) / self.fy)
    }

    /// The horizontal field of view along the principal row, from the left image edge to the
    /// right one, degrees.
    pub fn hfov_deg(&self) -> Option<f64> {
        let (xl, _) = self.pixel_ray(-0.5, self.cy)?;
        let (xr, _) = self.pixel_ray(self.width as f64 - 0.5, self.cy)?;
        Some((xr.atan() - xl.atan()).to_degrees())
    }
}

/// Bilinear taps of one output pixel in the pinhole source: the top-left source index and the
/// weights of the right and lower neighbours, 8-bit fixed point.
#[derive(Clone, Copy, Debug)]
struct Tap {
    index: u32,
    wx: u16,
    wy: u16,
}

/// The remap from a centred pinhole view to a calibrated lens's view.
#[derive(Clone, Debug)]
pub struct LensRemap {
    /// Size of the pinhole view to render.
    pub source: (usize, usize),
    /// Focal length of the pinhole view, pixels.
    pub source_focal: f64,
    /// Size of the lens's view.
    pub target: (usize, usize),
    taps: Vec<Tap>,
}

impl LensRemap {
    /// The remap for `cal` (its size is the target size); the pinhole view has the focal length
    /// of the calibration's `fx` and is just large enough to hold every pixel's ray.
    pub fn new(cal: &Calibration) -> Result<LensRemap> {
        cal.validate()?;
        let (w, h) = (cal.width, cal.height);
        let mut rays = Vec::with_capacity(w * h);
        let (mut max_x, mut max_y) = (0.0f64, 0.0f64);
        for v in 0..h {
            for u in 0..w {
                let Some((x, y)) = cal.pixel_ray(u as f64, v as f64) else {
                    return Err(Error::invalid(
                        "camera.lens",
                        format!("the distortion folds over inside the image (pixel {u}, {v})"),
                    ));
                };
                max_x = max_x.max(x.abs());
                max_y = max_y.max(y.abs());
                rays.push((x, y));
            }
        }
        let f = cal.fx;
        let half = |m: f64| (f * m).ceil() as usize + 2;
        let (sw, sh) = (2 * half(max_x), 2 * half(max_y));
        if sw > 8192 || sh > 8192 {
            return Err(Error::invalid(
                "camera.lens",
                format!("its field of view needs a {sw} x {sh} pinhole view (at most 8192 a side)"),
            ));
        }
        let taps = rays
            .iter()
            .map(|&(x, y)| {
                // Pinhole pixel centres sit at c + 0.5 - sw / 2 = x f.
                let sx = (x * f + sw as f64 / 2.0 - 0.5).clamp(0.0, (sw - 2) as f64);
                let sy = (y * f + sh as f64 / 2.0 - 0.5).clamp(0.0, (sh - 2) as f64);
                let (ix, iy) = (sx.floor(), sy.floor());
                Tap {
                    index: (iy as usize * sw + ix as usize) as u32,
                    wx: ((sx - ix) * 256.0).round() as u16,
                    wy: ((sy - iy) * 256.0).round() as u16,
                }
            })
            .collect();
        Ok(LensRemap {
            source: (sw, sh),
            source_focal: f,
            target: (w, h),
            taps,
        })
    }

    /// The horizontal field of view of the pinhole view, degrees.
    pub fn source_hfov_deg(&self) -> f64 {
        2.0 * (self.source.0 as f64 / 2.0 / self.source_focal)
            .atan()
            .to_degrees()
    }

    /// Remaps the pinhole view `src` (of size [`LensRemap::source`]) into `out` (made the target
    /// size).
    pub fn apply(&self, src: &GrayFrame, out: &mut GrayFrame) {
        let (w, h) = self.target;
        if out.width != w || out.height != h || out.data.len() != w * h {
            *out = GrayFrame::new(w, h);
        }
        let sw = self.source.0;
        if src.data.len() < self.source.0 * self.source.1 {
            return;
        }
        for (p, t) in out.data.iter_mut().zip(&self.taps) {
            let i = t.index as usize;
            let (a, b) = (src.data[i] as u32, src.data[i + 1] as u32);
            let (c, d) = (src.data[i + sw] as u32, src.data[i + sw + 1] as u32);
            let (wx, wy) = (t.wx as u32, t.wy as u32);
            let top = a * (256 - wx) + b * wx;
            let bottom = c * (256 - wx) + d * wx;
            *p = ((top * (256 - wy) + bottom * wy + 32768) >> 16) as u8;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn undistort_inverts_distort_across_the_drone_image() {
        let c = ARDRONE_FRONT;
        for v in (0..360).step_by(20) {
            for u in (0..640).step_by(20) {
                let (xd, yd) = ((u as f64 - c.cx) / c.fx, (v as f64 - c.cy) / c.fy);
                let (x, y) = c.undistort(xd, yd).expect("converges");
                let (bx, by) = c.distort(x, y);
                assert!((bx - xd).abs() < 1e-9 && (by - yd).abs() < 1e-9, "{u} {v}");
            }
        }
    }

    #[test]
    fn the_drone_lens_is_barrel_shaped_and_about_70_degrees_wide() {
        let c = ARDRONE_FRONT;
        // Barrel: a ray far from the axis lands nearer the centre than the pinhole would put it.
        let (xd, _) = c.distort(0.6, 0.0);
        assert!(xd < 0.6 * 0.9, "{xd}");
        // Hand check of the right edge along the principal row (p1, p2 small there):
        // x (1 + k1 x^2 + k2 x^4) + 3 p2 x^2 = (639.5 - cx) / fx = 0.5406 at x = 0.659 or so.
        let hfov = c.hfov_deg().unwrap();
        assert!((68.0..72.0).contains(&hfov), "{hfov}");
        // The pinhole with the same focal length would be 2 atan(320 / 570) = 58.6 degrees.
        assert!(hfov > 58.6 + 8.0);
    }

    #[test]
    fn a_zero_distortion_calibration_remaps_a_pinhole_view_onto_itself() {
        let c = Calibration {
            width: 64,
            height: 48,
            fx: 40.0,
            fy: 40.0,
            cx: 31.5,
            cy: 23.5,
            k1: 0.0,
            k2: 0.0,
            p1: 0.0,
            p2: 0.0,
            k3: 0.0,
        };
        let r = LensRemap::new(&c).unwrap();
        let (sw, sh) = r.source;
        let mut src = GrayFrame::new(sw, sh);
        for (i, p) in src.data.iter_mut().enumerate() {
            *p = ((i % sw) * 3 % 256) as u8;
        }
        let mut out = GrayFrame::new(0, 0);
        r.apply(&src, &mut out);
        // The target's pixel (u, v) is the source's pixel (u + (sw - 64) / 2, ...), exactly.
        let dx = (sw - 64) / 2;
        let dy = (sh - 48) / 2;
        for v in 0..48 {
            for u in 0..64 {
                assert_eq!(out.get(u, v), src.get(u + dx, v + dy), "{u} {v}");
            }
        }
    }

    #[test]
    fn a_lens_that_folds_over_is_refused() {
        let c = Calibration {
            k1: 2.0,
            k2: -40.0,
            ..ARDRONE_FRONT
        };
        assert!(LensRemap::new(&c).is_err());
    }
}
