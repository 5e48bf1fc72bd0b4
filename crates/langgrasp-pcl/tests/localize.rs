//! Deprojection and the localizers on small synthetic frames.

use langgrasp_core::nalgebra::{Isometry3, Point3};
use langgrasp_core::{
    CameraIntrinsics, DepthImage, Error, Localization, Localizer, Mask, PointCloud, RgbImage,
    RgbdFrame,
};
use langgrasp_pcl::morph::RunMask;
use langgrasp_pcl::{
    BoxLocalizer, DepthRange, ExpansionLocalizer, GlobalLocalizer, MaskLocalizer, PclError,
    SceneContextLocalizer, StructuringElement, deproject_full, deproject_masked, deproject_runs,
    dilate_reference, fill_colors,
};
use std::collections::BTreeSet;

const W: u32 = 48;
const H: u32 = 36;

fn intrinsics() -> CameraIntrinsics {
    CameraIntrinsics::new(W, H, 40.0, 42.0, 23.5, 17.0).unwrap()
}

/// A table at ~0.8 m, a box 10 cm closer (columns 14..30, rows 10..24),
/// a second object right of it, some holes, and a far pixel.
fn frame() -> RgbdFrame {
    let k = intrinsics();
    let mut d = Vec::new();
    for v in 0..H {
        for u in 0..W {
            let mut z = 800 + v * 2;
            if (14..30).contains(&u) && (10..24).contains(&v) {
                z -= 100;
            }
            if (37..44).contains(&u) && (8..26).contains(&v) {
                z -= 60;
            }
            if (u * 13 + v * 7) % 23 == 0 {
                z = 0;
            }
            if u == 2 && v == 2 {
                z = 5000;
            }
            d.push(z as u16);
        }
    }
    let depth = DepthImage::new(W, H, d, 0.001).unwrap();
    let rgb = RgbImage::from_raw(
        W,
        H,
        (0..W * H)
            .flat_map(|i| [(i % 251) as u8, (i / 7 % 256) as u8, 9])
            .collect(),
    )
    .unwrap();
    RgbdFrame::new(rgb, depth, k, Isometry3::identity()).unwrap()
}

/// The box, eroded by 2 px (a segmenter's under-segmentation).
fn mask() -> Mask {
    Mask::from_fn(W, H, |u, v| (16..28).contains(&u) && (12..22).contains(&v))
}

/// Checks the per-point invariants every localizer must meet (colours, when
/// the cloud has them, from the point's pixel) and returns the set of
/// region pixels.
fn check_region(frame: &RgbdFrame, mask: &Mask, loc: &Localization) -> BTreeSet<u32> {
    let k = &frame.intrinsics;
    let r = &loc.region;
    r.validate().unwrap();
    let px = r.pixels.as_ref().expect("pixel channel");
    let raw = frame.rgb.as_raw();
    for (i, (p, &idx)) in r.points.iter().zip(px).enumerate() {
        let (u, v) = (idx % k.width, idx / k.width);
        let z = frame
            .depth
            .depth_m(u, v)
            .expect("a point from a valid pixel");
        let expect = k.deproject(u as f32, v as f32, z);
        assert!((p - expect).norm() < 1e-5, "point {i}: {p} vs {expect}");
        let c = 3 * idx as usize;
        if let Some(colors) = &r.colors {
            assert_eq!(colors[i], [raw[c], raw[c + 1], raw[c + 2]]);
        }
    }
    let set: BTreeSet<u32> = px.iter().copied().collect();
    assert_eq!(set.len(), px.len(), "no duplicate pixels");
    // Target: exactly the region points inside the undilated mask, sorted.
    let target = loc.target.as_ref().expect("target filled");
    let expect: Vec<u32> = px
        .iter()
        .enumerate()
        .filter(|(_, idx)| mask.data()[**idx as usize] != 0)
        .map(|(i, _)| i as u32)
        .collect();
    assert_eq!(target, &expect);
    set
}

fn valid_pixels_of(frame: &RgbdFrame, m: &Mask) -> BTreeSet<u32> {
    m.indices()
        .filter(|&i| frame.depth.data()[i as usize] != 0)
        .collect()
}

#[test]
fn expansion_region_is_the_dilated_mask() {
    let f = frame();
    let m = mask();
    for se in [
        StructuringElement::ellipse(15).unwrap(),
        StructuringElement::square(5).unwrap(),
        StructuringElement::ellipse(31).unwrap(),
    ] {
        let loc = ExpansionLocalizer::new(se.clone())
            .localize(&f, &m)
            .unwrap();
        let set = check_region(&f, &m, &loc);
        assert_eq!(
            set,
            valid_pixels_of(&f, &dilate_reference(&m, &se)),
            "{se:?}"
        );
        assert!(loc.context.is_none());
        assert_eq!(loc.target_len(), valid_pixels_of(&f, &m).len());
    }
    assert_eq!(
        ExpansionLocalizer::default().element,
        StructuringElement::ellipse(15).unwrap()
    );
}

#[test]
fn mask_and_global_regions() {
    let f = frame();
    let m = mask();
    let loc = MaskLocalizer::default().localize(&f, &m).unwrap();
    let set = check_region(&f, &m, &loc);
    assert_eq!(set, valid_pixels_of(&f, &m));
    assert_eq!(loc.target_len(), loc.region.len());

    let loc = GlobalLocalizer::default().localize(&f, &m).unwrap();
    let set = check_region(&f, &m, &loc);
    assert_eq!(set.len(), f.depth.valid_count());
}

#[test]
fn box_region_holds_the_scene_inside_the_grown_box() {
    let f = frame();
    let m = mask();
    let bl = BoxLocalizer::default();
    assert_eq!(bl.margin_m, 0.02);
    let loc = bl.localize(&f, &m).unwrap();
    let set = check_region(&f, &m, &loc);
    // Brute force: every valid pixel whose point is inside the grown box.
    let mask_pts = MaskLocalizer::default().localize(&f, &m).unwrap().region;
    let (lo, hi) = mask_pts.bounds().unwrap();
    let g = langgrasp_core::nalgebra::Vector3::repeat(0.02);
    let (lo, hi) = (lo - g, hi + g);
    let k = &f.intrinsics;
    let mut expect = BTreeSet::new();
    for v in 0..H {
        for u in 0..W {
            if let Some(z) = f.depth.depth_m(u, v) {
                let p = k.deproject(u as f32, v as f32, z);
                if (0..3).all(|i| p[i] >= lo[i] && p[i] <= hi[i]) {
                    expect.insert(v * W + u);
                }
            }
        }
    }
    assert_eq!(set, expect);
    // The box is mostly the object top: the table 10 cm behind is out.
    assert!(set.iter().all(|&i| f.depth.data()[i as usize] < 760));
}

#[test]
fn scene_context_keeps_the_neighbours_for_collisions() {
    let f = frame();
    let m = mask();
    let sc = SceneContextLocalizer::default();
    let loc = sc.localize(&f, &m).unwrap();
    let region = check_region(&f, &m, &loc);
    let expansion = ExpansionLocalizer::default().localize(&f, &m).unwrap();
    assert_eq!(loc.region, expansion.region);
    let ctx = loc.context.as_ref().expect("a context cloud");
    let ctx_px: BTreeSet<u32> = ctx.pixels.as_ref().unwrap().iter().copied().collect();
    assert!(region.is_subset(&ctx_px));
    // The neighbouring object (columns 37..44) is not in the region but is in the context.
    let neighbour = |i: &u32| (37..44).contains(&(i % W));
    assert!(!region.iter().any(neighbour));
    assert!(ctx_px.iter().any(neighbour));
    // And everything in the context is within the radius of the region's
    // bounds, or in front of them (nearer the camera).
    let (lo, hi) = loc.region.bounds().unwrap();
    for p in &ctx.points {
        for i in 0..2 {
            assert!(p[i] >= lo[i] - 0.1 - 1e-6 && p[i] <= hi[i] + 0.1 + 1e-6);
        }
        assert!(p.z <= hi.z + 0.1 + 1e-6);
    }
    let tight = SceneContextLocalizer {
        context_radius_m: 0.0,
        ..SceneContextLocalizer::default()
    };
    let l2 = tight.localize(&f, &m).unwrap();
    assert!(l2.context.unwrap().len() < ctx.len());
}

#[test]
fn scene_context_keeps_what_is_in_front_of_the_region() {
    // a board 0.5 m nearer than the box (far beyond the context radius)
    // above it, outside the dilated mask: it hides the space above the box
    let mut f = frame();
    let d = f.depth.data_mut();
    for v in 0..4 {
        for u in 14..30 {
            d[(v * W + u) as usize] = 200;
        }
    }
    let m = mask();
    let loc = SceneContextLocalizer::default().localize(&f, &m).unwrap();
    let ctx = loc.context.as_ref().unwrap();
    let board: Vec<_> = ctx.points.iter().filter(|p| p.z < 0.25).collect();
    assert!(board.len() >= 40, "{} board points", board.len());
    // but not behind the region beyond the radius (the far pixel at 5 m)
    assert!(ctx.points.iter().all(|p| p.z < 1.0));
    // the region itself is unchanged: the board is not part of it
    let (lo, _) = loc.region.bounds().unwrap();
    assert!(lo.z > 0.6);
}

/// Colours are opt-in: off by default (pixels kept), and `with_colors`
/// gives exactly what `fill_colors` recovers from the pixel indices, for
/// the region and the context, on every localizer.
#[test]
fn colours_are_opt_in_and_recoverable_from_pixels() {
    let f = frame();
    let m = mask();
    let plain = all_localizers();
    let coloured: Vec<Box<dyn Localizer>> = vec![
        Box::new(GlobalLocalizer::default().with_colors(true)),
        Box::new(MaskLocalizer::default().with_colors(true)),
        Box::new(ExpansionLocalizer::default().with_colors(true)),
        Box::new(BoxLocalizer::default().with_colors(true)),
        Box::new(SceneContextLocalizer::default().with_colors(true)),
    ];
    for (p, c) in plain.iter().zip(&coloured) {
        let lp = p.localize(&f, &m).unwrap();
        let lc = c.localize(&f, &m).unwrap();
        assert!(lp.region.colors.is_none(), "{}", p.name());
        assert!(lp.region.pixels.is_some(), "{}", p.name());
        let colors = lc.region.colors.as_ref().expect("colours asked for");
        assert_eq!(colors.len(), lc.region.len(), "{}", c.name());
        check_region(&f, &m, &lc);
        assert_eq!(lc.target, lp.target, "{}", c.name());
        let mut filled = lp.region.clone();
        fill_colors(&mut filled, &f.rgb).unwrap();
        assert_eq!(filled, lc.region, "{}", c.name());
        if let (Some(cp), Some(cc)) = (&lp.context, &lc.context) {
            assert!(cp.colors.is_none());
            let mut filled = cp.clone();
            fill_colors(&mut filled, &f.rgb).unwrap();
            assert_eq!(&filled, cc, "{} context", c.name());
        }
        // The empty results keep the same channels.
        let empty = c.localize(&f, &Mask::new(W, H)).unwrap();
        if c.name() != "global" {
            assert_eq!(empty.region.colors, Some(vec![]), "{}", c.name());
        }
    }
}

#[test]
fn fill_colors_rejects_clouds_it_cannot_colour() {
    let f = frame();
    let mut bare = PointCloud::from_points(vec![Point3::new(0.0, 0.0, 1.0)]);
    let e = fill_colors(&mut bare, &f.rgb).unwrap_err();
    assert!(matches!(e, PclError::InvalidCloud { .. }), "{e}");
    let mut short = bare.clone();
    short.pixels = Some(vec![]);
    assert!(matches!(
        fill_colors(&mut short, &f.rgb),
        Err(PclError::InvalidCloud { .. })
    ));
    let mut outside = bare.clone();
    outside.pixels = Some(vec![W * H]);
    assert!(matches!(
        fill_colors(&mut outside, &f.rgb),
        Err(PclError::InvalidCloud { .. })
    ));
    assert!(outside.colors.is_none(), "left unchanged on error");
    let mut last = bare;
    last.pixels = Some(vec![W * H - 1]);
    fill_colors(&mut last, &f.rgb).unwrap();
    let raw = f.rgb.as_raw();
    let c = 3 * (W * H - 1) as usize;
    assert_eq!(last.colors, Some(vec![[raw[c], raw[c + 1], raw[c + 2]]]));
}

fn all_localizers() -> Vec<Box<dyn Localizer>> {
    vec![
        Box::new(GlobalLocalizer::default()),
        Box::new(MaskLocalizer::default()),
        Box::new(ExpansionLocalizer::default()),
        Box::new(BoxLocalizer::default()),
        Box::new(SceneContextLocalizer::default()),
    ]
}

#[test]
fn empty_mask_and_no_depth_give_empty_regions() {
    let f = frame();
    for l in all_localizers() {
        if l.name() == "global" {
            continue;
        }
        let loc = l.localize(&f, &Mask::new(W, H)).unwrap();
        assert!(loc.region.is_empty(), "{}", l.name());
        assert_eq!(loc.target_len(), 0, "{}", l.name());
    }
    let mut dark = frame();
    dark.depth.data_mut().fill(0);
    for l in all_localizers() {
        let loc = l.localize(&dark, &mask()).unwrap();
        assert!(loc.region.is_empty(), "{}", l.name());
        assert!(loc.context_cloud().is_empty(), "{}", l.name());
    }
}

#[test]
fn size_mismatch_and_bad_intrinsics_are_typed_errors() {
    let f = frame();
    for l in all_localizers() {
        let e = l.localize(&f, &Mask::new(W + 1, H)).unwrap_err();
        assert!(
            matches!(e, Error::SizeMismatch { got_width, .. } if got_width == W + 1),
            "{}: {e}",
            l.name()
        );
        let mut bad = frame();
        bad.intrinsics.fx = f64::NAN;
        assert!(matches!(
            l.localize(&bad, &mask()).unwrap_err(),
            Error::InvalidIntrinsics { .. }
        ));
        bad.intrinsics.fx = 0.0;
        assert!(matches!(
            l.localize(&bad, &mask()).unwrap_err(),
            Error::InvalidIntrinsics { .. }
        ));
    }
    let e = BoxLocalizer {
        margin_m: f32::NAN,
        ..Default::default()
    }
    .localize(&f, &mask())
    .unwrap_err();
    assert!(matches!(
        e.downcast_backend::<PclError>(),
        Some(PclError::InvalidParameter { .. })
    ));
}

#[test]
fn depth_range_limits() {
    let f = frame();
    let k = f.intrinsics;
    let all = deproject_full(&f.depth, &k, None, DepthRange::default()).unwrap();
    assert_eq!(all.len(), f.depth.valid_count());
    let near = deproject_full(&f.depth, &k, None, DepthRange::new(0.0, 0.75).unwrap()).unwrap();
    assert!(near.points.iter().all(|p| p.z <= 0.75));
    let n_expect = f
        .depth
        .data()
        .iter()
        .filter(|&&d| d != 0 && d <= 750)
        .count();
    assert_eq!(near.len(), n_expect);
    let band = deproject_full(&f.depth, &k, None, DepthRange::new(0.7, 0.8).unwrap()).unwrap();
    let n_band = f
        .depth
        .data()
        .iter()
        .filter(|&&d| (700..=800).contains(&d))
        .count();
    assert_eq!(band.len(), n_band);
    assert!(band.points.iter().all(|p| p.z >= 0.7 && p.z <= 0.8));
    let none = deproject_full(&f.depth, &k, None, DepthRange::new(70.0, 80.0).unwrap()).unwrap();
    assert!(none.is_empty());
    for (n, fr) in [(-1.0, 1.0), (f32::NAN, 1.0), (1.0, 0.5), (0.0, f32::NAN)] {
        assert!(matches!(
            DepthRange::new(n, fr),
            Err(PclError::InvalidParameter { .. })
        ));
    }
    // The far pixel (5 m) is kept without limits and dropped with them.
    assert!(all.points.iter().any(|p| p.z > 4.0));
    let loc = GlobalLocalizer {
        range: DepthRange::new(0.1, 2.0).unwrap(),
        ..Default::default()
    }
    .localize(&f, &mask())
    .unwrap();
    assert!(loc.region.points.iter().all(|p| p.z <= 2.0));
}

#[test]
fn deproject_functions_check_sizes() {
    let f = frame();
    let k = f.intrinsics;
    let small = DepthImage::new(4, 4, vec![1; 16], 0.001).unwrap();
    assert!(matches!(
        deproject_full(&small, &k, None, DepthRange::default()),
        Err(PclError::SizeMismatch {
            what: "depth image",
            ..
        })
    ));
    let rgb = RgbImage::new(3, 3);
    assert!(matches!(
        deproject_full(&f.depth, &k, Some(&rgb), DepthRange::default()),
        Err(PclError::SizeMismatch {
            what: "rgb image",
            ..
        })
    ));
    assert!(matches!(
        deproject_masked(&f.depth, &k, None, DepthRange::default(), &Mask::new(2, 2)),
        Err(PclError::SizeMismatch { what: "mask", .. })
    ));
    let runs = RunMask::full(3, 3);
    assert!(matches!(
        deproject_runs(&f.depth, &k, None, DepthRange::default(), &runs, None),
        Err(PclError::SizeMismatch { .. })
    ));
    let masked =
        deproject_masked(&f.depth, &k, Some(&f.rgb), DepthRange::default(), &mask()).unwrap();
    assert_eq!(masked.len(), valid_pixels_of(&f, &mask()).len());
    assert!(masked.colors.is_some());
    // Row-major order of pixels.
    let px = masked.pixels.unwrap();
    assert!(px.windows(2).all(|w| w[0] < w[1]));
    let p0 = masked.points[0];
    assert!(p0.z > 0.0 && p0 != Point3::origin());
}
