//! Deprojection of depth pixels into a camera-frame point cloud, full
//! frame or restricted to a run-length mask (the fused localization path).
//!
//! Pinhole model, no distortion, for pixel `(u, v)` with raw depth `d`:
//!
//! ```text
//! z = d · scale,   x = (u − cx) · z / fx,   y = (v − cy) · z / fy
//! ```
//!
//! computed as `x = ((u − cx) / fx) · z` with the ray factor `(u − cx)/fx`
//! tabulated once per column and `(v − cy)/fy` once per row. Pixels with
//! `d = 0` (no reading) or `z` outside `[near_m, far_m]` are skipped. Every
//! point keeps its source pixel index `v · width + u` and, when an RGB image
//! is given, its colour.
//!
//! The run-mask path has two kernels with bit-identical results: on an
//! `x86_64` CPU with AVX-512 (F, BW, VL) and BMI2, detected at run time, a
//! colour-free deprojection packs the accepted pixels of every 16 with
//! `compress` instructions (a hole in the depth costs nothing); otherwise
//! spans are cut into stretches of valid depth written with SSE2 block
//! stores.

use crate::error::PclError;
use crate::morph::{
    RunMask, chunk_bits, for_each_bit_run, for_each_run, for_each_run_in, in_range_bits_u16,
};
use langgrasp_core::{CameraIntrinsics, DepthImage, Mask, PointCloud, RgbImage};
use nalgebra::Point3;
use serde::{Deserialize, Serialize};
use std::mem::MaybeUninit;

/// The accepted depth range: a point is kept when `near_m ≤ z ≤ far_m`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DepthRange {
    /// Nearest accepted depth, metres (≥ 0).
    pub near_m: f32,
    /// Farthest accepted depth, metres (≥ `near_m`; may be `+∞`).
    pub far_m: f32,
}

impl Default for DepthRange {
    /// Everything with a reading: `[0, +∞)`.
    fn default() -> Self {
        DepthRange {
            near_m: 0.0,
            far_m: f32::INFINITY,
        }
    }
}

impl DepthRange {
    /// A validated range.
    ///
    /// # Errors
    /// [`PclError::InvalidParameter`] when `near_m` is negative or NaN,
    /// `far_m` is NaN, or `far_m < near_m`.
    pub fn new(near_m: f32, far_m: f32) -> Result<Self, PclError> {
        let r = DepthRange { near_m, far_m };
        r.validate()?;
        Ok(r)
    }

    fn validate(&self) -> Result<(), PclError> {
        if !(self.near_m >= 0.0 && self.near_m.is_finite()) {
            return Err(PclError::param(
                "near_m",
                format!("{} must be finite and non-negative", self.near_m),
            ));
        }
        if self.far_m.is_nan() || self.far_m < self.near_m {
            return Err(PclError::param(
                "far_m",
                format!("{} must be at least near_m = {}", self.far_m, self.near_m),
            ));
        }
        Ok(())
    }

    /// The inclusive range of raw depth units `d ≥ 1` whose `d · scale`
    /// (computed in `f32`, as the deprojection does) lies in the range;
    /// `None` when no unit does.
    fn raw_limits(&self, scale: f32) -> Option<(u16, u16)> {
        let z = |d: u16| f32::from(d) * scale;
        let ok = |d: u16| z(d) >= self.near_m && z(d) <= self.far_m;
        // z(d) is monotone in d: binary-search the first and last accepted unit.
        let first = {
            let (mut lo, mut hi) = (1u32, 65536u32);
            while lo < hi {
                let mid = (lo + hi) / 2;
                if z(mid as u16) >= self.near_m {
                    hi = mid;
                } else {
                    lo = mid + 1;
                }
            }
            lo
        };
        if first > 65535 || !ok(first as u16) {
            return None;
        }
        let last = {
            let (mut lo, mut hi) = (first, 65535u32);
            while lo < hi {
                let mid = (lo + hi).div_ceil(2);
                if z(mid as u16) <= self.far_m {
                    lo = mid;
                } else {
                    hi = mid - 1;
                }
            }
            lo
        };
        Some((first as u16, last as u16))
    }
}

/// Checks the intrinsics and that the depth (and RGB, when given) have
/// their size.
pub(crate) fn check_inputs(
    depth: &DepthImage,
    intrinsics: &CameraIntrinsics,
    rgb: Option<&RgbImage>,
) -> Result<(), PclError> {
    intrinsics
        .validate()
        .map_err(|e| PclError::InvalidIntrinsics {
            reason: match e {
                langgrasp_core::Error::InvalidIntrinsics { reason } => reason,
                other => other.to_string(),
            },
        })?;
    let (w, h) = (intrinsics.width, intrinsics.height);
    if u32::try_from(intrinsics.pixel_count()).is_err() {
        return Err(PclError::param(
            "intrinsics",
            format!("{w}x{h} pixels exceed the u32 pixel-index range"),
        ));
    }
    let check = |what: &'static str, gw: u32, gh: u32| {
        if (gw, gh) == (w, h) {
            Ok(())
        } else {
            Err(PclError::SizeMismatch {
                what,
                expected_width: w,
                expected_height: h,
                got_width: gw,
                got_height: gh,
            })
        }
    };
    check("depth image", depth.width(), depth.height())?;
    if let Some(rgb) = rgb {
        check("rgb image", rgb.width(), rgb.height())?;
    }
    Ok(())
}

pub(crate) fn check_mask(mask: &Mask, intrinsics: &CameraIntrinsics) -> Result<(), PclError> {
    if (mask.width(), mask.height()) != (intrinsics.width, intrinsics.height) {
        return Err(PclError::SizeMismatch {
            what: "mask",
            expected_width: intrinsics.width,
            expected_height: intrinsics.height,
            got_width: mask.width(),
            got_height: mask.height(),
        });
    }
    Ok(())
}

/// A deprojected region: the cloud and, when a target mask was given, the
/// sorted indices of the cloud points whose pixel is inside it.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Deprojected {
    /// Points with pixel indices (and colours when an RGB image was given).
    pub cloud: PointCloud,
    /// Indices into `cloud.points` of the points inside the target mask.
    pub target: Option<Vec<u32>>,
}

/// Fills (or replaces) the colour channel of a cloud from the pixel index
/// each point keeps and the frame's RGB image: what a localizer with
/// `with_colors: true` (or a deprojection given the RGB image) would have
/// written. One 3-byte gather per point.
///
/// # Errors
/// [`PclError::InvalidCloud`] when the cloud has no pixel channel, the
/// channel's length is not the point count, or an index lies outside the
/// image (the cloud is left unchanged).
pub fn fill_colors(cloud: &mut PointCloud, rgb: &RgbImage) -> Result<(), PclError> {
    let Some(pixels) = cloud.pixels.as_ref() else {
        return Err(PclError::InvalidCloud {
            reason: "no pixel channel to take colours from".into(),
        });
    };
    if pixels.len() != cloud.points.len() {
        return Err(PclError::InvalidCloud {
            reason: format!(
                "{} pixel indices for {} points",
                pixels.len(),
                cloud.points.len()
            ),
        });
    }
    let (cols, _) = rgb.as_raw().as_chunks::<3>();
    let colors = pixels
        .iter()
        .map(|&p| cols.get(p as usize).copied())
        .collect::<Option<Vec<[u8; 3]>>>()
        .ok_or_else(|| PclError::InvalidCloud {
            reason: format!(
                "a pixel index lies outside the {}x{} image",
                rgb.width(),
                rgb.height()
            ),
        })?;
    cloud.colors = Some(colors);
    Ok(())
}

/// Deprojects every valid pixel of the frame (row-major order).
///
/// # Errors
/// [`PclError::InvalidIntrinsics`], [`PclError::SizeMismatch`] (depth or RGB
/// not the intrinsics' size), [`PclError::InvalidParameter`] (bad range).
pub fn deproject_full(
    depth: &DepthImage,
    intrinsics: &CameraIntrinsics,
    rgb: Option<&RgbImage>,
    range: DepthRange,
) -> Result<PointCloud, PclError> {
    check_inputs(depth, intrinsics, rgb)?;
    range.validate()?;
    let (w, h) = (intrinsics.width, intrinsics.height);
    let full = RunMask::full(w, h);
    Ok(deproject_spans(depth, intrinsics, rgb, range, &full, None).cloud)
}

/// Deprojects the valid pixels inside a run-length mask (row-major order),
/// flagging those inside `target` when given. This is the second half of
/// the fused localization kernel: the spans come straight from
/// [`crate::morph::dilate_runs`], the dilated image is never materialised.
///
/// # Errors
/// As [`deproject_full`], plus [`PclError::SizeMismatch`] when `runs` or
/// `target` is not the intrinsics' size.
pub fn deproject_runs(
    depth: &DepthImage,
    intrinsics: &CameraIntrinsics,
    rgb: Option<&RgbImage>,
    range: DepthRange,
    runs: &RunMask,
    target: Option<&Mask>,
) -> Result<Deprojected, PclError> {
    check_inputs(depth, intrinsics, rgb)?;
    range.validate()?;
    if (runs.width(), runs.height()) != (intrinsics.width, intrinsics.height) {
        return Err(PclError::SizeMismatch {
            what: "run mask",
            expected_width: intrinsics.width,
            expected_height: intrinsics.height,
            got_width: runs.width(),
            got_height: runs.height(),
        });
    }
    if let Some(t) = target {
        check_mask(t, intrinsics)?;
    }
    Ok(deproject_spans(depth, intrinsics, rgb, range, runs, target))
}

/// Deprojects the pixels of a full-size mask (see [`deproject_runs`]).
///
/// # Errors
/// As [`deproject_runs`].
pub fn deproject_masked(
    depth: &DepthImage,
    intrinsics: &CameraIntrinsics,
    rgb: Option<&RgbImage>,
    range: DepthRange,
    mask: &Mask,
) -> Result<PointCloud, PclError> {
    check_mask(mask, intrinsics)?;
    deproject_runs(
        depth,
        intrinsics,
        rgb,
        range,
        &RunMask::from_mask(mask),
        None,
    )
    .map(|d| d.cloud)
}

/// Deprojects the valid pixels whose point lies inside the axis-aligned box
/// `[lo, hi]` (camera frame, metres), flagging those inside `target`.
///
/// Only the pixel rectangle the box can project into is scanned: for a box
/// in front of the camera (`lo.z > 0`), `u` is bounded by `cx + fx · x / z`
/// over the box's corners, and `v` likewise; a box reaching `z ≤ 0` scans
/// the whole frame.
///
/// # Errors
/// As [`deproject_runs`], plus [`PclError::InvalidParameter`] for a box
/// with non-finite or inverted corners.
#[allow(clippy::too_many_arguments)]
pub fn deproject_in_box(
    depth: &DepthImage,
    intrinsics: &CameraIntrinsics,
    rgb: Option<&RgbImage>,
    range: DepthRange,
    lo: Point3<f32>,
    hi: Point3<f32>,
    target: Option<&Mask>,
) -> Result<Deprojected, PclError> {
    check_inputs(depth, intrinsics, rgb)?;
    range.validate()?;
    if let Some(t) = target {
        check_mask(t, intrinsics)?;
    }
    let finite = lo
        .coords
        .iter()
        .chain(hi.coords.iter())
        .all(|c| c.is_finite());
    if !finite || lo.x > hi.x || lo.y > hi.y || lo.z > hi.z {
        return Err(PclError::param(
            "box",
            format!("corners {lo} .. {hi} must be finite and ordered"),
        ));
    }
    let (w, h) = (intrinsics.width, intrinsics.height);
    let rect = pixel_rect(intrinsics, lo, hi);
    let runs = match rect {
        Some((u0, v0, u1, v1)) => RunMask::rect(w, h, u0, v0, u1, v1),
        None => RunMask::empty(w, h),
    };
    let inside = |x: f32, y: f32, z: f32| {
        (x >= lo.x) & (x <= hi.x) & (y >= lo.y) & (y <= hi.y) & (z >= lo.z) & (z <= hi.z)
    };
    Ok(deproject_spans_where::<_, true>(
        depth, intrinsics, rgb, range, &runs, target, inside,
    ))
}

/// The pixel rectangle `[u0, u1) × [v0, v1)` a box can project into.
fn pixel_rect(
    k: &CameraIntrinsics,
    lo: Point3<f32>,
    hi: Point3<f32>,
) -> Option<(u32, u32, u32, u32)> {
    let (w, h) = (k.width, k.height);
    if hi.z <= 0.0 {
        return None;
    }
    if lo.z <= 0.0 {
        return Some((0, 0, w, h));
    }
    let (zn, zf) = (f64::from(lo.z), f64::from(hi.z));
    let bound = |a: f32, b: f32, f: f64, c: f64, n: u32| {
        let (a, b) = (f64::from(a), f64::from(b));
        let lo = (a / zn).min(a / zf) * f + c;
        let hi = (b / zn).max(b / zf) * f + c;
        // One pixel of slack each side absorbs f32 rounding of the points.
        let l = (lo.floor() - 1.0).clamp(0.0, f64::from(n)) as u32;
        let u = (hi.ceil() + 2.0).clamp(0.0, f64::from(n)) as u32;
        (l, u)
    };
    let (u0, u1) = bound(lo.x, hi.x, k.fx, k.cx, w);
    let (v0, v1) = bound(lo.y, hi.y, k.fy, k.cy, h);
    (u0 < u1 && v0 < v1).then_some((u0, v0, u1, v1))
}

/// The inner loop; inputs already checked.
pub(crate) fn deproject_spans(
    depth: &DepthImage,
    k: &CameraIntrinsics,
    rgb: Option<&RgbImage>,
    range: DepthRange,
    runs: &RunMask,
    target: Option<&Mask>,
) -> Deprojected {
    deproject_spans_where::<_, false>(depth, k, rgb, range, runs, target, |_, _, _| true)
}

/// The inner loop with a point filter; inputs already checked.
#[allow(clippy::too_many_arguments)]
pub(crate) fn deproject_spans_where<F: Fn(f32, f32, f32) -> bool, const FILTER: bool>(
    depth: &DepthImage,
    k: &CameraIntrinsics,
    rgb: Option<&RgbImage>,
    range: DepthRange,
    runs: &RunMask,
    target: Option<&Mask>,
    keep: F,
) -> Deprojected {
    let w = k.width as usize;
    let n_max = runs.count();
    // `BLOCK` spare elements for the block writes of the unfiltered path.
    let cap = if FILTER { n_max } else { n_max + SPARE };
    let points = Vec::with_capacity(cap);
    let pixels = Vec::with_capacity(cap);
    let colors = rgb.map(|_| Vec::with_capacity(n_max));
    let tgt = target.map(|_| Vec::with_capacity(cap));
    let Some((dmin, dmax)) = range.raw_limits(depth.scale_m_per_unit()) else {
        return Deprojected {
            cloud: PointCloud {
                points,
                normals: None,
                colors,
                pixels: Some(pixels),
            },
            target: tgt,
        };
    };
    let scale = depth.scale_m_per_unit();
    let (fx, cx) = (k.fx, k.cx);
    // Column ray factors for the columns the spans cover.
    let (c0, c1) = runs
        .bbox()
        .map_or((0, 0), |b| (b.u_min as usize, b.u_max as usize));
    let data = depth.data();
    let rgb_raw = rgb.map(|i| i.as_raw().as_slice());
    let tmask = target.map(|m| m.data());
    let mut out = Sink {
        points,
        pixels,
        colors,
        target: tgt,
    };
    let lim = Limits {
        dmin,
        span: dmax - dmin,
        scale,
    };
    if !FILTER {
        let rays = RayTable::new(k, c0, c1);
        #[cfg(target_arch = "x86_64")]
        if rgb_raw.is_none() && wide_allowed() {
            let t = tmask.unwrap_or(&[]);
            // SAFETY: `wide::available` just found the CPU features the
            // kernel is compiled for.
            unsafe {
                if tmask.is_some() {
                    wide::spans::<true>(&mut out, runs, data, t, &rays, w, lim, k);
                } else {
                    wide::spans::<false>(&mut out, runs, data, t, &rays, w, lim, k);
                }
            }
            return out.into_deprojected();
        }
        match (rgb_raw, tmask) {
            (Some(raw), Some(m)) => {
                fast_spans::<true, true>(&mut out, runs, data, raw, m, &rays, w, lim, k)
            }
            (Some(raw), None) => {
                fast_spans::<true, false>(&mut out, runs, data, raw, &[], &rays, w, lim, k)
            }
            (None, Some(m)) => {
                fast_spans::<false, true>(&mut out, runs, data, &[], m, &rays, w, lim, k)
            }
            (None, None) => {
                fast_spans::<false, false>(&mut out, runs, data, &[], &[], &rays, w, lim, k)
            }
        }
        return out.into_deprojected();
    }
    let rx: Vec<f32> = (c0..c1).map(|u| ((u as f64 - cx) / fx) as f32).collect();
    // Monomorphise the span loop on which optional channels are filled, so
    // the per-pixel loop carries no channel tests.
    match (rgb_raw, tmask) {
        (Some(raw), Some(m)) => spans_into::<true, true, FILTER>(
            &mut out, runs, data, raw, m, &rx, c0, w, lim, k, &keep,
        ),
        (Some(raw), None) => spans_into::<true, false, FILTER>(
            &mut out,
            runs,
            data,
            raw,
            &[],
            &rx,
            c0,
            w,
            lim,
            k,
            &keep,
        ),
        (None, Some(m)) => spans_into::<false, true, FILTER>(
            &mut out,
            runs,
            data,
            &[],
            m,
            &rx,
            c0,
            w,
            lim,
            k,
            &keep,
        ),
        (None, None) => spans_into::<false, false, FILTER>(
            &mut out,
            runs,
            data,
            &[],
            &[],
            &rx,
            c0,
            w,
            lim,
            k,
            &keep,
        ),
    }
    out.into_deprojected()
}

impl Sink {
    fn into_deprojected(self) -> Deprojected {
        Deprojected {
            cloud: PointCloud {
                points: self.points,
                normals: None,
                colors: self.colors,
                pixels: Some(self.pixels),
            },
            target: self.target,
        }
    }
}

/// The output channels of the span loop.
struct Sink {
    points: Vec<Point3<f32>>,
    pixels: Vec<u32>,
    colors: Option<Vec<[u8; 3]>>,
    target: Option<Vec<u32>>,
}

/// Accepted raw depth units `dmin ..= dmin + span` and metres per unit.
#[derive(Clone, Copy)]
struct Limits {
    dmin: u16,
    span: u16,
    scale: f32,
}

/// Deprojects every span into `out`, one branchless pass per span: each
/// pixel is written at the output cursor `n` (channels pre-sized to the
/// span), and `n` advances only when the pixel is accepted; the channels
/// are then cut back to the accepted count.
#[allow(clippy::too_many_arguments)]
fn spans_into<const COLOR: bool, const TARGET: bool, const FILTER: bool>(
    out: &mut Sink,
    runs: &RunMask,
    data: &[u16],
    raw: &[u8],
    tmask: &[u8],
    rx: &[f32],
    c0: usize,
    w: usize,
    lim: Limits,
    k: &CameraIntrinsics,
    keep: &impl Fn(f32, f32, f32) -> bool,
) {
    for (v, spans) in runs.rows() {
        let ry = ((f64::from(v) - k.cy) / k.fy) as f32;
        let row = v as usize * w;
        for s in spans {
            let (a, b) = (s[0] as usize, s[1] as usize);
            let len = b - a;
            let first = row + a;
            let drow = &data[first..row + b];
            let rxs = &rx[a - c0..b - c0];
            let base = out.points.len();
            if FILTER {
                // Each accepted pixel is written at the output cursor `n` of the
                // channels' spare capacity (reserved up front for the whole run
                // mask, `reserve` here is a no-op check), `n` advancing only
                // when the pixel is accepted: no zero-fill, no per-pixel
                // capacity test, one predictable branch per channel store.
                out.points.reserve(len);
                out.pixels.reserve(len);
                let pts = &mut out.points.spare_capacity_mut()[..len];
                let pxs = &mut out.pixels.spare_capacity_mut()[..len];
                let mut n = 0usize;
                let mut u = first as u32;
                if COLOR && let Some(cv) = out.colors.as_mut() {
                    cv.reserve(len);
                    let cols = &mut cv.spare_capacity_mut()[..len];
                    let rgb = &raw[3 * first..3 * (row + b)];
                    for ((&d, &rxu), c) in drow.iter().zip(rxs).zip(rgb.chunks_exact(3)) {
                        let z = f32::from(d) * lim.scale;
                        let (x, y) = (rxu * z, ry * z);
                        let ok = d.wrapping_sub(lim.dmin) <= lim.span && keep(x, y, z);
                        if let (Some(p), Some(q), Some(cc)) =
                            (pts.get_mut(n), pxs.get_mut(n), cols.get_mut(n))
                        {
                            p.write(Point3::new(x, y, z));
                            q.write(u);
                            cc.write([c[0], c[1], c[2]]);
                        }
                        u += 1;
                        n += usize::from(ok);
                    }
                    // SAFETY: indices `0..n` of the spare capacity were written:
                    // the cursor only passes an index after a store to it.
                    unsafe { cv.set_len(base + n) };
                } else {
                    for (&d, &rxu) in drow.iter().zip(rxs) {
                        let z = f32::from(d) * lim.scale;
                        let (x, y) = (rxu * z, ry * z);
                        let ok = d.wrapping_sub(lim.dmin) <= lim.span && keep(x, y, z);
                        if let (Some(p), Some(q)) = (pts.get_mut(n), pxs.get_mut(n)) {
                            p.write(Point3::new(x, y, z));
                            q.write(u);
                        }
                        u += 1;
                        n += usize::from(ok);
                    }
                }
                // SAFETY: as above, `0..n` of both channels' spare capacity were
                // written (`n ≤ len`, the slices' length).
                unsafe {
                    out.points.set_len(base + n);
                    out.pixels.set_len(base + n);
                }
            }
            if TARGET && let Some(t) = out.target.as_mut() {
                // The accepted pixels of the span are sorted: each run of the
                // target mask inside the span maps to one contiguous range
                // of point indices, found by two binary searches.
                let pix = &out.pixels[base..];
                for_each_run(&tmask[first..row + b], |ms, me| {
                    let lo = pix.partition_point(|&p| (p as usize) < first + ms);
                    let hi = pix.partition_point(|&p| (p as usize) < first + me);
                    t.extend((base + lo) as u32..(base + hi) as u32);
                });
            }
        }
    }
}

/// Elements the unfiltered path may write past a stretch (and source
/// pixels it may read past one): its kernels work in blocks of `BLOCK`, so
/// every channel gets `BLOCK` elements of spare capacity beyond the largest
/// possible output and the ray table `BLOCK` columns of padding.
const BLOCK: usize = 4;

/// Spare capacity of every channel of the unfiltered path: enough for the
/// `BLOCK` writes and for the 16-lane ones of [`wide::spans`].
const SPARE: usize = 16;

/// Reserves `cap` more elements of the points, the pixel indices and (with
/// `with_target`) the target indices, and returns their lengths before the
/// spans are written: the kernels write into the spare capacity from there.
fn reserve_spans(
    points: &mut Vec<Point3<f32>>,
    pixels: &mut Vec<u32>,
    target: &mut Option<Vec<u32>>,
    cap: usize,
    with_target: bool,
) -> (usize, usize, usize) {
    points.reserve(cap);
    pixels.reserve(cap);
    if with_target && let Some(t) = target.as_mut() {
        t.reserve(cap);
    }
    (
        points.len(),
        pixels.len(),
        target.as_ref().map_or(0, Vec::len),
    )
}

/// Sets the lengths of the outputs once a kernel wrote `n` points and pixel
/// indices and (with `with_target`) `nt` target indices past the lengths
/// `starts` that [`reserve_spans`] returned.
///
/// # Safety
/// Those `n` elements of the points' and the pixels' spare capacity, and
/// the `nt` of the target's, must be initialised.
unsafe fn commit_spans(
    points: &mut Vec<Point3<f32>>,
    pixels: &mut Vec<u32>,
    target: &mut Option<Vec<u32>>,
    (n0, x0, t0): (usize, usize, usize),
    n: usize,
    nt: usize,
    with_target: bool,
) {
    // SAFETY: the caller's.
    unsafe {
        points.set_len(n0 + n);
        pixels.set_len(x0 + n);
        if with_target && let Some(t) = target.as_mut() {
            t.set_len(t0 + nt);
        }
    }
}

/// The unfiltered span loop: every span is cut into maximal stretches of
/// accepted depth, found 64 pixels at a time from a validity bit mask, and
/// each stretch is written with exact-size bulk stores into capacity
/// reserved up front for the whole run mask: the points by
/// [`write_points`], the pixel indices and the target indices as counting
/// ranges by [`write_counting`] (both in whole blocks, past the stretch's
/// end into spare capacity that the next stretch overwrites: no per-stretch
/// capacity check or scalar tail), the colours as one copy of the source
/// row. The target indices of a stretch are its overlaps with the target
/// mask's runs of the row: plain index ranges.
#[allow(clippy::too_many_arguments)]
fn fast_spans<const COLOR: bool, const TARGET: bool>(
    out: &mut Sink,
    runs: &RunMask,
    data: &[u16],
    raw: &[u8],
    tmask: &[u8],
    rays: &RayTable,
    w: usize,
    lim: Limits,
    k: &CameraIntrinsics,
) {
    let Sink {
        points,
        pixels,
        colors,
        target,
    } = out;
    let cap = runs.count() + SPARE;
    let (n0, x0, t0) = reserve_spans(points, pixels, target, cap, TARGET);
    let pts = &mut points.spare_capacity_mut()[..cap];
    let pxs = &mut pixels.spare_capacity_mut()[..cap];
    let tgs: &mut [MaybeUninit<u32>] = match target.as_mut() {
        Some(t) if TARGET => &mut t.spare_capacity_mut()[..cap],
        _ => &mut [],
    };
    let cols: &[[u8; 3]] = if COLOR { raw.as_chunks::<3>().0 } else { &[] };
    // Output cursors (relative to `n0` / `t0`).
    let (mut n, mut nt) = (0usize, 0usize);
    let mut mruns: Vec<[usize; 2]> = Vec::new();
    let mut stretches: Vec<[usize; 2]> = Vec::new();
    for (v, spans) in runs.rows() {
        let (Some(first), Some(last)) = (spans.first(), spans.last()) else {
            continue;
        };
        let ry = ((f64::from(v) - k.cy) / k.fy) as f32;
        let row = v as usize * w;
        // Fetch the source pixels of the row after next ahead of time:
        // every row of a region starts in a new page, where the hardware
        // prefetcher would wait for a few misses before streaming.
        {
            let ahead = row + 2 * w;
            let (lo, hi) = (ahead + first[0] as usize, ahead + last[1] as usize);
            prefetch_range(data.get(lo..hi).unwrap_or(&[]));
            if COLOR {
                prefetch_range(raw.get(3 * lo..3 * hi).unwrap_or(&[]));
            }
            if TARGET {
                prefetch_range(tmask.get(lo..hi).unwrap_or(&[]));
            }
        }
        // The row's stretches of accepted depth, `[p0, p1)` as image pixel
        // indices, then each channel in its own tight loop over them.
        stretches.clear();
        for s in spans {
            let (a, b) = (row + s[0] as usize, row + s[1] as usize);
            let n = b - a;
            let bits = |ci: usize| {
                let c0 = a + 64 * ci;
                chunk_bits(data, c0, (n - 64 * ci).min(64), |c| {
                    in_range_bits_u16(c, lim.dmin, lim.span)
                })
            };
            for_each_bit_run(n, bits, |s0, s1| stretches.push([a + s0, a + s1]));
        }
        let col0 = row + rays.c0;
        let mut o = n;
        for &[p0, p1] in &stretches {
            write_points(&mut pts[o..], data, rays, p0, p1, p0 - col0, ry, lim.scale);
            write_counting(&mut pxs[o..], p0 as u32, p1 - p0);
            o += p1 - p0;
        }
        if COLOR && let Some(c) = colors.as_mut() {
            for &[p0, p1] in &stretches {
                c.extend_from_slice(&cols[p0..p1]);
            }
        }
        if TARGET {
            mruns.clear();
            let (lo, hi) = (row + first[0] as usize, row + last[1] as usize);
            for_each_run_in(tmask, lo, hi, |a, b| mruns.push([lo + a, lo + b]));
            // Merge the target runs with the stretches: each overlap is a
            // range of point indices.
            let (mut mi, mut o) = (0usize, n0 + n);
            for &[p0, p1] in &stretches {
                while let Some(&[m0, m1]) = mruns.get(mi) {
                    if m1 <= p0 {
                        mi += 1;
                        continue;
                    }
                    if m0 >= p1 {
                        break;
                    }
                    let (lo, hi) = (m0.max(p0) - p0, m1.min(p1) - p0);
                    write_counting(&mut tgs[nt..], (o + lo) as u32, hi - lo);
                    nt += hi - lo;
                    if m1 > p1 {
                        break;
                    }
                    mi += 1;
                }
                o += p1 - p0;
            }
        }
        n = o;
    }
    // SAFETY: `write_points` and `write_counting` initialised `o .. o + len`
    // of the points' and the pixels' spare capacity for every stretch
    // before the cursor passed it, so `0..n` of both is initialised (and
    // `n ≤ runs.count() < cap`); likewise `0..nt` of the target's (each
    // target range lies inside one stretch, so `nt ≤ n`).
    unsafe { commit_spans(points, pixels, target, (n0, x0, t0), n, nt, TARGET) };
}

/// Writes `start, start + 1, …, start + len − 1` to `dst[..len]`, in whole
/// blocks of `BLOCK` (so up to `BLOCK − 1` elements past `len` too) when
/// `dst` holds them, else element by element.
#[inline(always)]
fn write_counting(dst: &mut [MaybeUninit<u32>], start: u32, len: usize) {
    let blocks = len.div_ceil(BLOCK);
    #[cfg(target_arch = "x86_64")]
    {
        if blocks * BLOCK <= dst.len() {
            use std::arch::x86_64::{
                __m128i, _mm_add_epi32, _mm_set1_epi32, _mm_setr_epi32, _mm_storeu_si128,
            };
            // SAFETY: SSE2 is enabled on every `x86_64` target (the
            // intrinsics are `unsafe` only for their target-feature
            // attribute); the `blocks` unaligned 16-byte stores lie inside
            // `dst` (just checked; `MaybeUninit<u32>` has `u32`'s layout).
            unsafe {
                let mut x = _mm_add_epi32(_mm_set1_epi32(start as i32), _mm_setr_epi32(0, 1, 2, 3));
                let step = _mm_set1_epi32(BLOCK as i32);
                let mut p = dst.as_mut_ptr().cast::<__m128i>();
                for _ in 0..blocks {
                    _mm_storeu_si128(p, x);
                    x = _mm_add_epi32(x, step);
                    p = p.add(1);
                }
            }
            return;
        }
    }
    for (d, i) in dst[..len].iter_mut().zip(start..) {
        d.write(i);
    }
}

/// Hints the cache lines of `s` into the cache (a no-op off `x86_64`).
#[inline(always)]
fn prefetch_range<T>(s: &[T]) {
    #[cfg(target_arch = "x86_64")]
    {
        use std::arch::x86_64::{_MM_HINT_T0, _mm_prefetch};
        let (p, bytes) = (s.as_ptr().cast::<i8>(), std::mem::size_of_val(s));
        for off in (0..bytes).step_by(64) {
            // SAFETY: a prefetch is only a hint; it never faults and the
            // address is inside `s` anyway.
            unsafe { _mm_prefetch::<_MM_HINT_T0>(p.wrapping_add(off)) };
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = s;
}

/// Column ray factors `(u − cx)/fx` for the columns `c0 ..` the spans
/// cover, padded by `BLOCK` columns, plain (`rx`) and interleaved as
/// `[rx, 0, 1]` triples (`rx01`, the multipliers of the SIMD point kernel).
pub(crate) struct RayTable {
    c0: usize,
    rx: Vec<f32>,
    rx01: Vec<f32>,
}

impl RayTable {
    fn new(k: &CameraIntrinsics, c0: usize, c1: usize) -> Self {
        let rx: Vec<f32> = (c0..c1 + BLOCK)
            .map(|u| ((u as f64 - k.cx) / k.fx) as f32)
            .collect();
        let rx01 = rx.iter().flat_map(|&r| [r, 0.0, 1.0]).collect();
        RayTable { c0, rx, rx01 }
    }
}

/// Writes the points of the stretch `[p0, p1)` (image pixel indices; `r`:
/// the ray-table index of `p0`) to `pts[0 .. p1 − p0]`, with exactly the
/// arithmetic `z = d · scale`, `x = rx · z`, `y = ry · z`. May also write
/// up to `BLOCK − 1` elements past the stretch (`pts` must hold them).
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn write_points(
    pts: &mut [MaybeUninit<Point3<f32>>],
    data: &[u16],
    rays: &RayTable,
    p0: usize,
    p1: usize,
    r: usize,
    ry: f32,
    scale: f32,
) {
    let len = p1 - p0;
    #[cfg(target_arch = "x86_64")]
    {
        let blocks = len.div_ceil(BLOCK) * BLOCK;
        if p0 + blocks <= data.len() && 3 * (r + blocks) <= rays.rx01.len() && blocks <= pts.len() {
            // SAFETY: the three bounds just checked cover every read and
            // write of the kernel (whole blocks of `BLOCK` from the starts).
            unsafe { points_sse2(pts, data, &rays.rx01, p0, r, blocks, ry, scale) };
            return;
        }
    }
    for ((q, &d), &rxu) in pts.iter_mut().zip(&data[p0..p1]).zip(&rays.rx[r..r + len]) {
        let z = f32::from(d) * scale;
        q.write(Point3::new(rxu * z, ry * z, z));
    }
}

/// The SSE2 point kernel (SSE2 is part of every `x86_64` target): per block
/// of four pixels, with `z = d · scale` in one register, the twelve output
/// floats are three products `[rx₀, ry, 1, rx₁] · [z₀, z₀, z₀, z₁]`, … of
/// the interleaved ray table (plus `ry` in its zero lanes) and broadcasts
/// of `z`: four shuffles per four points instead of a full transpose.
/// Multiplying by `1` and adding `ry · 0` are exact, so the results are
/// bit-identical to the scalar formula.
///
/// # Safety
/// `data[p0 .. p0 + blocks]`, `rx01[3r .. 3(r + blocks)]` and
/// `pts[.. blocks]` must be in bounds, `blocks` a multiple of `BLOCK`.
#[cfg(target_arch = "x86_64")]
#[allow(clippy::too_many_arguments)]
#[inline(always)]
unsafe fn points_sse2(
    pts: &mut [MaybeUninit<Point3<f32>>],
    data: &[u16],
    rx01: &[f32],
    p0: usize,
    r: usize,
    blocks: usize,
    ry: f32,
    scale: f32,
) {
    use std::arch::x86_64::{
        __m128i, _mm_add_ps, _mm_cvtepi32_ps, _mm_loadl_epi64, _mm_loadu_ps, _mm_mul_ps,
        _mm_set1_ps, _mm_setr_ps, _mm_setzero_si128, _mm_shuffle_ps, _mm_storeu_ps,
        _mm_unpacklo_epi16,
    };
    // `Point3<f32>` is three contiguous `f32`s (`#[repr(C)]` down to an array).
    const _: () = assert!(std::mem::size_of::<Point3<f32>>() == 12);
    const _: () = assert!(std::mem::align_of::<Point3<f32>>() == 4);
    // SAFETY: SSE2 is enabled on every `x86_64` target (the intrinsics
    // are `unsafe` only for their target-feature attribute); all pointer
    // arithmetic and accesses are in bounds by the caller's contract
    // (unaligned loads and stores).
    unsafe {
        let ryv = _mm_set1_ps(ry);
        let a0 = _mm_mul_ps(ryv, _mm_setr_ps(0.0, 1.0, 0.0, 0.0));
        let a1 = _mm_mul_ps(ryv, _mm_setr_ps(1.0, 0.0, 0.0, 1.0));
        let a2 = _mm_mul_ps(ryv, _mm_setr_ps(0.0, 0.0, 1.0, 0.0));
        let sv = _mm_set1_ps(scale);
        let zero = _mm_setzero_si128();
        let mut dp = data.as_ptr().add(p0);
        let mut cp = rx01.as_ptr().add(3 * r);
        let mut o = pts.as_mut_ptr().cast::<f32>();
        for _ in 0..blocks / BLOCK {
            let d = _mm_loadl_epi64(dp.cast::<__m128i>());
            let z = _mm_mul_ps(_mm_cvtepi32_ps(_mm_unpacklo_epi16(d, zero)), sv);
            let m0 = _mm_add_ps(_mm_loadu_ps(cp), a0);
            let m1 = _mm_add_ps(_mm_loadu_ps(cp.add(4)), a1);
            let m2 = _mm_add_ps(_mm_loadu_ps(cp.add(8)), a2);
            _mm_storeu_ps(o, _mm_mul_ps(m0, _mm_shuffle_ps::<0b01_00_00_00>(z, z)));
            _mm_storeu_ps(
                o.add(4),
                _mm_mul_ps(m1, _mm_shuffle_ps::<0b10_10_01_01>(z, z)),
            );
            _mm_storeu_ps(
                o.add(8),
                _mm_mul_ps(m2, _mm_shuffle_ps::<0b11_11_11_10>(z, z)),
            );
            dp = dp.add(BLOCK);
            cp = cp.add(3 * BLOCK);
            o = o.add(3 * BLOCK);
        }
    }
}

#[cfg(test)]
thread_local! {
    /// Set by tests to exercise the portable path on a CPU that has
    /// AVX-512.
    static PORTABLE_ONLY: std::cell::Cell<bool> = const { std::cell::Cell::new(false) };
}

/// Whether the unfiltered, colour-free path may take [`wide::spans`].
#[cfg(target_arch = "x86_64")]
fn wide_allowed() -> bool {
    #[cfg(test)]
    if PORTABLE_ONLY.with(std::cell::Cell::get) {
        return false;
    }
    wide::available()
}

/// The AVX-512 span loop: sixteen pixels at a time, with no stretches. The
/// accepted lanes' `x`, `y`, `z` and pixel indices are packed to the front
/// by `compress` instructions and the points interleaved by two-source
/// permutes, then stored whole at the output cursor, which advances by the
/// number of accepted lanes; the target indices are the ranks of the
/// accepted lanes inside the target mask (`pext` of the target bits by the
/// accepted ones), packed the same way. A hole in the depth costs nothing
/// extra. Same arithmetic as the scalar formula, so bit-identical.
#[cfg(target_arch = "x86_64")]
mod wide {
    use super::{Limits, RayTable, RunMask, SPARE, Sink};
    use langgrasp_core::CameraIntrinsics;
    use std::arch::x86_64::{
        __m512i, _mm_mask_cmpneq_epi8_mask, _mm_maskz_loadu_epi8, _mm_setzero_si128,
        _mm256_mask_cmple_epu16_mask, _mm256_maskz_loadu_epi16, _mm256_set1_epi16,
        _mm256_sub_epi16, _mm512_add_epi32, _mm512_cvtepi32_ps, _mm512_cvtepu16_epi32,
        _mm512_maskz_compress_epi32, _mm512_maskz_compress_ps, _mm512_maskz_loadu_ps,
        _mm512_mul_ps, _mm512_permutex2var_ps, _mm512_set1_epi32, _mm512_set1_ps,
        _mm512_setr_epi32, _mm512_storeu_epi32, _mm512_storeu_ps, _pext_u32,
    };

    /// Whether the CPU has what [`spans`] is compiled for (`std` caches
    /// the answers).
    pub(super) fn available() -> bool {
        std::arch::is_x86_feature_detected!("avx512f")
            && std::arch::is_x86_feature_detected!("avx512bw")
            && std::arch::is_x86_feature_detected!("avx512vl")
            && std::arch::is_x86_feature_detected!("bmi2")
            && std::arch::is_x86_feature_detected!("popcnt")
    }

    /// Lane indices of the two permutes building output vector `q` of a
    /// 16-point block (floats `16q .. 16q + 16` of `x0 y0 z0 x1 …`):
    /// first `x`/`y` from `(xc, yc)`, then `z` from `zc` over the result.
    const fn perm(q: usize) -> ([i32; 16], [i32; 16]) {
        let (mut xy, mut z) = ([0i32; 16], [0i32; 16]);
        let mut l = 0;
        while l < 16 {
            let p = 16 * q + l;
            let (i, c) = ((p / 3) as i32, p % 3);
            xy[l] = if c == 1 { 16 + i } else { i };
            z[l] = if c == 2 { 16 + i } else { l as i32 };
            l += 1;
        }
        (xy, z)
    }
    const PERMS: [([i32; 16], [i32; 16]); 3] = [perm(0), perm(1), perm(2)];

    #[target_feature(enable = "avx512f")]
    fn load_idx(a: &[i32; 16]) -> __m512i {
        _mm512_setr_epi32(
            a[0], a[1], a[2], a[3], a[4], a[5], a[6], a[7], a[8], a[9], a[10], a[11], a[12], a[13],
            a[14], a[15],
        )
    }

    /// # Safety
    /// The CPU must have the features of [`available`]; inputs checked as
    /// for [`super::fast_spans`] (`tmask` the target mask when `TARGET`).
    #[allow(clippy::too_many_arguments)]
    #[target_feature(enable = "avx512f,avx512bw,avx512vl,bmi2,popcnt")]
    pub(super) unsafe fn spans<const TARGET: bool>(
        out: &mut Sink,
        runs: &RunMask,
        data: &[u16],
        tmask: &[u8],
        rays: &RayTable,
        w: usize,
        lim: Limits,
        k: &CameraIntrinsics,
    ) {
        let Sink {
            points,
            pixels,
            target,
            ..
        } = out;
        let cap = runs.count() + SPARE;
        let (n0, x0, t0) = super::reserve_spans(points, pixels, target, cap, TARGET);
        let tgs = match target.as_mut() {
            Some(t) if TARGET => t.spare_capacity_mut()[..cap].as_mut_ptr().cast::<i32>(),
            _ => std::ptr::null_mut(),
        };
        let pts = points.spare_capacity_mut()[..cap]
            .as_mut_ptr()
            .cast::<f32>();
        let pxs = pixels.spare_capacity_mut()[..cap]
            .as_mut_ptr()
            .cast::<i32>();
        let idx: [(__m512i, __m512i); 3] = [
            (load_idx(&PERMS[0].0), load_idx(&PERMS[0].1)),
            (load_idx(&PERMS[1].0), load_idx(&PERMS[1].1)),
            (load_idx(&PERMS[2].0), load_idx(&PERMS[2].1)),
        ];
        let iota = _mm512_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15);
        let (dmin, span) = (
            _mm256_set1_epi16(lim.dmin as i16),
            _mm256_set1_epi16(lim.span as i16),
        );
        let sv = _mm512_set1_ps(lim.scale);
        let zero8 = _mm_setzero_si128();
        // Output cursors (relative to `n0` / `t0`).
        let (mut n, mut nt) = (0usize, 0usize);
        for (v, row_spans) in runs.rows() {
            let ry = _mm512_set1_ps(((f64::from(v) - k.cy) / k.fy) as f32);
            let row = v as usize * w;
            for s in row_spans {
                let (a, b) = (row + s[0] as usize, row + s[1] as usize);
                let mut j = a;
                while j < b {
                    let len = (b - j).min(16);
                    let lm = (u32::MAX >> (32 - len)) as u16;
                    // SAFETY: every access is a masked load of lanes
                    // `0..len` (inside `data`, `rays.rx` and `tmask`: the
                    // spans lie in the image and the ray table covers their
                    // columns) or a store of 16 lanes at a cursor below
                    // `runs.count()` into capacity `runs.count() + SPARE`.
                    unsafe {
                        let d = _mm256_maskz_loadu_epi16(lm, data.as_ptr().add(j).cast::<i16>());
                        let ok = _mm256_mask_cmple_epu16_mask(lm, _mm256_sub_epi16(d, dmin), span);
                        let z = _mm512_mul_ps(_mm512_cvtepi32_ps(_mm512_cvtepu16_epi32(d)), sv);
                        let rx = _mm512_maskz_loadu_ps(lm, rays.rx.as_ptr().add(j - row - rays.c0));
                        let x = _mm512_maskz_compress_ps(ok, _mm512_mul_ps(rx, z));
                        let y = _mm512_maskz_compress_ps(ok, _mm512_mul_ps(ry, z));
                        let z = _mm512_maskz_compress_ps(ok, z);
                        let o = pts.add(3 * n);
                        for (q, (ixy, iz)) in idx.iter().enumerate() {
                            let t = _mm512_permutex2var_ps(x, *ixy, y);
                            _mm512_storeu_ps(o.add(16 * q), _mm512_permutex2var_ps(t, *iz, z));
                        }
                        let px = _mm512_add_epi32(_mm512_set1_epi32(j as i32), iota);
                        _mm512_storeu_epi32(pxs.add(n), _mm512_maskz_compress_epi32(ok, px));
                        if TARGET {
                            let m = _mm_maskz_loadu_epi8(lm, tmask.as_ptr().add(j).cast::<i8>());
                            let inside = _mm_mask_cmpneq_epi8_mask(ok, m, zero8);
                            let ranks = _pext_u32(u32::from(inside), u32::from(ok)) as u16;
                            let base = _mm512_add_epi32(_mm512_set1_epi32((n0 + n) as i32), iota);
                            _mm512_storeu_epi32(
                                tgs.add(nt),
                                _mm512_maskz_compress_epi32(ranks, base),
                            );
                            nt += ranks.count_ones() as usize;
                        }
                        n += ok.count_ones() as usize;
                    }
                    j += 16;
                }
            }
        }
        // SAFETY: every accepted lane was stored below the cursor before it
        // advanced past it, so `0..n` of the points' and pixels' spare
        // capacity (and `0..nt` of the target's, `nt ≤ n`) is initialised.
        unsafe { super::commit_spans(points, pixels, target, (n0, x0, t0), n, nt, TARGET) };
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The unfiltered fast paths (the AVX-512 one where the CPU has it, and
    /// the portable one: stretches, block writes, SIMD kernel, run merge
    /// for the target) give bit for bit what the per-pixel cursor loop of
    /// the filtered path gives with a filter that keeps everything, on
    /// random frames whose spans reach the last pixels of the image.
    #[test]
    fn fast_path_matches_the_pixel_loop() {
        for portable in [false, true] {
            PORTABLE_ONLY.with(|p| p.set(portable));
            fast_path_matches_the_pixel_loop_once();
        }
        PORTABLE_ONLY.with(|p| p.set(false));
    }

    fn fast_path_matches_the_pixel_loop_once() {
        let mut s = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            s
        };
        for (w, h) in [(1u32, 1u32), (7, 5), (64, 3), (131, 9)] {
            let k = CameraIntrinsics::new(w, h, 50.0, 51.0, w as f64 / 2.0, h as f64 / 2.0)
                .expect("intrinsics");
            for _ in 0..25 {
                let n = (w * h) as usize;
                let data: Vec<u16> = (0..n)
                    .map(|_| match next() % 5 {
                        0 => 0,
                        _ => (next() % 3000) as u16,
                    })
                    .collect();
                let depth = DepthImage::new(w, h, data, 0.001).expect("depth");
                let raw: Vec<u8> = (0..3 * n).map(|_| next() as u8).collect();
                let rgb = RgbImage::from_raw(w, h, raw).expect("rgb");
                let region = Mask::from_fn(w, h, |_, _| next() % 4 != 0);
                let target = Mask::from_fn(w, h, |_, _| next() % 3 == 0);
                let runs = RunMask::from_mask(&region);
                let range = match next() % 3 {
                    0 => DepthRange::default(),
                    1 => DepthRange::new(0.5, 2.0).expect("range"),
                    _ => DepthRange::new(3.5, 4.0).expect("range"),
                };
                for (c, t) in [
                    (None, None),
                    (None, Some(&target)),
                    (Some(&rgb), None),
                    (Some(&rgb), Some(&target)),
                ] {
                    let fast = deproject_spans(&depth, &k, c, range, &runs, t);
                    let slow = deproject_spans_where::<_, true>(
                        &depth,
                        &k,
                        c,
                        range,
                        &runs,
                        t,
                        |_, _, _| true,
                    );
                    assert_eq!(fast.cloud.pixels, slow.cloud.pixels);
                    assert_eq!(fast.cloud.colors, slow.cloud.colors);
                    assert_eq!(fast.target, slow.target);
                    let bits = |c: &PointCloud| -> Vec<[u32; 3]> {
                        c.points
                            .iter()
                            .map(|p| [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()])
                            .collect()
                    };
                    assert_eq!(bits(&fast.cloud), bits(&slow.cloud));
                }
            }
        }
    }
}
