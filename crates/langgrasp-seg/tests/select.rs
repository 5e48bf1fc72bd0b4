//! Combinators: attribute selection, part fallback, first non-empty.

mod common;
use common::*;
use langgrasp_core::{DepthImage, Mask, PartSegmenter, RgbdFrame, SegmentQuery};
use langgrasp_seg::{AttributeSelect, ColorSegmenter, FirstNonEmpty, PartFallback, SimSegmenter};

const W: u32 = 90;
const H: u32 = 60;

/// Three apples seen by a level camera: A upper left and far (2 m), B lower
/// right and near (0.5 m), C in the middle at 1 m; A is green, B and C red.
fn apples() -> (RgbdFrame, [Mask; 3]) {
    let a = rect(W, H, 5, 5, 25, 20); // 300 px at 2 m
    let b = rect(W, H, 65, 40, 80, 55); // 225 px at 0.5 m
    let c = rect(W, H, 38, 22, 52, 36); // 196 px at 1 m
    let gt = ground_truth(
        W,
        H,
        &[
            Obj {
                label: "apple",
                mask: a.clone(),
                parts: vec![],
            },
            Obj {
                label: "apple",
                mask: b.clone(),
                parts: vec![],
            },
            Obj {
                label: "apple",
                mask: c.clone(),
                parts: vec![],
            },
        ],
    );
    let mut depth = vec![1500u16; (W * H) as usize];
    for (m, d) in [(&a, 2000u16), (&b, 500), (&c, 1000)] {
        for i in m.indices() {
            depth[i as usize] = d;
        }
    }
    let mut frame = plain_frame(W, H);
    frame.depth = DepthImage::new(W, H, depth, 0.001).unwrap();
    frame.camera_to_world = level_camera();
    for (m, col) in [
        (&a, [40u8, 200, 40]),
        (&b, [210, 20, 30]),
        (&c, [210, 20, 30]),
    ] {
        for i in m.indices() {
            frame.rgb.put_pixel(i % W, i / W, image::Rgb(col));
        }
    }
    (frame.with_ground_truth(gt).unwrap(), [a, b, c])
}

fn best(frame: &RgbdFrame, attrs: &[&str]) -> Mask {
    let mut q = SegmentQuery::object("apple");
    q.attributes = attrs.iter().map(|s| s.to_string()).collect();
    let got = AttributeSelect::new(SimSegmenter::new())
        .segment(frame, &q)
        .unwrap();
    assert_eq!(got.len(), 3, "all instances are kept, reordered");
    got[0].mask.clone()
}

#[test]
fn attributes_pick_the_instance() {
    let (frame, [a, b, c]) = apples();
    assert_eq!(best(&frame, &["left"]), a);
    assert_eq!(best(&frame, &["the one on the right"]), b);
    assert_eq!(best(&frame, &["on the top shelf"]), a);
    assert_eq!(best(&frame, &["bottom shelf"]), b);
    assert_eq!(best(&frame, &["middle shelf"]), c);
    assert_eq!(best(&frame, &["nearest"]), b);
    assert_eq!(best(&frame, &["farthest"]), a);
    assert_eq!(best(&frame, &["green"]), a);
    // Metric size: A is 300 px at 2 m, B 225 px at 0.5 m, C 196 px at 1 m —
    // A is also physically largest (300·4 > 196·1 > 225·0.25), B smallest.
    assert_eq!(best(&frame, &["largest"]), a);
    assert_eq!(best(&frame, &["smallest"]), b);
    // Two cues: red and left → C (B is red but on the right).
    assert_eq!(best(&frame, &["red", "left"]), c);
    // No understood cue: the segmenter's order (largest area first on ties).
    assert_eq!(best(&frame, &["shiny"]), a);

    let mut q = SegmentQuery::object("apple");
    q.attributes = vec!["right".into()];
    let one = AttributeSelect::new(SimSegmenter::new())
        .best_only(true)
        .segment(&frame, &q)
        .unwrap();
    assert_eq!(one.len(), 1);
    assert_eq!(one[0].mask, b);
}

#[test]
fn top_without_depth_uses_image_rows() {
    let (mut frame, [a, b, _]) = apples();
    frame.depth = DepthImage::new(W, H, vec![0; (W * H) as usize], 0.001).unwrap();
    assert_eq!(best(&frame, &["top"]), a);
    assert_eq!(best(&frame, &["lower"]), b);
}

#[test]
fn part_fallback_marks_the_whole_object() {
    let h = rect(W, H, 10, 30, 60, 34);
    let head = rect(W, H, 60, 20, 75, 45);
    let mut hammer = h.clone();
    hammer.union_with(&head).unwrap();
    let gt = ground_truth(
        W,
        H,
        &[Obj {
            label: "hammer",
            mask: hammer.clone(),
            parts: vec![("handle", h.clone()), ("head", head)],
        }],
    );
    let frame = plain_frame(W, H).with_ground_truth(gt).unwrap();
    let seg = PartFallback::new(SimSegmenter::new());
    let got = seg
        .segment(&frame, &SegmentQuery::part("hammer", "handle"))
        .unwrap();
    assert_eq!(got[0].mask, h);
    assert!(!got[0].part_fallback && got[0].part.as_deref() == Some("handle"));
    let got = seg
        .segment(&frame, &SegmentQuery::part("hammer", "claw"))
        .unwrap();
    assert_eq!(got.len(), 1);
    assert_eq!(got[0].mask, hammer);
    assert!(got[0].part_fallback && got[0].part.is_none());
    // Nothing at all: still empty.
    assert!(
        seg.segment(&frame, &SegmentQuery::part("mug", "handle"))
            .unwrap()
            .is_empty()
    );
    assert!(seg.name().contains("sim"));
}

#[test]
fn first_non_empty_skips_errors_and_empties() {
    // A real-looking frame without ground truth: the simulated segmenter
    // errors, the colour segmenter answers.
    let mut frame = plain_frame(W, H);
    let m = rect(W, H, 10, 10, 40, 40);
    for i in m.indices() {
        frame
            .rgb
            .put_pixel(i % W, i / W, image::Rgb([240, 210, 40]));
    }
    let chain = FirstNonEmpty::new(vec![
        Box::new(SimSegmenter::new()),
        Box::new(ColorSegmenter::new()),
    ]);
    let got = chain
        .segment(&frame, &SegmentQuery::object("banana"))
        .unwrap();
    assert_eq!(got[0].mask, m);
    // Nobody finds an apple; the first error (no ground truth) is returned.
    let e = chain
        .segment(&frame, &SegmentQuery::object("apple"))
        .unwrap_err();
    assert!(e.downcast_backend::<langgrasp_seg::SegError>().is_some());
}
