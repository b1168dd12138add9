//! The reusable per-thread workspace that holds every buffer, and [`extract`].

use super::laws::LawsStage;
use super::radon::RadonStage;
use super::tensor::TensorStage;
use super::windows::Windows;
use super::FeatureSpec;
use crate::error::{Error, Result};
use crate::image::GrayFrame;

/// One family of features, for timing or partial extraction.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Family {
    /// Structure-tensor orientation histogram.
    Tensor,
    /// Radon projection maxima.
    Radon,
    /// Laws' texture energy.
    Laws,
}

/// Every buffer the extractor needs for one spec: build once, reuse for every frame.
#[derive(Clone, Debug)]
pub struct Workspace {
    spec: FeatureSpec,
    windows: Windows,
    /// The frame as `f32`, padded by one pixel on every side (reflect-101).
    pad: Vec<f32>,
    tensor: TensorStage,
    radon: RadonStage,
    laws: LawsStage,
}

impl Workspace {
    /// A workspace for `spec` (validated first).
    ///
    /// ```
    /// use sudav::features::{FeatureSpec, Workspace};
    /// let ws = Workspace::new(&FeatureSpec::default()).unwrap();
    /// assert_eq!(ws.spec().len(), 2646);
    /// ```
    pub fn new(spec: &FeatureSpec) -> Result<Self> {
        spec.validate()?;
        let windows = Windows::new(spec);
        let cells = windows.cells();
        Ok(Workspace {
            tensor: TensorStage::new(
                spec.width,
                spec.height,
                spec.tensor_bins,
                spec.tensor_neighbourhood,
                &windows,
            ),
            radon: RadonStage::new(&windows, spec.radon_angles, spec.radon_bins),
            laws: LawsStage::new(spec.width, spec.height, cells),
            pad: vec![0.0; (spec.width + 2) * (spec.height + 2)],
            spec: spec.clone(),
            windows,
        })
    }

    /// The spec this workspace computes.
    pub fn spec(&self) -> &FeatureSpec {
        &self.spec
    }

    /// The window grid.
    pub fn windows(&self) -> &Windows {
        &self.windows
    }

    /// Multiply-adds per window of the Radon map (a measure of its cost).
    pub fn radon_entries(&self) -> usize {
        self.radon.entries()
    }

    /// Computes the whole feature vector of `frame` into `out` (`spec.len()` values).
    pub fn extract(&mut self, frame: &GrayFrame, out: &mut [f32]) -> Result<()> {
        self.compute(frame, out, [true, true, true])
    }

    /// Computes only one family into its places in `out` (the other places are left as they are).
    pub fn extract_family(
        &mut self,
        frame: &GrayFrame,
        family: Family,
        out: &mut [f32],
    ) -> Result<()> {
        let which = match family {
            Family::Tensor => [true, false, false],
            Family::Radon => [false, true, false],
            Family::Laws => [false, false, true],
        };
        self.compute(frame, out, which)
    }

    fn compute(&mut self, frame: &GrayFrame, out: &mut [f32], which: [bool; 3]) -> Result<()> {
        if frame.width != self.spec.width
            || frame.height != self.spec.height
            || frame.data.len() != frame.width * frame.height
        {
            return Err(Error::invalid(
                "frame size",
                format!(
                    "{} x {} ({} bytes), the feature spec needs {} x {} (convert with image::convert)",
                    frame.width,
                    frame.height,
                    frame.data.len(),
                    self.spec.width,
                    self.spec.height
                ),
            ));
        }
        if out.len() != self.spec.len() {
            return Err(Error::invalid(
                "feature output length",
                format!("{} (the spec has {})", out.len(), self.spec.len()),
            ));
        }
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
                // SAFETY: the CPU supports AVX2 and FMA, checked just above.
                unsafe { self.compute_avx2(frame, out, which) };
                return Ok(());
            }
        }
        self.compute_inner::<false>(frame, out, which);
        Ok(())
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn compute_avx2(&mut self, frame: &GrayFrame, out: &mut [f32], which: [bool; 3]) {
        self.compute_inner::<true>(frame, out, which);
    }

    #[inline(always)]
    fn compute_inner<const FMA: bool>(
        &mut self,
        frame: &GrayFrame,
        out: &mut [f32],
        which: [bool; 3],
    ) {
        self.load(frame);
        let stride = self.spec.per_window();
        if which[0] {
            self.tensor.run(
                &self.pad,
                &self.windows,
                out,
                stride,
                self.spec.tensor_offset(),
            );
        }
        if which[1] {
            self.radon.run::<FMA>(
                &self.pad,
                self.spec.width,
                &self.windows,
                out,
                stride,
                self.spec.radon_offset(),
            );
        }
        if which[2] && self.spec.laws {
            self.laws.run(
                &self.pad,
                &self.windows,
                out,
                stride,
                self.spec.laws_offset(),
            );
        }
    }

    /// Converts the frame to `f32` in `[0, 1]` and pads it by one pixel (reflect-101).
    #[inline(always)]
    fn load(&mut self, frame: &GrayFrame) {
        let (w, h) = (self.spec.width, self.spec.height);
        let pw = w + 2;
        for y in 0..h {
            let src = &frame.data[y * w..(y + 1) * w];
            let dst = &mut self.pad[(y + 1) * pw..(y + 2) * pw];
            for (d, &s) in dst[1..=w].iter_mut().zip(src) {
                *d = s as f32 / 255.0;
            }
            dst[0] = dst[2];
            dst[w + 1] = dst[w - 1];
        }
        let (top, rest) = self.pad.split_at_mut(pw);
        top.copy_from_slice(&rest[pw..2 * pw]);
        let last = (h + 1) * pw;
        let (body, bottom) = self.pad.split_at_mut(last);
        bottom.copy_from_slice(&body[(h - 1) * pw..h * pw]);
    }
}

/// Computes the feature vector of a frame of the spec's size into `out`, allocating nothing.
///
/// ```
/// use sudav::features::{extract, FeatureSpec, Workspace};
/// use sudav::image::GrayFrame;
/// let spec = FeatureSpec::default();
/// let mut ws = Workspace::new(&spec).unwrap();
/// let frame = GrayFrame { width: 320, height: 240, data: vec![128; 320 * 240] };
/// let mut out = vec![0.0f32; spec.len()];
/// extract(&mut ws, &frame, &mut out).unwrap();
/// // A constant image: no gradient, so no tensor energy.
/// assert!(out[..15].iter().all(|&v| v == 0.0));
/// ```
pub fn extract(ws: &mut Workspace, frame: &GrayFrame, out: &mut [f32]) -> Result<()> {
    ws.extract(frame, out)
}
