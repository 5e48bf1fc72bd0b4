//! Part by exclusion: a missed part found as the object less its other parts.

mod common;
use common::*;
use langgrasp_core::{Error, Mask, PartSegmenter, RgbdFrame, Segment, SegmentQuery};
use langgrasp_seg::{ErrorModel, ExclusionConfig, PartByExclusion, PartFallback, SimSegmenter};

const W: u32 = 120;
const H: u32 = 60;

/// A hammer lying across the image: a `thick_px` handle from column 10 to
/// 70 and a 30 × 30 px head beyond it; returns (object, handle, head).
fn hammer(u0: u32, v0: u32, thick_px: u32) -> (Mask, Mask, Mask) {
    let handle = rect(W, H, u0, v0, u0 + 60, v0 + thick_px);
    let head = rect(
        W,
        H,
        u0 + 60,
        v0.saturating_sub(10),
        u0 + 90,
        v0.saturating_sub(10) + 30,
    );
    let mut whole = handle.clone();
    whole.union_with(&head).unwrap();
    (whole, handle, head)
}

/// A frame of one hammer (`hammer(10, 25, thick_px)`); returns the frame and
/// the hammer's handle.
fn one_hammer(thick_px: u32) -> (RgbdFrame, Mask) {
    let (whole, handle, head) = hammer(10, 25, thick_px);
    let frame = frame_with(&[hammer_obj(whole, handle.clone(), head)]);
    (frame, handle)
}

/// A hammer for [`frame_with`]: its pixels, handle and head.
fn hammer_obj(whole: Mask, handle: Mask, head: Mask) -> Obj {
    Obj {
        label: "hammer",
        mask: whole,
        parts: vec![("handle", handle), ("head", head)],
    }
}

/// A frame of `hammer(10, 25, 8)` and a roll of tape seen as `tape` (in
/// front of the hammer where they overlap); returns the frame and the
/// hammer's handle.
fn hammer_and_tape(tape: Mask) -> (RgbdFrame, Mask) {
    let (whole, handle, head) = hammer(10, 25, 8);
    let frame = frame_with(&[
        hammer_obj(whole, handle.clone(), head),
        Obj {
            label: "tape",
            mask: tape,
            parts: vec![],
        },
    ]);
    (frame, handle)
}

fn frame_with(objs: &[Obj]) -> RgbdFrame {
    plain_frame(W, H)
        .with_ground_truth(ground_truth(W, H, objs))
        .unwrap()
}

/// A segmenter that never finds a part thinner than 12 px, and otherwise
/// makes no mistake.
fn misses_thin_parts() -> SimSegmenter {
    SimSegmenter::with_errors(
        ErrorModel {
            thin_part_width_px: 12.0,
            thin_part_miss_prob: 1.0,
            ..ErrorModel::default()
        },
        7,
    )
    .unwrap()
}

fn inside(a: &Mask, b: &Mask) -> bool {
    a.indices().all(|i| b.data()[i as usize] != 0)
}

fn handle_query() -> SegmentQuery {
    SegmentQuery::part("hammer", "handle")
}

#[test]
fn a_missed_handle_is_the_hammer_less_its_head() {
    let (frame, handle) = one_hammer(8);
    // the segmenter alone misses the handle
    let plain = misses_thin_parts();
    assert!(plain.segment(&frame, &handle_query()).unwrap().is_empty());
    let seg = PartByExclusion::new(plain, ExclusionConfig::default());
    let got = seg.segment(&frame, &handle_query()).unwrap();
    assert_eq!(got.len(), 1);
    let g = &got[0];
    assert_eq!(g.part.as_deref(), Some("handle"));
    assert!(!g.part_fallback);
    assert!(inside(&g.mask, &handle), "nothing of the head is kept");
    // all of the handle but the 4 px margin at the head (and the opening's
    // rounded corners)
    let iou = g.mask.iou(&handle).unwrap();
    assert!(iou > 0.9, "IoU {iou}");
    let b = g.mask.bbox().unwrap();
    assert_eq!((b.u_min, b.u_max), (10, 66));
    assert!(seg.name().starts_with("part-by-exclusion(sim"));
}

#[test]
fn ragged_eroded_masks_leave_no_head_in_the_handle() {
    let (frame, handle) = one_hammer(10);
    for seed in 0..20 {
        let sim = SimSegmenter::with_errors(
            ErrorModel {
                thin_part_miss_prob: 1.0,
                false_instance_prob: 0.0,
                ..ErrorModel::typical()
            },
            seed,
        )
        .unwrap();
        let seg = PartByExclusion::new(sim, ExclusionConfig::default());
        let got = seg.segment(&frame, &handle_query()).unwrap();
        assert_eq!(got.len(), 1, "seed {seed}");
        let m = &got[0].mask;
        assert!(inside(m, &handle), "seed {seed}: a head pixel was kept");
        assert!(
            m.count() * 2 > handle.count(),
            "seed {seed}: {} of {} px",
            m.count(),
            handle.count()
        );
    }
}

#[test]
fn without_every_other_part_there_is_no_answer() {
    // the head is thin too, so it is missed as well: nothing is subtracted,
    // the caller's fallback decides
    let (whole, handle, _) = hammer(10, 25, 8);
    let thin_head = rect(W, H, 70, 22, 100, 32);
    let mut whole2 = whole.clone();
    whole2.union_with(&thin_head).unwrap();
    let frame = frame_with(&[hammer_obj(whole2.clone(), handle, thin_head)]);
    let seg = PartByExclusion::new(misses_thin_parts(), ExclusionConfig::default());
    assert!(seg.segment(&frame, &handle_query()).unwrap().is_empty());
    let fallback = PartFallback::new(PartByExclusion::new(
        misses_thin_parts(),
        ExclusionConfig::default(),
    ));
    let got = fallback.segment(&frame, &handle_query()).unwrap();
    assert!(got[0].part_fallback && got[0].mask == whole2);
}

#[test]
fn a_hidden_part_is_not_made_up() {
    // a box in front hides the handle: the hammer seen is its head, and what
    // is left of it once the head is taken away is nothing
    let (frame, _) = hammer_and_tape(rect(W, H, 5, 15, 70, 45));
    let seg = PartByExclusion::new(SimSegmenter::new(), ExclusionConfig::default());
    assert!(seg.segment(&frame, &handle_query()).unwrap().is_empty());
    assert_eq!(
        seg.segment(&frame, &SegmentQuery::object("hammer"))
            .unwrap()
            .len(),
        1
    );
}

#[test]
fn each_instance_loses_only_its_own_other_parts() {
    let (w1, h1, k1) = hammer(10, 15, 8);
    let (w2, h2, k2) = hammer(5, 45, 8);
    let frame = frame_with(&[
        hammer_obj(w1, h1.clone(), k1),
        hammer_obj(w2, h2.clone(), k2),
    ]);
    let seg = PartByExclusion::new(misses_thin_parts(), ExclusionConfig::default());
    let got = seg.segment(&frame, &handle_query()).unwrap();
    assert_eq!(got.len(), 2);
    for (g, h) in got.iter().zip([&h1, &h2]) {
        assert!(inside(&g.mask, h));
        assert!(g.mask.iou(h).unwrap() > 0.85);
    }
}

#[test]
fn found_parts_whole_objects_and_unknown_objects_pass_through() {
    let (whole, handle, head) = hammer(10, 25, 8);
    let frame = frame_with(&[hammer_obj(whole.clone(), handle.clone(), head)]);
    let seg = PartByExclusion::new(SimSegmenter::new(), ExclusionConfig::default());
    // found: the segmenter's own mask
    assert_eq!(
        seg.segment(&frame, &handle_query()).unwrap()[0].mask,
        handle
    );
    assert_eq!(
        seg.segment(&frame, &SegmentQuery::object("hammer"))
            .unwrap()[0]
            .mask,
        whole
    );
    // a part the catalogue does not give the hammer, an unknown object: as
    // the segmenter answers (nothing)
    let missing = PartByExclusion::new(misses_thin_parts(), ExclusionConfig::default());
    assert!(
        missing
            .segment(&frame, &SegmentQuery::part("hammer", "claw"))
            .unwrap()
            .is_empty()
    );
    assert!(
        missing
            .segment(&frame, &SegmentQuery::part("wrench", "handle"))
            .unwrap()
            .is_empty()
    );
}

/// Answers a handle query with `wrong` (another item's mask), and every
/// other query as the error-free simulated segmenter does.
struct TakesForTheHandle {
    sim: SimSegmenter,
    wrong: Mask,
}

impl PartSegmenter for TakesForTheHandle {
    fn name(&self) -> &str {
        "takes-for-the-handle"
    }
    fn segment(&self, frame: &RgbdFrame, q: &SegmentQuery) -> langgrasp_core::Result<Vec<Segment>> {
        if q.part.as_deref() == Some("handle") {
            return Ok(vec![Segment {
                object: q.object.clone(),
                part: q.part.clone(),
                mask: self.wrong.clone(),
                score: 0.5,
                part_fallback: false,
            }]);
        }
        self.sim.segment(frame, q)
    }
}

#[test]
fn a_part_found_on_another_item_is_dropped() {
    let tape = rect(W, H, 100, 45, 118, 58);
    let (frame, handle) = hammer_and_tape(tape.clone());
    let wrong = || TakesForTheHandle {
        sim: SimSegmenter::new(),
        wrong: tape.clone(),
    };
    // the tape is dropped, and the handle found as the hammer less its head
    let seg = PartByExclusion::new(wrong(), ExclusionConfig::default());
    let got = seg.segment(&frame, &handle_query()).unwrap();
    assert_eq!(got.len(), 1);
    assert!(
        inside(&got[0].mask, &handle),
        "nothing of the tape or the head"
    );
    assert!(got[0].mask.iou(&handle).unwrap() > 0.9);
    // unchecked, the segmenter's answer stands
    let unchecked = PartByExclusion::new(
        wrong(),
        ExclusionConfig {
            check_found_parts: false,
            ..ExclusionConfig::default()
        },
    );
    assert_eq!(
        unchecked.segment(&frame, &handle_query()).unwrap()[0].mask,
        tape
    );
    // a handle mask on the hammer stands either way
    let on_it = PartByExclusion::new(
        TakesForTheHandle {
            sim: SimSegmenter::new(),
            wrong: handle.clone(),
        },
        ExclusionConfig::default(),
    );
    assert_eq!(
        on_it.segment(&frame, &handle_query()).unwrap()[0].mask,
        handle
    );
}

#[test]
fn a_bad_config_is_a_typed_error() {
    let (frame, _) = one_hammer(8);
    for bad in [
        ExclusionConfig {
            margin_px: f32::NAN,
            ..ExclusionConfig::default()
        },
        ExclusionConfig {
            open_radius_px: -1.0,
            ..ExclusionConfig::default()
        },
        ExclusionConfig {
            min_overlap: 1.5,
            ..ExclusionConfig::default()
        },
    ] {
        assert!(bad.validate().is_err());
        let seg = PartByExclusion::new(misses_thin_parts(), bad);
        let e = seg.segment(&frame, &handle_query()).unwrap_err();
        assert!(matches!(e, Error::InvalidInput { .. }), "{e}");
    }
}
