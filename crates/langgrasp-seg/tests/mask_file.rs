//! MaskFileSegmenter: folders of masks named by label, label maps with a
//! legend, and the typed errors for wrong size, missing label, unreadable PNG.

mod common;
use common::*;
use langgrasp_core::{Error, Mask, PartSegmenter, SegmentQuery};
use langgrasp_seg::{MaskFileSegmenter, MissingLabel, PartFallback, SegError};
use std::path::Path;

const W: u32 = 48;
const H: u32 = 32;

fn write(dir: &Path, name: &str, m: &Mask) {
    m.save_png(dir.join(name)).unwrap();
}

#[test]
fn folder_of_masks() {
    let dir = temp_dir("folder");
    let b0 = rect(W, H, 2, 2, 10, 10);
    let b1 = rect(W, H, 12, 2, 30, 12);
    let handle = rect(W, H, 2, 20, 30, 23);
    let head = rect(W, H, 30, 16, 40, 28);
    write(&dir, "banana.png", &b0);
    write(&dir, "banana_1.png", &b1);
    write(&dir, "hammer.handle.png", &handle);
    write(&dir, "hammer.head.png", &head);
    write(&dir, "water-bottle.png", &rect(W, H, 40, 0, 48, 10));
    std::fs::write(dir.join("README.txt"), "not a mask").unwrap();
    let frame = plain_frame(W, H);
    let seg = MaskFileSegmenter::from_dir(&dir);

    let bananas = seg
        .segment(&frame, &SegmentQuery::object("banana"))
        .unwrap();
    assert_eq!(bananas.len(), 2);
    assert_eq!(bananas[0].mask, b0);
    assert_eq!(bananas[1].mask, b1);

    let h = seg
        .segment(&frame, &SegmentQuery::part("hammer", "handle"))
        .unwrap();
    assert_eq!(h.len(), 1);
    assert_eq!(h[0].mask, handle);
    assert_eq!(h[0].part.as_deref(), Some("handle"));
    // The whole hammer is the union of its parts.
    let whole = seg
        .segment(&frame, &SegmentQuery::object("hammer"))
        .unwrap();
    let mut u = handle.clone();
    u.union_with(&head).unwrap();
    assert_eq!(whole[0].mask, u);
    // "water bottle" from "water-bottle.png".
    assert_eq!(
        seg.segment(&frame, &SegmentQuery::object("water bottle"))
            .unwrap()
            .len(),
        1
    );

    // The object has masks but not this part: not found (empty), and the
    // fallback gives the whole object.
    assert!(
        seg.segment(&frame, &SegmentQuery::part("banana", "peel"))
            .unwrap()
            .is_empty()
    );
    let fb = PartFallback::new(seg.clone())
        .segment(&frame, &SegmentQuery::part("banana", "peel"))
        .unwrap();
    assert_eq!(fb.len(), 2);
    assert!(fb.iter().all(|s| s.part_fallback && s.part.is_none()));
}

#[test]
fn missing_label_is_a_typed_error_unless_asked_otherwise() {
    let dir = temp_dir("missing");
    write(&dir, "banana.png", &rect(W, H, 2, 2, 10, 10));
    let frame = plain_frame(W, H);
    let e = MaskFileSegmenter::from_dir(&dir)
        .segment(&frame, &SegmentQuery::object("apple"))
        .unwrap_err();
    match e.downcast_backend::<SegError>() {
        Some(SegError::MissingLabel { label, .. }) => assert_eq!(label, "apple"),
        other => panic!("{other:?}"),
    }
    let empty = MaskFileSegmenter::from_dir(&dir)
        .with_missing_label(MissingLabel::Empty)
        .segment(&frame, &SegmentQuery::object("apple"))
        .unwrap();
    assert!(empty.is_empty());
    // A folder that does not exist.
    let e = MaskFileSegmenter::from_dir(dir.join("nope"))
        .segment(&frame, &SegmentQuery::object("apple"))
        .unwrap_err();
    assert!(matches!(e, Error::Io { .. }));
}

#[test]
fn wrong_size_unreadable_png_and_bad_names() {
    let dir = temp_dir("bad");
    write(&dir, "banana.png", &rect(W + 1, H, 2, 2, 10, 10));
    std::fs::write(dir.join("apple.png"), b"\x89PNG\r\n\x1a\n garbage").unwrap();
    let frame = plain_frame(W, H);
    let seg = MaskFileSegmenter::from_dir(&dir);
    let e = seg
        .segment(&frame, &SegmentQuery::object("banana"))
        .unwrap_err();
    assert!(
        matches!(e, Error::SizeMismatch { expected_width: W, got_width, .. } if got_width == W + 1),
        "{e:?}"
    );
    let e = seg
        .segment(&frame, &SegmentQuery::object("apple"))
        .unwrap_err();
    assert!(matches!(e, Error::Image { .. }), "{e:?}");

    let dir = temp_dir("badname");
    write(&dir, "hammer.handle.left.png", &rect(W, H, 2, 2, 10, 10));
    let e = MaskFileSegmenter::from_dir(&dir)
        .segment(&frame, &SegmentQuery::object("hammer"))
        .unwrap_err();
    assert!(matches!(
        e.downcast_backend::<SegError>(),
        Some(SegError::BadMaskName { .. })
    ));
}

fn write_label_map(path: &Path, w: u32, h: u32, ids: &[u16]) {
    let img = image::ImageBuffer::<image::Luma<u16>, _>::from_raw(w, h, ids.to_vec()).unwrap();
    image::DynamicImage::ImageLuma16(img).save(path).unwrap();
}

#[test]
fn label_map_and_legend() {
    let dir = temp_dir("labelmap");
    let handle = rect(W, H, 2, 20, 30, 23);
    let head = rect(W, H, 30, 16, 40, 28);
    let b0 = rect(W, H, 2, 2, 10, 10);
    let b1 = rect(W, H, 12, 2, 30, 12);
    let mut ids = vec![0u16; (W * H) as usize];
    for (m, id) in [(&b0, 1u16), (&b1, 2), (&handle, 300), (&head, 301)] {
        for i in m.indices() {
            ids[i as usize] = id;
        }
    }
    let map = dir.join("labels.png");
    write_label_map(&map, W, H, &ids);
    let legend = dir.join("legend.json");
    std::fs::write(
        &legend,
        r#"[{"id": 1, "object": "banana"},
            {"id": 2, "object": "banana", "instance": 1},
            {"id": 300, "object": "hammer", "part": "handle"},
            {"id": 301, "object": "hammer", "part": "head"}]"#,
    )
    .unwrap();
    let frame = plain_frame(W, H);
    let seg = MaskFileSegmenter::from_label_map(&map, &legend);
    let b = seg
        .segment(&frame, &SegmentQuery::object("banana"))
        .unwrap();
    assert_eq!(b.len(), 2);
    assert_eq!((b[0].mask.clone(), b[1].mask.clone()), (b0, b1));
    let h = seg
        .segment(&frame, &SegmentQuery::part("hammer", "head"))
        .unwrap();
    assert_eq!(h[0].mask, head);
    let whole = seg
        .segment(&frame, &SegmentQuery::object("hammer"))
        .unwrap();
    assert_eq!(whole[0].mask.count(), handle.count() + head.count());
    assert!(
        seg.segment(&frame, &SegmentQuery::part("hammer", "claw"))
            .unwrap()
            .is_empty()
    );
    let e = seg
        .segment(&frame, &SegmentQuery::object("apple"))
        .unwrap_err();
    assert!(matches!(
        e.downcast_backend::<SegError>(),
        Some(SegError::MissingLabel { .. })
    ));

    // A pixel value the legend does not list.
    ids[0] = 7;
    let map2 = dir.join("labels2.png");
    write_label_map(&map2, W, H, &ids);
    let e = MaskFileSegmenter::from_label_map(&map2, &legend)
        .segment(&frame, &SegmentQuery::object("banana"))
        .unwrap_err();
    assert!(
        matches!(
            e.downcast_backend::<SegError>(),
            Some(SegError::BadLegend { .. })
        ),
        "{e:?}"
    );

    // Wrong size.
    let small = dir.join("small.png");
    write_label_map(&small, W / 2, H, &ids[..(W / 2 * H) as usize]);
    let e = MaskFileSegmenter::from_label_map(&small, &legend)
        .segment(&frame, &SegmentQuery::object("banana"))
        .unwrap_err();
    assert!(matches!(e, Error::SizeMismatch { .. }), "{e:?}");

    // A repeated id, and a malformed legend.
    let dup = dir.join("dup.json");
    std::fs::write(
        &dup,
        r#"[{"id": 1, "object": "banana"}, {"id": 1, "object": "apple"}]"#,
    )
    .unwrap();
    let e = MaskFileSegmenter::from_label_map(&map, &dup)
        .segment(&frame, &SegmentQuery::object("banana"))
        .unwrap_err();
    assert!(matches!(
        e.downcast_backend::<SegError>(),
        Some(SegError::BadLegend { .. })
    ));
    let broken = dir.join("broken.json");
    std::fs::write(&broken, r#"[{"id": 1}]"#).unwrap();
    let e = MaskFileSegmenter::from_label_map(&map, &broken)
        .segment(&frame, &SegmentQuery::object("banana"))
        .unwrap_err();
    assert!(matches!(e, Error::Json { .. }));

    // An RGB "label map" is refused; an unreadable one is an image error.
    let rgb = dir.join("rgb.png");
    image::RgbImage::new(W, H).save(&rgb).unwrap();
    let e = MaskFileSegmenter::from_label_map(&rgb, &legend)
        .segment(&frame, &SegmentQuery::object("banana"))
        .unwrap_err();
    assert!(matches!(e, Error::Image { .. }));
}
