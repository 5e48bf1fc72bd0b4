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

use crate::error::PclError;
use crate::morph::{RunMask, for_each_run};
use langgrasp_core::{CameraIntrinsics, DepthImage, Mask, PointCloud, RgbImage};
use nalgebra::Point3;
use serde::{Deserialize, Serialize};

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
    let points = Vec::with_capacity(n_max);
    let pixels = Vec::with_capacity(n_max);
    let colors = rgb.map(|_| Vec::with_capacity(n_max));
    let tgt = target.map(|_| Vec::with_capacity(n_max));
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
    let rx: Vec<f32> = (c0..c1).map(|u| ((u as f64 - cx) / fx) as f32).collect();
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
    let Sink {
        points,
        pixels,
        colors,
        target: tgt,
        ..
    } = out;
    Deprojected {
        cloud: PointCloud {
            points,
            normals: None,
            colors,
            pixels: Some(pixels),
        },
        target: tgt,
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
            } else {
                fast_span(out, drow, rxs, raw, first, ry, lim, COLOR);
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

/// One span of the unfiltered path: the span is cut into maximal stretches
/// of accepted depth (a scan of the raw units alone), and each stretch is
/// deprojected with exact-size `extend`s (no cursor, no per-pixel branch or
/// capacity test: straight-line, vectorisable stores), its pixel indices
/// being a plain counting range.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn fast_span(
    out: &mut Sink,
    drow: &[u16],
    rxs: &[f32],
    raw: &[u8],
    first: usize,
    ry: f32,
    lim: Limits,
    color: bool,
) {
    let mut i = 0usize;
    while i < drow.len() {
        let s0 = i + first_where(drow.get(i..).unwrap_or(&[]), lim, true);
        let s1 = s0 + first_where(drow.get(s0..).unwrap_or(&[]), lim, false);
        i = s1 + 1;
        if s0 >= s1 {
            continue;
        }
        let (Some(ds), Some(rs)) = (drow.get(s0..s1), rxs.get(s0..s1)) else {
            return;
        };
        out.points.extend(ds.iter().zip(rs).map(|(&d, &r)| {
            let z = f32::from(d) * lim.scale;
            Point3::new(r * z, ry * z, z)
        }));
        let p0 = (first + s0) as u32;
        out.pixels.extend(p0..p0 + (s1 - s0) as u32);
        if color
            && let (Some(c), Some(px)) = (
                out.colors.as_mut(),
                raw.get(3 * (first + s0)..3 * (first + s1)),
            )
        {
            c.extend(px.chunks_exact(3).map(|c| [c[0], c[1], c[2]]));
        }
    }
}

/// Index of the first raw unit in `d` that is accepted (`accepted = true`)
/// or rejected (`false`), `d.len()` if none: 16 units at a time by a
/// branch-free OR-reduction (vector compares), then unit by unit inside the
/// first block that holds one.
#[inline(always)]
fn first_where(d: &[u16], lim: Limits, accepted: bool) -> usize {
    let hit = |x: u16| (x.wrapping_sub(lim.dmin) <= lim.span) == accepted;
    let mut off = 0usize;
    for c in d.chunks_exact(16) {
        let any = c.iter().fold(0u8, |a, &x| a | u8::from(hit(x)));
        if any != 0 {
            break;
        }
        off += 16;
    }
    let rest = d.get(off..).unwrap_or(&[]);
    off + rest.iter().position(|&x| hit(x)).unwrap_or(rest.len())
}
