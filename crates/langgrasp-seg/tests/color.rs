//! ColorSegmenter on synthetic frames and on the shared real graspnet frame
//! (checked against a banana mask drawn by hand once: tests/data/).

mod common;
use common::*;
use langgrasp_core::nalgebra::Isometry3;
use langgrasp_core::{Mask, PartSegmenter, RgbdFrame, SegmentQuery};
use langgrasp_seg::{AttributeSelect, ColorSegmenter, PartFallback, SegError};
use std::path::PathBuf;

fn paint(frame: &mut RgbdFrame, m: &Mask, rgb: [u8; 3]) {
    for i in m.indices() {
        frame
            .rgb
            .put_pixel(i % m.width(), i / m.width(), image::Rgb(rgb));
    }
}

#[test]
fn synthetic_colours_components_and_parts() {
    let (w, h) = (80, 60);
    let mut frame = plain_frame(w, h);
    let yellow = rect(w, h, 5, 5, 35, 25);
    let red_a = rect(w, h, 45, 5, 75, 25);
    let red_b = rect(w, h, 45, 35, 60, 50);
    paint(&mut frame, &yellow, [240, 210, 40]);
    paint(&mut frame, &red_a, [200, 20, 30]);
    paint(&mut frame, &red_b, [200, 20, 30]);
    // A dark speck inside the yellow patch (a hole to fill) and a stray
    // yellow speck (too small to be an instance).
    frame.rgb.put_pixel(20, 15, image::Rgb([20, 20, 20]));
    frame.rgb.put_pixel(2, 55, image::Rgb([240, 210, 40]));
    let seg = ColorSegmenter {
        min_area_px: 20,
        ..ColorSegmenter::new()
    };

    let b = seg
        .segment(&frame, &SegmentQuery::object("banana"))
        .unwrap();
    assert_eq!(b.len(), 1);
    assert_eq!(b[0].mask, yellow);
    let apples = seg.segment(&frame, &SegmentQuery::object("apple")).unwrap();
    assert_eq!(apples.len(), 2);
    assert_eq!(apples[0].mask, red_a, "larger first");
    assert_eq!(apples[1].mask, red_b);
    assert!(apples[0].score > apples[1].score);

    // A colour attribute overrides the object's colour; an object without a
    // colour needs one.
    let mut q = SegmentQuery::object("mug");
    let e = seg.segment(&frame, &q).unwrap_err();
    assert!(matches!(
        e.downcast_backend::<SegError>(),
        Some(SegError::NoColour { .. })
    ));
    q.attributes = vec!["yellow".into()];
    assert_eq!(seg.segment(&frame, &q).unwrap()[0].mask, yellow);

    // Parts need their own entry; otherwise not found, and the fallback
    // answers with the whole object.
    let q = SegmentQuery::part("apple", "stem");
    assert!(seg.segment(&frame, &q).unwrap().is_empty());
    let fb = PartFallback::new(seg.clone()).segment(&frame, &q).unwrap();
    assert_eq!(fb.len(), 2);
    assert!(fb[0].part_fallback);
    let seg2 = seg.clone().with_object_color("apple.stem", "yellow");
    assert_eq!(seg2.segment(&frame, &q).unwrap()[0].mask, yellow);
}

fn graspnet_dir() -> Option<PathBuf> {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data/real/graspnet_example");
    if dir.join("color.png").is_file() {
        Some(dir)
    } else {
        eprintln!(
            "NOTICE: {} is absent; skipping the real-frame colour test",
            dir.display()
        );
        None
    }
}

fn graspnet_frame(dir: &std::path::Path) -> RgbdFrame {
    RgbdFrame::load(
        dir.join("color.png"),
        dir.join("depth.png"),
        dir.join("intrinsics.json"),
        Isometry3::identity(),
    )
    .unwrap()
}

#[test]
fn real_frame_banana_matches_the_hand_drawn_mask() {
    let Some(dir) = graspnet_dir() else { return };
    let frame = graspnet_frame(&dir);
    let drawn = Mask::load_png(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/graspnet_example_banana.png"),
    )
    .unwrap();
    let seg = ColorSegmenter::new();
    let found = seg
        .segment(&frame, &SegmentQuery::object("banana"))
        .unwrap();
    assert!(!found.is_empty());
    let best = &found[0].mask;
    let iou = best.iou(&drawn).unwrap();
    let mut inter = best.clone();
    let overlap = inter
        .data()
        .iter()
        .zip(drawn.data())
        .filter(|(a, b)| **a != 0 && **b != 0)
        .count();
    inter = drawn.clone();
    let coverage = overlap as f32 / inter.count() as f32;
    let precision = overlap as f32 / best.count() as f32;
    eprintln!(
        "banana: IoU {iou:.3}, coverage {coverage:.3}, precision {precision:.3}, {} px",
        best.count()
    );
    assert!(coverage >= 0.85, "covers {coverage}");
    assert!(precision >= 0.9, "precision {precision}");
    assert!(iou >= 0.8, "IoU {iou}");
    // Other yellow blobs (the crackers printed on the box) score lower.
    assert!(found.iter().skip(1).all(|s| s.score < found[0].score));
}

#[test]
fn real_frame_orange_drill_and_red_box() {
    let Some(dir) = graspnet_dir() else { return };
    let frame = graspnet_frame(&dir);
    let seg = ColorSegmenter::new();
    let drill = seg.segment(&frame, &SegmentQuery::object("drill")).unwrap();
    assert!(!drill.is_empty());
    // The drill (orange body and battery, black grip) lies within
    // u 405..665, v 420..635 of the frame; the red box starts at u ≈ 718.
    for s in drill.iter().take(2) {
        let b = s.mask.bbox().unwrap();
        eprintln!(
            "drill piece: {b:?}, {} px, score {:.3}",
            s.mask.count(),
            s.score
        );
        assert!(
            b.u_min >= 405 && b.u_max <= 665 && b.v_min >= 420 && b.v_max <= 635,
            "{b:?}"
        );
        assert!(s.mask.count() > 3000);
    }
    // The box (u 718..930, v 225..630), asked for by colour: its largest red
    // piece (the crackers printed on it split the red).
    let mut q = SegmentQuery::object("cracker box");
    q.attributes = vec!["red".into()];
    let best = AttributeSelect::new(seg).segment(&frame, &q).unwrap();
    let b = best[0].mask.bbox().unwrap();
    eprintln!("red box: {b:?}, {} px", best[0].mask.count());
    assert!(
        b.u_min >= 700 && b.u_max <= 940 && best[0].mask.count() > 10000,
        "{b:?}"
    );
}
