//! [`PartByExclusion`]: a part the segmenter missed, found as the object less
//! its other parts.
//!
//! Part segmenters miss thin parts (a scissors' finger loops, a pen's
//! barrel, a mug's handle, a screwdriver's shaft) far more often than whole
//! objects. Falling back to the whole object then lets the grasp land on
//! any part: the blade of the scissors that were to be held by the handle.
//! When the object's parts are known (the [catalogue](langgrasp_core::catalog))
//! and every other part is found on the object, the missed part is what is
//! left of it:
//!
//! ```text
//! P̂ = open_r( O ∖ dilate_m( ⋃ⱼ Qⱼ ) )
//! ```
//!
//! with `O` one instance's object mask, `Qⱼ` the other parts' masks that lie
//! on it (at least `min_overlap` of a mask's pixels within `margin_px` of
//! `O`), `dilate_m` a disc dilation by `margin_px` that covers both masks'
//! edge errors where the parts meet, and `open_r` a disc opening by
//! `open_radius_px` that removes the slivers left along the outline where
//! `O` reaches past the `Qⱼ`. Pieces of `P̂` under `min_area_px` are
//! dropped. An instance whose other parts are not all found, or that keeps
//! nothing, gives no mask: the answer stays empty and the caller's own
//! fallback (the whole object, [`PartFallback`](crate::PartFallback) or the
//! pipeline's) decides.
//!
//! A part the segmenter does find must lie on an instance of its object
//! (`min_overlap` of its pixels within `margin_px` of it; see
//! [`ExclusionConfig::check_found_parts`]): a mask on another item (the
//! segmenter's answer for a handle hidden behind its mug) is dropped, and
//! the part is then looked for as a missed one.
//!
//! ```
//! use langgrasp_core::{Mask, PartSegmenter, Result, RgbdFrame, Segment, SegmentQuery};
//! use langgrasp_seg::{ExclusionConfig, PartByExclusion};
//!
//! /// Finds a 60 × 12 px knife and its blade (the right half), never its handle.
//! struct MissesHandles;
//! impl PartSegmenter for MissesHandles {
//!     fn name(&self) -> &str { "misses-handles" }
//!     fn segment(&self, _: &RgbdFrame, q: &SegmentQuery) -> Result<Vec<Segment>> {
//!         let knife = |u: u32, v: u32| (10..70).contains(&u) && (4..16).contains(&v);
//!         let mask = match q.part.as_deref() {
//!             Some("handle") => return Ok(vec![]),
//!             Some(_) => Mask::from_fn(80, 20, |u, v| knife(u, v) && u >= 40),
//!             None => Mask::from_fn(80, 20, knife),
//!         };
//!         let (object, part) = (q.object.clone(), q.part.clone());
//!         Ok(vec![Segment { object, part, mask, score: 0.9, part_fallback: false }])
//!     }
//! }
//! # let k = langgrasp_core::CameraIntrinsics::new(80, 20, 80.0, 80.0, 40.0, 10.0)?;
//! # let depth = langgrasp_core::DepthImage::new(80, 20, vec![1000; 1600], 0.001)?;
//! # let frame = RgbdFrame::new(langgrasp_core::RgbImage::new(80, 20), depth, k,
//! #     langgrasp_core::nalgebra::Isometry3::identity())?;
//! let seg = PartByExclusion::new(MissesHandles, ExclusionConfig::default());
//! let found = seg.segment(&frame, &SegmentQuery::part("fruit knife", "handle"))?;
//! assert_eq!(found[0].part.as_deref(), Some("handle"));
//! // the knife less its blade and a 4 px margin at the seam: columns 10 to 35
//! let b = found[0].mask.bbox().unwrap();
//! assert_eq!((b.u_min, b.u_max), (10, 36));
//! # Ok::<(), langgrasp_core::Error>(())
//! ```

use crate::morph::{self, Connectivity};
use langgrasp_core::{
    Error, Mask, PartSegmenter, PixelBox, Result, RgbdFrame, Segment, SegmentQuery,
};
use serde::{Deserialize, Serialize};

/// The parameters of [`PartByExclusion`] (see the [module docs](self)).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExclusionConfig {
    /// Margin by which the other parts' masks are grown before they are
    /// taken away, pixels (covers both masks' edge errors at the seam).
    pub margin_px: f32,
    /// Radius of the opening that removes slivers along the outline, pixels.
    pub open_radius_px: f32,
    /// Smallest piece of the remainder kept, pixels.
    pub min_area_px: usize,
    /// Share of another part's mask that must lie on the object (within
    /// `margin_px`) for it to count as that object's part.
    pub min_overlap: f32,
    /// Whether a part the segmenter does find is checked to lie on an
    /// instance of its object (`min_overlap` of its pixels within
    /// `margin_px`), and dropped otherwise: a segmenter may answer a
    /// hidden handle with another item. Costs one whole-object query per
    /// part query that finds something (default `true`).
    pub check_found_parts: bool,
}

impl Default for ExclusionConfig {
    /// A 4 px margin, a 1.5 px opening, pieces of 30 px and more, half of a
    /// part's mask on the object, found parts checked.
    fn default() -> Self {
        ExclusionConfig {
            margin_px: 4.0,
            open_radius_px: 1.5,
            min_area_px: 30,
            min_overlap: 0.5,
            check_found_parts: true,
        }
    }
}

impl ExclusionConfig {
    /// Checks that every parameter is finite and in range.
    pub fn validate(&self) -> Result<()> {
        let ok = self.margin_px.is_finite()
            && self.margin_px >= 0.0
            && self.open_radius_px.is_finite()
            && self.open_radius_px >= 0.0
            && self.min_overlap.is_finite()
            && (0.0..=1.0).contains(&self.min_overlap);
        if ok {
            Ok(())
        } else {
            Err(Error::invalid(
                "part-by-exclusion config",
                format!(
                    "margin_px and open_radius_px must be finite and >= 0, \
                     min_overlap in 0..=1 (got {self:?})"
                ),
            ))
        }
    }
}

/// Answers a part query the inner segmenter finds nothing for (or nothing
/// on the object) with the object's instances less their other parts (see
/// the [module docs](self)). Queries for whole objects, for parts found on
/// their object, and for objects or parts outside the catalogue pass
/// through unchanged.
#[derive(Debug, Clone)]
pub struct PartByExclusion<S> {
    inner: S,
    config: ExclusionConfig,
    name: String,
}

impl<S: PartSegmenter> PartByExclusion<S> {
    /// Wraps `inner`. The config is checked on every query: an invalid one
    /// gives [`Error::InvalidInput`] there.
    pub fn new(inner: S, config: ExclusionConfig) -> Self {
        let name = format!("part-by-exclusion({})", inner.name());
        PartByExclusion {
            inner,
            config,
            name,
        }
    }

    /// One object instance's mask cropped to its box grown past the margin
    /// and the opening (a pixel further out cannot reach the object: the
    /// morphology on the full image cost ~75 ms at 1280 × 720), and the
    /// same dilated by the margin; `None` for an empty mask.
    fn around(&self, whole: &Mask) -> Option<Around> {
        let c = &self.config;
        let grow = (c.margin_px + c.open_radius_px).ceil() as u32 + 2;
        let win = whole.bbox()?.grow(grow, whole.width(), whole.height());
        let object = whole.crop(&win);
        let near = morph::dilate(&object, c.margin_px);
        Some(Around { win, object, near })
    }

    /// Whether at least `min_overlap` of `part`'s pixels lie within the
    /// margin of the object of `around` (`whole`: that object's full mask;
    /// a mask of another size never does).
    fn lies_on(&self, part: &Mask, whole: &Mask, around: &Around) -> bool {
        part.check_same_size(whole, "part mask").is_ok()
            && !part.is_empty()
            && overlap(&part.crop(&around.win), &around.near) as f32
                >= self.config.min_overlap * part.count() as f32
    }

    /// The part of one object instance `whole` (seen as `around`) left once
    /// the masks of its other parts (`others[j]`: every mask found for part
    /// `j`) are taken away, with the score it is given (the lowest of the
    /// masks used), or `None` when a part is not found on it or nothing is
    /// left.
    fn remainder(
        &self,
        whole: &Segment,
        around: &Around,
        others: &[Vec<Segment>],
    ) -> Option<(Mask, f32)> {
        let c = &self.config;
        let (w, h) = (whole.mask.width(), whole.mask.height());
        let Around { win, object, .. } = around;
        let mut taken = Mask::new(win.width(), win.height());
        let mut score = whole.score;
        for found in others {
            let mut any = false;
            for q in found {
                if self.lies_on(&q.mask, &whole.mask, around) {
                    taken.union_with(&q.mask.crop(win)).ok()?;
                    score = score.min(q.score);
                    any = true;
                }
            }
            if !any {
                return None;
            }
        }
        let taken = morph::dilate(&taken, c.margin_px);
        let left = Mask::from_fn(win.width(), win.height(), |u, v| {
            object.get(u, v) && !taken.get(u, v)
        });
        let left = morph::open(&left, c.open_radius_px);
        let mut pieces =
            morph::connected_components(&left, Connectivity::Eight, c.min_area_px).into_iter();
        let mut part = pieces.next()?;
        for p in pieces {
            part.union_with(&p).ok()?;
        }
        Some((part.placed_at(win.u_min, win.v_min, w, h), score))
    }
}

/// An object instance's neighbourhood, for [`PartByExclusion`].
struct Around {
    /// The box grown past the margin and the opening.
    win: PixelBox,
    /// The object's mask within `win`.
    object: Mask,
    /// `object` dilated by the margin.
    near: Mask,
}

/// Pixels inside both masks (same size).
fn overlap(a: &Mask, b: &Mask) -> usize {
    a.data()
        .iter()
        .zip(b.data())
        .filter(|(x, y)| **x != 0 && **y != 0)
        .count()
}

impl<S: PartSegmenter> PartSegmenter for PartByExclusion<S> {
    fn name(&self) -> &str {
        &self.name
    }

    fn segment(&self, frame: &RgbdFrame, query: &SegmentQuery) -> Result<Vec<Segment>> {
        self.config.validate()?;
        let found = self.inner.segment(frame, query)?;
        let Some(part) = query.part.as_deref() else {
            return Ok(found);
        };
        let Some(info) = langgrasp_core::catalog::object(query.object.trim()) else {
            return Ok(found);
        };
        let same = |p: &str| p.eq_ignore_ascii_case(part.trim());
        if !info.parts.iter().any(|p| same(p)) {
            return Ok(found);
        }
        let siblings: Vec<&str> = info.parts.iter().copied().filter(|p| !same(p)).collect();
        if siblings.is_empty() {
            return Ok(found);
        }
        if !found.is_empty() && !self.config.check_found_parts {
            return Ok(found);
        }
        let wholes = self.inner.segment(frame, &query.whole_object())?;
        if wholes.is_empty() {
            return Ok(found);
        }
        let arounds: Vec<(&Segment, Around)> = wholes
            .iter()
            .filter_map(|w| Some((w, self.around(&w.mask)?)))
            .collect();
        // a part lies on its object: a mask found for it elsewhere (another
        // item the segmenter took for it) is dropped, and the part is then
        // looked for as a missed one
        let found: Vec<Segment> = found
            .into_iter()
            .filter(|f| {
                arounds
                    .iter()
                    .any(|(w, a)| self.lies_on(&f.mask, &w.mask, a))
            })
            .collect();
        if !found.is_empty() {
            return Ok(found);
        }
        let mut others = Vec::with_capacity(siblings.len());
        for s in siblings {
            let q = SegmentQuery {
                part: Some(s.to_string()),
                ..query.clone()
            };
            let masks = self.inner.segment(frame, &q)?;
            if masks.is_empty() {
                return Ok(Vec::new());
            }
            others.push(masks);
        }
        let mut out: Vec<Segment> = arounds
            .iter()
            .filter_map(|(w, around)| {
                let (mask, score) = self.remainder(w, around, &others)?;
                Some(Segment {
                    object: query.object.clone(),
                    part: query.part.clone(),
                    mask,
                    score,
                    part_fallback: false,
                })
            })
            .collect();
        // stable: equal scores keep the whole objects' order
        out.sort_by(|a, b| b.score.total_cmp(&a.score));
        Ok(out)
    }
}
