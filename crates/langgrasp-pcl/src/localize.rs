//! The point cloud localization strategies of the paper's Table 4, the one
//! its code really uses, and ours.
//!
//! | localizer | region (grasps sampled here) | context (collision checks) |
//! |---|---|---|
//! | [`GlobalLocalizer`] | the whole scene | the region |
//! | [`MaskLocalizer`] | the mask's pixels (ref. \[1\]) | the region |
//! | [`ExpansionLocalizer`] | the dilated mask (the paper, eq. 0) | the region |
//! | [`BoxLocalizer`] | scene points in the mask points' 3-D box + margin | the region |
//! | [`SceneContextLocalizer`] | the dilated mask | the scene near the region |
//!
//! Every localizer fills [`Localization::target`] with the sorted indices of
//! the region points whose pixel is inside the *undilated* mask: grasps
//! must close on those. An empty mask, or a mask with no valid depth, gives
//! an `Ok` localization with an empty region (and an empty target); a mask
//! or depth image of the wrong size is a [`langgrasp_core::Error::SizeMismatch`].
//!
//! The clouds always keep each point's source pixel index; colours are
//! opt-in (`with_colors`, default off), since grasp detection never reads
//! them: [`crate::fill_colors`] adds them afterwards from the pixel indices
//! and the frame's RGB image, bit for bit what `with_colors: true` gives.

use crate::deproject::{
    Deprojected, DepthRange, check_inputs, check_mask, deproject_in_box, deproject_spans,
};
use crate::error::PclError;
use crate::morph::{KernelShape, RunMask, StructuringElement, dilate_runs_in, fast_bbox};
use langgrasp_core::{Localization, Localizer, Mask, PointCloud, Result, RgbImage, RgbdFrame};
use nalgebra::Vector3;

fn check(frame: &RgbdFrame, mask: &Mask) -> Result<(), PclError> {
    check_inputs(&frame.depth, &frame.intrinsics, Some(&frame.rgb))?;
    check_mask(mask, &frame.intrinsics)
}

fn into_localization(d: Deprojected, context: Option<PointCloud>) -> Localization {
    Localization {
        region: d.cloud,
        context,
        target: Some(d.target.unwrap_or_default()),
    }
}

/// The frame's RGB image when colours are asked for.
fn colors_of(frame: &RgbdFrame, with_colors: bool) -> Option<&RgbImage> {
    with_colors.then_some(&frame.rgb)
}

fn deproject_frame(
    frame: &RgbdFrame,
    range: DepthRange,
    runs: &RunMask,
    mask: &Mask,
    with_colors: bool,
) -> Deprojected {
    deproject_spans(
        &frame.depth,
        &frame.intrinsics,
        colors_of(frame, with_colors),
        range,
        runs,
        Some(mask),
    )
}

/// `with_colors` builders (see the field of the same name).
macro_rules! color_builder {
    ($($t:ty),*) => {$(
        impl $t {
            /// Sets [`Self::with_colors`]: whether the clouds carry colours.
            #[must_use]
            pub fn with_colors(mut self, on: bool) -> Self {
                self.with_colors = on;
                self
            }
        }
    )*};
}
color_builder!(
    GlobalLocalizer,
    MaskLocalizer,
    ExpansionLocalizer,
    BoxLocalizer,
    SceneContextLocalizer
);

/// No localization: the region is every valid pixel of the frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct GlobalLocalizer {
    /// Accepted depth range.
    pub range: DepthRange,
    /// Whether the clouds carry per-point colours from the frame's RGB
    /// image (default `false`: nothing downstream of localization reads
    /// them, and they cost a 3-byte copy per point; the pixel indices the
    /// clouds always keep recover them later with [`crate::fill_colors`]).
    pub with_colors: bool,
}

impl Localizer for GlobalLocalizer {
    fn name(&self) -> &str {
        "global"
    }
    fn localize(&self, frame: &RgbdFrame, mask: &Mask) -> Result<Localization> {
        check(frame, mask)?;
        let k = &frame.intrinsics;
        let runs = RunMask::full(k.width, k.height);
        Ok(into_localization(
            deproject_frame(frame, self.range, &runs, mask, self.with_colors),
            None,
        ))
    }
}

/// The mask's pixels only (the baseline of the paper's ref. \[1\]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MaskLocalizer {
    /// Accepted depth range.
    pub range: DepthRange,
    /// Whether the clouds carry per-point colours from the frame's RGB
    /// image (default `false`: nothing downstream of localization reads
    /// them, and they cost a 3-byte copy per point; the pixel indices the
    /// clouds always keep recover them later with [`crate::fill_colors`]).
    pub with_colors: bool,
}

impl Localizer for MaskLocalizer {
    fn name(&self) -> &str {
        "mask"
    }
    fn localize(&self, frame: &RgbdFrame, mask: &Mask) -> Result<Localization> {
        check(frame, mask)?;
        let runs = RunMask::from_mask(mask);
        Ok(into_localization(
            deproject_frame(frame, self.range, &runs, mask, self.with_colors),
            None,
        ))
    }
}

/// The paper's method: the mask dilated by a structuring element (eq. 0),
/// deprojected straight from the dilation's runs (the fused kernel of
/// [`crate::morph`] and [`crate::deproject`]).
#[derive(Debug, Clone, PartialEq)]
pub struct ExpansionLocalizer {
    /// The structuring element (default: OpenCV's 15 × 15 ellipse, as in
    /// the paper's code).
    pub element: StructuringElement,
    /// Accepted depth range.
    pub range: DepthRange,
    /// Whether the clouds carry per-point colours from the frame's RGB
    /// image (default `false`: nothing downstream of localization reads
    /// them, and they cost a 3-byte copy per point; the pixel indices the
    /// clouds always keep recover them later with [`crate::fill_colors`]).
    pub with_colors: bool,
}

impl Default for ExpansionLocalizer {
    fn default() -> Self {
        ExpansionLocalizer {
            element: default_element(),
            range: DepthRange::default(),
            with_colors: false,
        }
    }
}

fn default_element() -> StructuringElement {
    StructuringElement::build(KernelShape::Ellipse, 15)
}

impl ExpansionLocalizer {
    /// An expansion localizer with the given structuring element.
    pub fn new(element: StructuringElement) -> Self {
        ExpansionLocalizer {
            element,
            range: DepthRange::default(),
            with_colors: false,
        }
    }
}

/// Dilates and deprojects in one pass; inputs already checked.
fn expand(
    frame: &RgbdFrame,
    mask: &Mask,
    se: &StructuringElement,
    range: DepthRange,
    with_colors: bool,
) -> Deprojected {
    let k = &frame.intrinsics;
    let runs = match fast_bbox(mask) {
        Some(bb) => dilate_runs_in(mask, bb, se),
        None => RunMask::empty(k.width, k.height),
    };
    deproject_frame(frame, range, &runs, mask, with_colors)
}

impl Localizer for ExpansionLocalizer {
    fn name(&self) -> &str {
        "expansion"
    }
    fn localize(&self, frame: &RgbdFrame, mask: &Mask) -> Result<Localization> {
        check(frame, mask)?;
        Ok(into_localization(
            expand(frame, mask, &self.element, self.range, self.with_colors),
            None,
        ))
    }
}

/// Every scene point inside the 3-D axis-aligned bounding box of the mask's
/// points, grown by a margin on every side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxLocalizer {
    /// Margin added on every side of the box, metres (default 0.02).
    pub margin_m: f32,
    /// Accepted depth range.
    pub range: DepthRange,
    /// Whether the clouds carry per-point colours from the frame's RGB
    /// image (default `false`: nothing downstream of localization reads
    /// them, and they cost a 3-byte copy per point; the pixel indices the
    /// clouds always keep recover them later with [`crate::fill_colors`]).
    pub with_colors: bool,
}

impl Default for BoxLocalizer {
    fn default() -> Self {
        BoxLocalizer {
            margin_m: 0.02,
            range: DepthRange::default(),
            with_colors: false,
        }
    }
}

impl Localizer for BoxLocalizer {
    fn name(&self) -> &str {
        "box"
    }
    fn localize(&self, frame: &RgbdFrame, mask: &Mask) -> Result<Localization> {
        check(frame, mask)?;
        if !(self.margin_m.is_finite() && self.margin_m >= 0.0) {
            return Err(PclError::param(
                "margin_m",
                format!("{} must be finite and non-negative", self.margin_m),
            )
            .into());
        }
        let k = &frame.intrinsics;
        let mask_cloud = deproject_spans(
            &frame.depth,
            k,
            None,
            self.range,
            &RunMask::from_mask(mask),
            None,
        );
        let Some((lo, hi)) = mask_cloud.cloud.bounds() else {
            return Ok(into_localization(
                Deprojected::default().with_channels(self.with_colors),
                None,
            ));
        };
        let m = Vector3::repeat(self.margin_m);
        let d = deproject_in_box(
            &frame.depth,
            k,
            colors_of(frame, self.with_colors),
            self.range,
            lo - m,
            hi + m,
            Some(mask),
        )?;
        Ok(into_localization(d, None))
    }
}

/// Ours: the region is the paper's expansion region (for grasp sampling),
/// the context is the whole scene within `context_radius_m` of the
/// region's bounds (for collision checks), so a grasp that would hit a
/// neighbouring object the dilation left out is still rejected, and
/// everything in front of those bounds toward the camera (camera-frame
/// `z` from the range's `near_m`), so a detector can tell the space a hand
/// would sweep through that something nearer hides (under a cabinet's
/// board seen from above) from space it saw to be free.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneContextLocalizer {
    /// The structuring element of the region (default 15 × 15 ellipse).
    pub element: StructuringElement,
    /// How far around the region's 3-D bounds the context reaches, metres
    /// (default 0.10: the reach of a parallel gripper around a grasp point).
    pub context_radius_m: f32,
    /// Accepted depth range.
    pub range: DepthRange,
    /// Whether the clouds carry per-point colours from the frame's RGB
    /// image (default `false`: nothing downstream of localization reads
    /// them, and they cost a 3-byte copy per point; the pixel indices the
    /// clouds always keep recover them later with [`crate::fill_colors`]).
    pub with_colors: bool,
}

impl Default for SceneContextLocalizer {
    fn default() -> Self {
        SceneContextLocalizer {
            element: default_element(),
            context_radius_m: 0.10,
            range: DepthRange::default(),
            with_colors: false,
        }
    }
}

impl Localizer for SceneContextLocalizer {
    fn name(&self) -> &str {
        "scene-context"
    }
    fn localize(&self, frame: &RgbdFrame, mask: &Mask) -> Result<Localization> {
        check(frame, mask)?;
        if !(self.context_radius_m.is_finite() && self.context_radius_m >= 0.0) {
            return Err(PclError::param(
                "context_radius_m",
                format!("{} must be finite and non-negative", self.context_radius_m),
            )
            .into());
        }
        let region = expand(frame, mask, &self.element, self.range, self.with_colors);
        let Some((lo, hi)) = region.cloud.bounds() else {
            let empty = Deprojected::default().with_channels(self.with_colors).cloud;
            return Ok(into_localization(region, Some(empty)));
        };
        let m = Vector3::repeat(self.context_radius_m);
        // and all in front of that box toward the camera: what hides the
        // space the hand moves through (the board above a cabinet's
        // compartment, seen from above, hides the ceiling under it)
        let mut near = lo - m;
        near.z = near.z.min(self.range.near_m);
        let ctx = deproject_in_box(
            &frame.depth,
            &frame.intrinsics,
            colors_of(frame, self.with_colors),
            self.range,
            near,
            hi + m,
            None,
        )?;
        Ok(into_localization(region, Some(ctx.cloud)))
    }
}

impl Deprojected {
    /// An empty result with the channels every localizer fills (pixels,
    /// and colours when asked for).
    fn with_channels(mut self, with_colors: bool) -> Self {
        self.cloud.pixels.get_or_insert_with(Vec::new);
        if with_colors {
            self.cloud.colors.get_or_insert_with(Vec::new);
        }
        self
    }
}
