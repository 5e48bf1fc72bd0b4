//! [`SimSegmenter`]: masks from a simulated frame's ground truth, with an
//! optional seeded [`ErrorModel`] of a real segmenter.
//!
//! The paper's Table 4 point is that the localization strategy must survive
//! imperfect masks; the error model reproduces the usual failure modes of a
//! real 2-D segmenter so that the rest of the pipeline can be measured
//! against them:
//!
//! * **boundary shift** — the outline moves outward (`boundary_shift_px > 0`,
//!   masks grow onto the background) or inward (`< 0`, masks erode) by a
//!   fixed distance, as a disc dilation/erosion;
//! * **ragged edges** — the outline moves by a spatially smooth random offset
//!   of up to `ragged_amplitude_px`, correlated over `ragged_cell_px`;
//! * **missed thin parts** — a part no thicker than `thin_part_width_px`
//!   (largest inscribed disc) is not found with probability
//!   `thin_part_miss_prob`;
//! * **false instances** — with probability `false_instance_prob` a query
//!   also returns one wrong mask (another object's, or a blob on the
//!   background when there is no other object);
//! * **score noise** — scores are `true_score` (or `false_score`) plus
//!   uniform noise of half-width `score_noise`, clamped to `[0, 1]`.
//!
//! With a shift `s` alone, a convex mask of area `A` and perimeter `P` keeps
//! the intersection over union given by Steiner's formula for parallel sets:
//!
//! ```text
//! IoU(s > 0) = A / (A + P·s + π·s²)        IoU(s < 0) = (A − P·|s| + π·s²) / A
//! ```
//!
//! ([`ErrorModel::expected_iou_convex`]); the tests check the measured IoU
//! against it.
//!
//! Everything is deterministic given the seed, the frame's label maps and the
//! query: the same question about the same frame gets the same answer.

use crate::error::SegError;
use crate::morph;
use langgrasp_core::{GroundTruth, Mask, PartSegmenter, Result, RgbdFrame, Segment, SegmentQuery};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// A seeded model of a real segmenter's mistakes (see the [module docs](self)).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ErrorModel {
    /// Outline shift in pixels: positive grows the masks, negative erodes them.
    pub boundary_shift_px: f32,
    /// Largest extra random outline offset, in pixels (`0` = clean edges).
    pub ragged_amplitude_px: f32,
    /// Correlation length of the ragged offset, in pixels (`≥ 1`).
    pub ragged_cell_px: f32,
    /// A part whose largest inscribed disc is at most this wide counts as thin.
    pub thin_part_width_px: f32,
    /// Probability that a thin part is not found.
    pub thin_part_miss_prob: f32,
    /// Probability that a query also returns one false instance.
    pub false_instance_prob: f32,
    /// Mean score of a true instance.
    pub true_score: f32,
    /// Mean score of a false instance.
    pub false_score: f32,
    /// Half-width of the uniform score noise.
    pub score_noise: f32,
}

impl Default for ErrorModel {
    /// No error at all (masks equal the label maps), scores 0.9.
    fn default() -> Self {
        ErrorModel {
            boundary_shift_px: 0.0,
            ragged_amplitude_px: 0.0,
            ragged_cell_px: 8.0,
            thin_part_width_px: 0.0,
            thin_part_miss_prob: 0.0,
            false_instance_prob: 0.0,
            true_score: 0.9,
            false_score: 0.5,
            score_noise: 0.0,
        }
    }
}

impl ErrorModel {
    /// Only a boundary shift (positive grows, negative erodes).
    pub fn boundary_shift(shift_px: f32) -> Self {
        ErrorModel {
            boundary_shift_px: shift_px,
            ..ErrorModel::default()
        }
    }

    /// A plausible real segmenter at 1280 × 720: masks 2 px too small with
    /// 1.5 px ragged edges, thin parts (≤ 12 px) missed one time in four,
    /// a false instance one query in ten, scores ± 0.05.
    pub fn typical() -> Self {
        ErrorModel {
            boundary_shift_px: -2.0,
            ragged_amplitude_px: 1.5,
            ragged_cell_px: 8.0,
            thin_part_width_px: 12.0,
            thin_part_miss_prob: 0.25,
            false_instance_prob: 0.1,
            true_score: 0.9,
            false_score: 0.5,
            score_noise: 0.05,
        }
    }

    /// Checks that every parameter is finite and in range.
    pub fn validate(&self) -> Result<(), SegError> {
        let finite = [
            self.boundary_shift_px,
            self.ragged_amplitude_px,
            self.ragged_cell_px,
            self.thin_part_width_px,
            self.thin_part_miss_prob,
            self.false_instance_prob,
            self.true_score,
            self.false_score,
            self.score_noise,
        ]
        .iter()
        .all(|x| x.is_finite());
        if !finite {
            return Err(SegError::BadErrorModel("a parameter is not finite".into()));
        }
        let bad = |s: &str| Err(SegError::BadErrorModel(s.into()));
        if self.ragged_amplitude_px < 0.0 {
            return bad("ragged_amplitude_px must be >= 0");
        }
        if self.ragged_cell_px < 1.0 {
            return bad("ragged_cell_px must be at least 1 pixel");
        }
        if self.thin_part_width_px < 0.0 || self.score_noise < 0.0 {
            return bad("thin_part_width_px and score_noise must be >= 0");
        }
        for (name, p) in [
            ("thin_part_miss_prob", self.thin_part_miss_prob),
            ("false_instance_prob", self.false_instance_prob),
            ("true_score", self.true_score),
            ("false_score", self.false_score),
        ] {
            if !(0.0..=1.0).contains(&p) {
                return Err(SegError::BadErrorModel(format!(
                    "{name} = {p} is outside 0..1"
                )));
            }
        }
        Ok(())
    }

    /// The IoU a boundary shift alone leaves a convex mask of `area_px` and
    /// `perimeter_px` with (Steiner's formula, see the [module docs](self)).
    pub fn expected_iou_convex(&self, area_px: f32, perimeter_px: f32) -> f32 {
        let s = self.boundary_shift_px;
        let corner = std::f32::consts::PI * s * s;
        if s >= 0.0 {
            area_px / (area_px + perimeter_px * s + corner)
        } else {
            ((area_px - perimeter_px * -s + corner) / area_px).max(0.0)
        }
    }

    /// Applies the boundary shift and the ragged edges to one mask, seeded.
    ///
    /// With `t(p) = boundary_shift_px + ragged_amplitude_px · n(p)`, `n` a
    /// bilinearly interpolated random field in `[−1, 1]` on a grid of
    /// `ragged_cell_px`: an inside pixel stays inside when its distance to the
    /// outside exceeds `−t(p)`, an outside pixel joins when its distance to the
    /// inside is at most `t(p)`.
    pub fn perturb(&self, mask: &Mask, seed: u64) -> Mask {
        let amp = self.ragged_amplitude_px.max(0.0);
        let shift = self.boundary_shift_px;
        if (shift == 0.0 && amp == 0.0) || mask.is_empty() {
            return mask.clone();
        }
        let Some(bbox) = mask.bbox() else {
            return mask.clone();
        };
        let margin = (shift.abs() + amp).ceil() as u32 + 2;
        let roi = bbox.grow(margin, mask.width(), mask.height());
        let (rw, rh) = (roi.width(), roi.height());
        let crop = mask.crop(&roi);
        let d_out = morph::squared_distance_to(&crop, false);
        let d_in = morph::squared_distance_to(&crop, true);
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        // At least a pixel (and not NaN): the noise grid has one value per cell.
        let cell = if self.ragged_cell_px >= 1.0 {
            self.ragged_cell_px
        } else {
            1.0
        };
        let (gw, gh) = (
            (rw as f32 / cell).ceil() as usize + 2,
            (rh as f32 / cell).ceil() as usize + 2,
        );
        let grid: Vec<f32> = if amp > 0.0 {
            (0..gw * gh)
                .map(|_| rng.random_range(-1.0f32..=1.0))
                .collect()
        } else {
            Vec::new()
        };
        let noise = |u: u32, v: u32| -> f32 {
            if grid.is_empty() {
                return 0.0;
            }
            let (x, y) = (u as f32 / cell, v as f32 / cell);
            let (x0, y0) = (x.floor() as usize, y.floor() as usize);
            let (fx, fy) = (x - x0 as f32, y - y0 as f32);
            let g = |i: usize, j: usize| grid[j.min(gh - 1) * gw + i.min(gw - 1)];
            let top = g(x0, y0) * (1.0 - fx) + g(x0 + 1, y0) * fx;
            let bot = g(x0, y0 + 1) * (1.0 - fx) + g(x0 + 1, y0 + 1) * fx;
            top * (1.0 - fy) + bot * fy
        };
        let mut out = mask.clone();
        for v in 0..rh {
            for u in 0..rw {
                let i = (v * rw + u) as usize;
                let t = shift + amp * noise(u, v);
                let inside = if crop.get(u, v) {
                    d_out[i].sqrt() > -t
                } else {
                    t > 0.0 && d_in[i].sqrt() <= t
                };
                out.set(u + roi.u_min, v + roi.v_min, inside);
            }
        }
        out
    }
}

/// Answers queries from the frame's ground-truth label maps
/// ([`RgbdFrame::ground_truth`]), optionally through an [`ErrorModel`].
///
/// Every visible instance whose label is the query's object is reported (two
/// apples, two masks); with a part, the mask of that part of each instance
/// (instances where the part is not visible are left out). Without an error
/// model every score is `1.0` and ties are ordered by visible area, largest
/// first. A frame without ground truth is a [`SegError::NoGroundTruth`].
#[derive(Debug, Clone, Default)]
pub struct SimSegmenter {
    errors: Option<ErrorModel>,
    seed: u64,
}

impl SimSegmenter {
    /// Perfect masks.
    pub fn new() -> Self {
        SimSegmenter::default()
    }

    /// Masks through `model`, seeded by `seed`.
    pub fn with_errors(model: ErrorModel, seed: u64) -> Result<Self> {
        model.validate()?;
        Ok(SimSegmenter {
            errors: Some(model),
            seed,
        })
    }

    /// The error model, if any.
    pub fn error_model(&self) -> Option<&ErrorModel> {
        self.errors.as_ref()
    }

    /// The exact masks of `query` in `gt`: `(instance id, mask)` for each
    /// visible instance (or its visible part), in instance-id order.
    pub fn exact_masks(gt: &GroundTruth, query: &SegmentQuery) -> Vec<(u16, Mask)> {
        let (w, h) = (gt.width, gt.height);
        let mut out = Vec::new();
        for (k0, inst) in gt.instances.iter().enumerate() {
            if !same_name(&inst.object, &query.object) {
                continue;
            }
            let Ok(k) = u16::try_from(k0 + 1) else {
                break;
            };
            let mask = match &query.part {
                None => Mask::from_vec(
                    w,
                    h,
                    gt.instance_ids
                        .iter()
                        .map(|&id| u8::from(id == k))
                        .collect(),
                ),
                Some(part) => {
                    let ids: Vec<u16> = gt
                        .parts
                        .iter()
                        .enumerate()
                        .filter(|(_, p)| p.instance == k && same_name(&p.part, part))
                        .filter_map(|(i, _)| u16::try_from(i + 1).ok())
                        .collect();
                    if ids.is_empty() {
                        continue;
                    }
                    Mask::from_vec(
                        w,
                        h,
                        gt.part_ids
                            .iter()
                            .map(|id| u8::from(ids.contains(id)))
                            .collect(),
                    )
                }
            };
            if let Ok(m) = mask
                && !m.is_empty()
            {
                out.push((k, m));
            }
        }
        out
    }
}

fn same_name(a: &str, b: &str) -> bool {
    a.trim().eq_ignore_ascii_case(b.trim())
}

/// FNV-1a over the bytes fed to it.
struct Fnv(u64);
impl Fnv {
    fn new() -> Self {
        Fnv(0xcbf2_9ce4_8422_2325)
    }
    fn feed(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.0 ^= u64::from(b);
            self.0 = self.0.wrapping_mul(0x0000_0100_0000_01b3);
        }
    }
}

fn query_seed(seed: u64, gt: &GroundTruth, query: &SegmentQuery) -> u64 {
    let mut h = Fnv::new();
    h.feed(&seed.to_le_bytes());
    h.feed(query.object.trim().to_ascii_lowercase().as_bytes());
    h.feed(&[0xff]);
    if let Some(p) = &query.part {
        h.feed(p.trim().to_ascii_lowercase().as_bytes());
    }
    h.feed(&gt.width.to_le_bytes());
    h.feed(&gt.height.to_le_bytes());
    for i in gt.instances.iter() {
        h.feed(i.object.as_bytes());
    }
    for id in gt.instance_ids.iter().step_by(101) {
        h.feed(&id.to_le_bytes());
    }
    h.0
}

impl PartSegmenter for SimSegmenter {
    fn name(&self) -> &str {
        "sim"
    }

    fn segment(&self, frame: &RgbdFrame, query: &SegmentQuery) -> Result<Vec<Segment>> {
        let gt = frame
            .ground_truth
            .as_deref()
            .ok_or(SegError::NoGroundTruth)?;
        gt.validate()?;
        let exact = Self::exact_masks(gt, query);
        let mut out: Vec<Segment> = Vec::new();
        let make = |mask: Mask, score: f32| Segment {
            object: query.object.clone(),
            part: query.part.clone(),
            mask,
            score,
            part_fallback: false,
        };
        match &self.errors {
            None => out.extend(exact.into_iter().map(|(_, m)| make(m, 1.0))),
            Some(model) => {
                let base = query_seed(self.seed, gt, query);
                let mut rng = ChaCha8Rng::seed_from_u64(base);
                let noisy_score = |mean: f32, rng: &mut ChaCha8Rng| {
                    let n = if model.score_noise > 0.0 {
                        rng.random_range(-model.score_noise..=model.score_noise)
                    } else {
                        0.0
                    };
                    (mean + n).clamp(0.0, 1.0)
                };
                for (k, m) in &exact {
                    let miss_roll: f32 = rng.random();
                    if query.part.is_some()
                        && model.thin_part_miss_prob > 0.0
                        && miss_roll < model.thin_part_miss_prob
                        && morph::max_thickness_px(m) <= model.thin_part_width_px
                    {
                        continue;
                    }
                    let mask =
                        model.perturb(m, base ^ u64::from(*k).wrapping_mul(0x9e37_79b9_7f4a_7c15));
                    let score = noisy_score(model.true_score, &mut rng);
                    if !mask.is_empty() {
                        out.push(make(mask, score));
                    }
                }
                let false_roll: f32 = rng.random();
                if model.false_instance_prob > 0.0
                    && false_roll < model.false_instance_prob
                    && let Some(m) = false_instance(gt, query, &mut rng)
                {
                    let mask = model.perturb(&m, base ^ 0x5151_5151);
                    let score = noisy_score(model.false_score, &mut rng);
                    if !mask.is_empty() {
                        out.push(make(mask, score));
                    }
                }
            }
        }
        out.sort_by(|a, b| {
            b.score
                .total_cmp(&a.score)
                .then(b.mask.count().cmp(&a.mask.count()))
        });
        Ok(out)
    }
}

/// A wrong mask for `query`: a random other-labelled instance's mask, or an
/// ellipse on the background when the frame shows nothing else.
fn false_instance(gt: &GroundTruth, query: &SegmentQuery, rng: &mut ChaCha8Rng) -> Option<Mask> {
    let (w, h) = (gt.width, gt.height);
    let others: Vec<u16> = gt
        .instances
        .iter()
        .enumerate()
        .filter(|(_, i)| !same_name(&i.object, &query.object))
        .filter_map(|(i, _)| u16::try_from(i + 1).ok())
        .filter(|k| gt.instance_ids.contains(k))
        .collect();
    if !others.is_empty() {
        let k = others[rng.random_range(0..others.len())];
        return Mask::from_vec(
            w,
            h,
            gt.instance_ids
                .iter()
                .map(|&id| u8::from(id == k))
                .collect(),
        )
        .ok();
    }
    let background: Vec<usize> = gt
        .instance_ids
        .iter()
        .enumerate()
        .filter(|(_, id)| **id == 0)
        .map(|(i, _)| i)
        .collect();
    if background.is_empty() {
        return None;
    }
    let c = background[rng.random_range(0..background.len())];
    let (cu, cv) = ((c % w as usize) as f32, (c / w as usize) as f32);
    let (a, b) = ((w as f32 / 24.0).max(2.0), (h as f32 / 24.0).max(2.0));
    let m = Mask::from_fn(w, h, |u, v| {
        let (du, dv) = ((u as f32 - cu) / a, (v as f32 - cv) / b);
        du * du + dv * dv <= 1.0 && gt.instance_ids[(v * w + u) as usize] == 0
    });
    (!m.is_empty()).then_some(m)
}
