//! The per-frame feature vector of `docs/features.md`: structure tensor, Radon and Laws' masks
//! over a grid of overlapping windows.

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
}
