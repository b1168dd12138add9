//! The per-frame feature vector of `docs/features.md`: structure tensor, Radon and Laws' masks
//! over a grid of overlapping windows.

pub mod batch;
pub mod cache;
pub mod laws;
pub mod radon;
pub mod synth;
pub mod tensor;
pub mod windows;
pub mod workspace;

pub use batch::{extract_frames, extract_paths, FeatureMatrix};
pub use workspace::{extract, Family, Workspace};

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};

/// Every parameter of the feature vector, recorded in each model so it is never fed other features.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FeatureSpec {
    /// Frame width after conversion, pixels.
    pub width: usize,
    /// Frame height after conversion, pixels.
    pub height: usize,
    /// Windows per row and per column (`grid x grid` windows).
    pub grid: usize,
    /// Window overlap as a fraction of the window (0.5: stride is half a window).
    pub overlap: f64,
    /// Orientation bins of the structure-tensor histogram over `[0, pi)`.
    pub tensor_bins: usize,
    /// Side of the box filter that averages the tensor entries, pixels (odd).
    pub tensor_neighbourhood: usize,
    /// Number of Radon angles `theta_k = k * 180 / radon_angles` degrees.
    pub radon_angles: usize,
    /// Contiguous column bins of each Radon projection.
    pub radon_bins: usize,
    /// Whether the nine Laws' 3 x 3 masks are included.
    pub laws: bool,
}

impl Default for FeatureSpec {
    fn default() -> Self {
        FeatureSpec {
            width: 320,
            height: 240,
            grid: 7,
            overlap: 0.5,
            tensor_bins: 15,
            tensor_neighbourhood: 7,
            radon_angles: 15,
            radon_bins: 15,
            laws: true,
        }
    }
}

impl FeatureSpec {
    /// Values per window: tensor bins, two per Radon angle, nine Laws' masks.
    pub fn per_window(&self) -> usize {
        self.tensor_bins + 2 * self.radon_angles + if self.laws { 9 } else { 0 }
    }

    /// Values per frame (2646 for the default spec).
    pub fn len(&self) -> usize {
        self.grid * self.grid * self.per_window()
    }

    /// Whether the vector is empty (never for a valid spec).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Offset of the tensor bins inside one window's values.
    pub fn tensor_offset(&self) -> usize {
        0
    }

    /// Offset of the Radon values (`max, second` per angle) inside one window's values.
    pub fn radon_offset(&self) -> usize {
        self.tensor_bins
    }

    /// Offset of the nine Laws values inside one window's values.
    pub fn laws_offset(&self) -> usize {
        self.tensor_bins + 2 * self.radon_angles
    }

    /// Checks that every parameter makes sense, naming the first one that does not.
    ///
    /// ```
    /// use sudav::features::FeatureSpec;
    /// assert!(FeatureSpec::default().validate().is_ok());
    /// assert!(FeatureSpec { grid: 0, ..FeatureSpec::default() }.validate().is_err());
    /// ```
    pub fn validate(&self) -> Result<()> {
        let bad = |what: &str, reason: String| {
            Err(Error::invalid(format!("feature spec {what}"), reason))
        };
        if self.width < 8 || self.height < 8 || self.width > 8192 || self.height > 8192 {
            return bad(
                "size",
                format!(
                    "{} x {} (each side must be 8 ..= 8192)",
                    self.width, self.height
                ),
            );
        }
        if self.grid == 0 || self.grid > 64 {
            return bad("grid", format!("{} (must be 1 ..= 64)", self.grid));
        }
        if !(0.0..=0.9).contains(&self.overlap) {
            return bad("overlap", format!("{} (must be 0 ..= 0.9)", self.overlap));
        }
        if self.tensor_bins == 0 || self.tensor_bins > 360 {
            return bad(
                "tensor_bins",
                format!("{} (must be 1 ..= 360)", self.tensor_bins),
            );
        }
        if self.tensor_neighbourhood.is_multiple_of(2)
            || self.tensor_neighbourhood / 2 >= self.width.min(self.height)
        {
            return bad(
                "tensor_neighbourhood",
                format!(
                    "{} (must be odd and smaller than twice the frame side)",
                    self.tensor_neighbourhood
                ),
            );
        }
        if self.radon_angles == 0 || self.radon_angles > 360 {
            return bad(
                "radon_angles",
                format!("{} (must be 1 ..= 360)", self.radon_angles),
            );
        }
        let win = windows::Windows::new(self);
        let (mut min_w, mut min_h) = (usize::MAX, usize::MAX);
        for w in &win.windows {
            min_w = min_w.min(w.width());
            min_h = min_h.min(w.height());
        }
        if min_w < 2 || min_h < 2 {
            return bad(
                "grid",
                format!(
                    "{} gives windows of {min_w} x {min_h} pixels (need at least 2 x 2)",
                    self.grid
                ),
            );
        }
        if self.radon_bins < 2 || self.radon_bins > min_w {
            return bad(
                "radon_bins",
                format!(
                    "{} (must be 2 ..= the window width {min_w})",
                    self.radon_bins
                ),
            );
        }
        Ok(())
    }
}
