//! SimSegmenter: masks equal the label maps; the error model changes IoU by
//! the configured amount.

mod common;
use common::*;
use langgrasp_core::{Error, Mask, PartSegmenter, SegmentQuery};
use langgrasp_seg::{ErrorModel, SegError, SimSegmenter};

const W: u32 = 120;
const H: u32 = 90;

/// Two apples, a hammer (handle + head) and a banana.
fn scene() -> (langgrasp_core::RgbdFrame, Vec<Mask>) {
    let apple1 = rect(W, H, 5, 5, 25, 25);
    let apple2 = rect(W, H, 30, 5, 52, 27);
    let handle = rect(W, H, 10, 50, 70, 54); // 4 px thick
    let head = rect(W, H, 70, 40, 90, 64); // 20 x 24
    let mut hammer = handle.clone();
    hammer.union_with(&head).unwrap();
    let banana = rect(W, H, 95, 5, 115, 80);
    let gt = ground_truth(
        W,
        H,
        &[
            Obj {
                label: "apple",
                mask: apple1.clone(),
                parts: vec![("body", apple1.clone())],
            },
            Obj {
                label: "apple",
                mask: apple2.clone(),
                parts: vec![("body", apple2.clone())],
            },
            Obj {
                label: "hammer",
                mask: hammer.clone(),
                parts: vec![("handle", handle.clone()), ("head", head.clone())],
            },
            Obj {
                label: "banana",
                mask: banana.clone(),
                parts: vec![],
            },
        ],
    );
    let frame = plain_frame(W, H).with_ground_truth(gt).unwrap();
    (frame, vec![apple1, apple2, handle, head, hammer, banana])
}

#[test]
fn masks_match_the_label_maps() {
    let (frame, m) = scene();
    let seg = SimSegmenter::new();
    let apples = seg.segment(&frame, &SegmentQuery::object("apple")).unwrap();
    assert_eq!(apples.len(), 2, "two apples, two masks");
    // Equal scores: larger visible area first (apple 2 is 22 x 22).
    assert_eq!(apples[0].mask, m[1]);
    assert_eq!(apples[1].mask, m[0]);
    assert!(
        apples
            .iter()
            .all(|s| s.score == 1.0 && !s.part_fallback && s.part.is_none())
    );

    let handle = seg
        .segment(&frame, &SegmentQuery::part("hammer", "handle"))
        .unwrap();
    assert_eq!(handle.len(), 1);
    assert_eq!(handle[0].mask, m[2]);
    assert_eq!(handle[0].part.as_deref(), Some("handle"));
    let head = seg
        .segment(&frame, &SegmentQuery::part("Hammer", "HEAD"))
        .unwrap();
    assert_eq!(head[0].mask, m[3]);
    let hammer = seg
        .segment(&frame, &SegmentQuery::object("hammer"))
        .unwrap();
    assert_eq!(hammer[0].mask, m[4]);

    assert!(
        seg.segment(&frame, &SegmentQuery::object("mug"))
            .unwrap()
            .is_empty()
    );
    assert!(
        seg.segment(&frame, &SegmentQuery::part("hammer", "blade"))
            .unwrap()
            .is_empty()
    );
    assert!(
        seg.segment(&frame, &SegmentQuery::part("banana", "body"))
            .unwrap()
            .is_empty()
    );
}

#[test]
fn occluded_instances_are_left_out() {
    let a = rect(40, 30, 5, 5, 15, 15);
    let gt = ground_truth(
        40,
        30,
        &[
            Obj {
                label: "cup",
                mask: a.clone(),
                parts: vec![],
            },
            // Paints over the whole cup.
            Obj {
                label: "bowl",
                mask: rect(40, 30, 0, 0, 20, 20),
                parts: vec![],
            },
        ],
    );
    let frame = plain_frame(40, 30).with_ground_truth(gt).unwrap();
    assert!(
        SimSegmenter::new()
            .segment(&frame, &SegmentQuery::object("cup"))
            .unwrap()
            .is_empty()
    );
}

#[test]
fn frame_without_ground_truth_is_a_typed_error() {
    let e = SimSegmenter::new()
        .segment(&plain_frame(10, 10), &SegmentQuery::object("apple"))
        .unwrap_err();
    assert!(matches!(e, Error::Backend { .. }));
    assert!(matches!(
        e.downcast_backend::<SegError>(),
        Some(SegError::NoGroundTruth)
    ));
}

/// One 60 x 40 rectangle (area 2400, perimeter 200) in the middle.
fn box_scene() -> (langgrasp_core::RgbdFrame, Mask) {
    let m = rect(W, H, 30, 25, 90, 65);
    let gt = ground_truth(
        W,
        H,
        &[Obj {
            label: "sponge",
            mask: m.clone(),
            parts: vec![],
        }],
    );
    (plain_frame(W, H).with_ground_truth(gt).unwrap(), m)
}

#[test]
fn boundary_shift_changes_iou_by_the_configured_amount() {
    let (frame, truth) = box_scene();
    let q = SegmentQuery::object("sponge");
    let mut last_iou = 1.0;
    for shift in [-1.0f32, -2.0, -3.0, -5.0] {
        let model = ErrorModel::boundary_shift(shift);
        let expected = model.expected_iou_convex(2400.0, 200.0);
        let seg = SimSegmenter::with_errors(model, 7).unwrap();
        let got = seg.segment(&frame, &q).unwrap();
        assert_eq!(got.len(), 1);
        let iou = got[0].mask.iou(&truth).unwrap();
        // Exact for a rectangle: (60 - 2s)(40 - 2s) / 2400.
        let s = -shift;
        let exact = (60.0 - 2.0 * s) * (40.0 - 2.0 * s) / 2400.0;
        assert!(
            (iou - exact).abs() < 1e-6,
            "shift {shift}: {iou} vs {exact}"
        );
        assert!(
            (iou - expected).abs() < 0.01,
            "shift {shift}: {iou} vs Steiner {expected}"
        );
        // Erosion keeps the mask inside the truth.
        let mut u = got[0].mask.clone();
        u.union_with(&truth).unwrap();
        assert_eq!(u, truth);
        assert!(iou < last_iou);
        last_iou = iou;
    }
    last_iou = 1.0;
    for shift in [1.0f32, 2.0, 3.0, 5.0] {
        let model = ErrorModel::boundary_shift(shift);
        let expected = model.expected_iou_convex(2400.0, 200.0);
        let got = SimSegmenter::with_errors(model, 7)
            .unwrap()
            .segment(&frame, &q)
            .unwrap();
        let iou = got[0].mask.iou(&truth).unwrap();
        assert!(
            (iou - expected).abs() < 0.01,
            "shift {shift}: {iou} vs Steiner {expected}"
        );
        // Growth contains the truth.
        let mut u = got[0].mask.clone();
        u.union_with(&truth).unwrap();
        assert_eq!(u, got[0].mask);
        assert!(iou < last_iou);
        last_iou = iou;
    }
    // No shift, no change.
    let got = SimSegmenter::with_errors(ErrorModel::default(), 7)
        .unwrap()
        .segment(&frame, &q)
        .unwrap();
    assert_eq!(got[0].mask, truth);
    assert!((got[0].score - 0.9).abs() < 1e-6);
}

#[test]
fn ragged_edges_are_seeded_and_bounded() {
    let (frame, truth) = box_scene();
    let q = SegmentQuery::object("sponge");
    let model = ErrorModel {
        ragged_amplitude_px: 2.0,
        ragged_cell_px: 5.0,
        ..ErrorModel::default()
    };
    let a = SimSegmenter::with_errors(model.clone(), 1)
        .unwrap()
        .segment(&frame, &q)
        .unwrap();
    let b = SimSegmenter::with_errors(model.clone(), 1)
        .unwrap()
        .segment(&frame, &q)
        .unwrap();
    let c = SimSegmenter::with_errors(model, 2)
        .unwrap()
        .segment(&frame, &q)
        .unwrap();
    assert_eq!(a[0].mask, b[0].mask, "same seed, same mask");
    assert_ne!(a[0].mask, c[0].mask, "another seed, another mask");
    let iou = a[0].mask.iou(&truth).unwrap();
    // The outline moves by at most 2 px either way: bounded by a 2 px
    // erosion / growth, and it does move.
    let lo = (56.0 * 36.0) / (64.0 * 44.0);
    assert!(iou < 0.99 && iou > lo, "{iou}");
    // Every change lies within 2 px of the true outline.
    let eroded = langgrasp_seg::morph::erode(&truth, 2.0);
    let grown = langgrasp_seg::morph::dilate(&truth, 2.0);
    for v in 0..H {
        for u in 0..W {
            if eroded.get(u, v) {
                assert!(a[0].mask.get(u, v));
            }
            if !grown.get(u, v) {
                assert!(!a[0].mask.get(u, v));
            }
        }
    }
}

#[test]
fn thin_parts_are_missed_and_thick_ones_kept() {
    let (frame, m) = scene();
    let model = ErrorModel {
        thin_part_width_px: 6.0,
        thin_part_miss_prob: 1.0,
        ..ErrorModel::default()
    };
    let seg = SimSegmenter::with_errors(model, 3).unwrap();
    assert!(
        seg.segment(&frame, &SegmentQuery::part("hammer", "handle"))
            .unwrap()
            .is_empty()
    );
    let head = seg
        .segment(&frame, &SegmentQuery::part("hammer", "head"))
        .unwrap();
    assert_eq!(head.len(), 1);
    assert_eq!(head[0].mask, m[3]);
    // Whole objects are never "thin parts".
    assert_eq!(
        seg.segment(&frame, &SegmentQuery::object("hammer"))
            .unwrap()
            .len(),
        1
    );
}

#[test]
fn false_instances_and_score_noise() {
    let (frame, m) = scene();
    let model = ErrorModel {
        false_instance_prob: 1.0,
        ..ErrorModel::default()
    };
    let got = SimSegmenter::with_errors(model, 11)
        .unwrap()
        .segment(&frame, &SegmentQuery::object("banana"))
        .unwrap();
    assert_eq!(got.len(), 2);
    assert_eq!(got[0].mask, m[5]);
    assert!((got[0].score - 0.9).abs() < 1e-6 && (got[1].score - 0.5).abs() < 1e-6);
    // The false one is another object's mask.
    assert!(got[1].mask.iou(&m[5]).unwrap() == 0.0);
    assert!([&m[0], &m[1], &m[4]].iter().any(|t| got[1].mask == **t));

    let model = ErrorModel {
        score_noise: 0.08,
        ..ErrorModel::default()
    };
    let mut seen = Vec::new();
    for seed in 0..20 {
        let got = SimSegmenter::with_errors(model.clone(), seed)
            .unwrap()
            .segment(&frame, &SegmentQuery::object("apple"))
            .unwrap();
        assert_eq!(got.len(), 2);
        assert!(got[0].score >= got[1].score);
        for s in &got {
            assert!((0.82..=0.98).contains(&s.score), "{}", s.score);
            seen.push(s.score);
        }
    }
    let spread = seen.iter().cloned().fold(f32::MIN, f32::max)
        - seen.iter().cloned().fold(f32::MAX, f32::min);
    assert!(spread > 0.05, "scores vary: {spread}");
}

#[test]
fn bad_error_models_are_refused() {
    for m in [
        ErrorModel {
            ragged_amplitude_px: -1.0,
            ..ErrorModel::default()
        },
        ErrorModel {
            false_instance_prob: 1.5,
            ..ErrorModel::default()
        },
        ErrorModel {
            boundary_shift_px: f32::NAN,
            ..ErrorModel::default()
        },
        ErrorModel {
            ragged_cell_px: 0.001,
            ..ErrorModel::default()
        },
    ] {
        let e = SimSegmenter::with_errors(m, 0).unwrap_err();
        assert!(matches!(
            e.downcast_backend::<SegError>(),
            Some(SegError::BadErrorModel(_))
        ));
    }
    // The typical model is valid and still finds the apples.
    let (frame, _) = scene();
    let got = SimSegmenter::with_errors(ErrorModel::typical(), 5)
        .unwrap()
        .segment(&frame, &SegmentQuery::object("apple"))
        .unwrap();
    assert!(got.len() >= 2);
}
