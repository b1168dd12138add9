//! Plane geometry shared by the simulator, the emulator, the drone client and the policies:
//! angle wrapping and the heading frame (forward and right unit vectors).
//!
//! World frame (as in [`crate::sim::forest`]): `x` along the forest, `y` across it, headings from
//! `+x` with positive angles turning towards `+y`. Points and directions are nalgebra's
//! fixed-size [`Point2`] and [`Vector2`].
//!
//! The three wraps differ in their last bits and in where the boundary goes, and each caller's
//! numbers are part of reproducible outputs (the same flights for the same seeds), so each keeps
//! its own formula: pick by the range you need, not by taste.

use std::f64::consts::{PI, TAU};

pub use nalgebra::{Point2, Vector2};

/// `a` wrapped into `(-pi, pi]`: shifted by pi, reduced modulo 2 pi, shifted back, and -pi
/// moved to +pi.
///
/// The wrap of the simulator's expert and of the drone's navdata heading.
///
/// ```
/// use std::f64::consts::PI;
/// use sudav::geometry::wrap_pi;
/// assert_eq!(wrap_pi(-PI), PI);
/// assert!((wrap_pi(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
/// ```
pub fn wrap_pi(a: f64) -> f64 {
    let w = (a + PI).rem_euclid(2.0 * PI) - PI;
    if w <= -PI {
        w + 2.0 * PI
    } else {
        w
    }
}

/// `a` wrapped into `[-pi, pi)`: shifted by pi, reduced modulo 2 pi, shifted back, without
/// moving -pi (`a` a hair below an odd multiple of -pi rounds to exactly +pi).
///
/// The wrap of a heading hold's error (`policy`), whose sign at exactly half a turn is its own.
///
/// ```
/// use std::f64::consts::PI;
/// use sudav::geometry::wrap_pi_keep_minus_pi;
/// assert_eq!(wrap_pi_keep_minus_pi(-PI), -PI);
/// assert_eq!(wrap_pi_keep_minus_pi(PI), -PI);
/// assert!((wrap_pi_keep_minus_pi(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
/// ```
pub fn wrap_pi_keep_minus_pi(a: f64) -> f64 {
    (a + PI).rem_euclid(TAU) - PI
}

/// `a` wrapped into `(-pi, pi]`: reduced modulo 2 pi first, then 2 pi taken off above pi
/// (no shift, so angles in `[0, pi]` come back exactly).
///
/// The wrap of the emulator's body heading.
///
/// ```
/// use std::f64::consts::PI;
/// use sudav::geometry::reduce_wrap_pi;
/// assert_eq!(reduce_wrap_pi(0.25), 0.25);
/// assert_eq!(reduce_wrap_pi(-PI), PI);
/// assert!((reduce_wrap_pi(3.0 * PI) - PI).abs() < 1e-12);
/// ```
pub fn reduce_wrap_pi(a: f64) -> f64 {
    let mut r = a.rem_euclid(TAU);
    if r > PI {
        r -= TAU;
    }
    r
}

/// The unit vectors of a heading: forward `(cos, sin)` and right `(-sin, cos)` (the right-hand
/// side at heading 0 is `+y`).
///
/// ```
/// use sudav::geometry::heading_axes;
/// let (forward, right) = heading_axes(0.0);
/// assert_eq!((forward.x, forward.y, right.x, right.y), (1.0, 0.0, -0.0, 1.0));
/// ```
#[inline]
pub fn heading_axes(heading_rad: f64) -> (Vector2<f64>, Vector2<f64>) {
    let (s, c) = heading_rad.sin_cos();
    (Vector2::new(c, s), Vector2::new(-s, c))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The remainder `w - a` is a whole number of turns (to rounding of `a`'s size).
    fn whole_turns(a: f64, w: f64) -> bool {
        let k = ((w - a) / TAU).round();
        (w - a - k * TAU).abs() <= 1e-12 * (1.0 + a.abs())
    }

    /// A wrap to test: its name, the function, and whether it may return exactly -pi.
    type Wrap = (&'static str, fn(f64) -> f64, bool);

    /// Every wrap.
    const WRAPS: [Wrap; 3] = [
        ("wrap_pi", wrap_pi, false),
        ("wrap_pi_keep_minus_pi", wrap_pi_keep_minus_pi, true),
        ("reduce_wrap_pi", reduce_wrap_pi, false),
    ];

    proptest! {
        #[test]
        fn every_wrap_is_in_its_range_and_whole_turns_away(a in -1e4f64..1e4) {
            for (name, wrap, minus_pi) in WRAPS {
                let w = wrap(a);
                prop_assert!((-PI..=PI).contains(&w), "{name}: {a} -> {w}");
                prop_assert!(minus_pi || w > -PI, "{name}: {a} -> {w}");
                prop_assert!(whole_turns(a, w), "{name}: {a} -> {w}");
            }
        }

        #[test]
        fn the_wraps_agree_away_from_the_boundary(a in -1e4f64..1e4) {
            let w = wrap_pi(a);
            prop_assume!(w.abs() < PI - 1e-6);
            prop_assert!((wrap_pi_keep_minus_pi(a) - w).abs() < 1e-9);
            prop_assert!((reduce_wrap_pi(a) - w).abs() < 1e-9);
        }

        #[test]
        fn heading_axes_are_orthonormal(h in -10.0f64..10.0) {
            let (f, r) = heading_axes(h);
            prop_assert!((f.norm() - 1.0).abs() < 1e-12);
            prop_assert!(f.dot(&r).abs() < 1e-12);
            prop_assert!((f.perp(&r) - 1.0).abs() < 1e-12);
        }
    }

    #[test]
    fn boundaries_go_where_each_wrap_says() {
        assert_eq!(wrap_pi(PI), PI);
        assert_eq!(wrap_pi(-PI), PI);
        assert_eq!(wrap_pi_keep_minus_pi(-PI), -PI);
        assert_eq!(reduce_wrap_pi(PI), PI);
        assert_eq!(reduce_wrap_pi(-PI), PI);
        assert_eq!(reduce_wrap_pi(0.0), 0.0);
    }
}
