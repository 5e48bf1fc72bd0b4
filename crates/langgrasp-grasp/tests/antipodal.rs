//! Known geometry gives known grasps.

mod common;

use common::*;
use langgrasp_core::{Error, GraspDetector, GraspPurpose, Gripper, Localization, PointCloud};
use langgrasp_grasp::{AntipodalConfig, AntipodalGraspDetector, GraspError};
use nalgebra::{Point3, Vector3};

fn detector() -> AntipodalGraspDetector {
    AntipodalGraspDetector::new(AntipodalConfig::default()).unwrap()
}

fn assert_collision_free(grasps: &[langgrasp_core::Grasp], context: &PointCloud) {
    let gripper = Gripper::default();
    for (i, g) in grasps.iter().enumerate() {
        if let Some(p) = hits(g, &gripper, &context.points) {
            panic!("grasp {i} collides with the context at {p}: {g:?}");
        }
        assert!(g.width_m <= gripper.max_opening_m + 1e-6);
        g.validate().unwrap();
    }
}

/// A 4 × 12 × 10 cm box standing on a table, turned 20° about the vertical:
/// only the 4 cm side fits the 8.5 cm opening.
#[test]
fn box_is_grasped_across_its_width_only() {
    let a = 20f32.to_radians();
    let ew = Vector3::new(a.cos(), a.sin(), 0.0);
    let el = Vector3::new(-a.sin(), a.cos(), 0.0);
    let eh = Vector3::z();
    let bx = box_surface(
        Point3::new(0.0, 0.0, 0.05),
        [ew, el, eh],
        [0.02, 0.06, 0.05],
        0.002,
    );
    let table = plane_z(0.0, (-0.2, 0.2), (-0.2, 0.2), 0.004);
    let ctx = merge(&[&bx, &table]);
    let loc = Localization {
        region: bx.clone(),
        context: Some(ctx.clone()),
        target: None,
    };
    let grasps = detector().detect(&loc, &intent("box")).unwrap();
    assert!(grasps.len() >= 3, "{} grasps", grasps.len());
    for g in &grasps {
        eprintln!(
            "score {:.3} x.ew {:.2} x.el {:.2} x.eh {:.2} z {:?} w {:.3} d {:.3} c {:?}",
            g.score,
            g.closing_axis().dot(&ew),
            g.closing_axis().dot(&el),
            g.closing_axis().dot(&eh),
            g.approach().as_slice(),
            g.width_m,
            g.depth_m,
            g.center().coords.as_slice()
        );
    }
    assert_collision_free(&grasps, &ctx);
    for (i, g) in grasps.iter().enumerate() {
        let x = g.closing_axis();
        // never along the 10 cm height (a finger would be under the box)
        assert!(
            x.dot(&eh).abs() < 30f32.to_radians().cos(),
            "grasp {i}: x = {x}"
        );
        // along the 12 cm length only as a corner pinch, never mid-box
        let c_el = (g.center() - Point3::new(0.0, 0.0, 0.05)).dot(&el);
        assert!(
            x.dot(&el).abs() < 30f32.to_radians().cos() || c_el.abs() > 0.035,
            "grasp {i} closes across the 12 cm length at {c_el} m from the middle: x = {x}"
        );
        // it holds the box: points between the fingers
        assert!(between_fingers(g, &Gripper::default(), &bx.points).len() >= 10);
        assert_eq!(g.target.as_ref().unwrap().object, "box");
    }
    for g in &grasps[..5] {
        assert!(
            g.closing_axis().dot(&ew).abs() > 20f32.to_radians().cos(),
            "top grasps close across the 4 cm width: {}",
            g.closing_axis()
        );
    }
    // best first
    assert!(grasps.windows(2).all(|w| w[0].score >= w[1].score - 1e-6));
}

/// A 3 cm handle lying on the table: grasps close through its axis.
#[test]
fn cylinder_is_grasped_through_its_axis() {
    let dir = Vector3::new(1.0, 1.0, 0.0).normalize();
    let c = Point3::new(0.0, 0.0, 0.015);
    let cyl = cylinder_surface(c, dir, 0.015, 0.14, 0.002);
    let table = plane_z(0.0, (-0.2, 0.2), (-0.2, 0.2), 0.004);
    let ctx = merge(&[&cyl, &table]);
    let loc = Localization {
        region: cyl.clone(),
        context: Some(ctx.clone()),
        target: None,
    };
    let grasps = detector().detect(&loc, &intent("screwdriver")).unwrap();
    assert!(grasps.len() >= 3);
    assert_collision_free(&grasps, &ctx);
    for (i, g) in grasps.iter().take(5).enumerate() {
        let x = g.closing_axis();
        assert!(
            x.dot(&dir).abs() < 20f32.to_radians().sin(),
            "grasp {i}: closing {x} not ⊥ axis"
        );
        // the approach line passes through the axis
        let z = g.approach();
        let o = g.center();
        let w = z.cross(&dir);
        let dist = if w.norm() < 1e-3 {
            (o - c).cross(&dir).norm()
        } else {
            ((o - c).dot(&w) / w.norm()).abs()
        };
        assert!(
            dist < 0.006,
            "grasp {i}: approach line {dist} m from the axis"
        );
        // the opening fits a 3 cm handle
        assert!(g.width_m > 0.03 && g.width_m < 0.06, "width {}", g.width_m);
    }
}

/// Walls and a shelf close around an apple in a cabinet: nothing collides.
#[test]
fn nothing_returned_collides_with_the_context() {
    let c = Point3::new(0.0, 0.0, 0.04);
    let apple = sphere_surface(c, 0.04, 0.002);
    let shelf = plane_z(0.0, (-0.15, 0.15), (-0.15, 0.15), 0.003);
    // (the board over the apple starts just behind its front, where the
    // camera, 45° up in front, still sees the apple under it)
    let above = plane_z(0.13, (-0.15, 0.15), (-0.02, 0.15), 0.003);
    let wall = plane_x(0.07, (-0.15, 0.15), (0.0, 0.13), 0.003);
    let neighbour = box_surface(
        Point3::new(-0.085, 0.0, 0.05),
        [Vector3::x(), Vector3::y(), Vector3::z()],
        [0.025, 0.04, 0.05],
        0.003,
    );
    let ctx = merge(&[&apple, &shelf, &above, &wall, &neighbour]);
    let loc = Localization {
        region: apple.clone(),
        context: Some(ctx.clone()),
        target: None,
    };
    let grasps = detector().detect(&loc, &intent("apple")).unwrap();
    assert!(!grasps.is_empty());
    assert_collision_free(&grasps, &ctx);
    // the same scene with the region as its only context does produce
    // grasps that hit the walls: the context is what excludes them
    let bare = detector()
        .detect(&Localization::from_region(apple.clone()), &intent("apple"))
        .unwrap();
    assert!(
        bare.iter()
            .any(|g| hits(g, &Gripper::default(), &ctx.points).is_some())
    );
}

#[test]
fn empty_or_sparse_region_gives_no_grasp() {
    let d = detector();
    let empty = d
        .detect(&Localization::default(), &intent("apple"))
        .unwrap();
    assert!(empty.is_empty());
    let sparse = PointCloud::from_points(vec![
        Point3::new(0.0, 0.0, 0.0),
        Point3::new(0.01, 0.0, 0.0),
        Point3::new(0.0, 0.01, 0.0),
        Point3::new(0.0, 0.0, 0.01),
    ]);
    assert!(
        d.detect(&Localization::from_region(sparse), &intent("apple"))
            .unwrap()
            .is_empty()
    );
    // many points in one voxel are still too sparse
    let clump = PointCloud::from_points(vec![Point3::new(0.1, 0.1, 0.1); 500]);
    assert!(
        d.detect(&Localization::from_region(clump), &intent("apple"))
            .unwrap()
            .is_empty()
    );
    // a target that names no point
    let cyl = cylinder_surface(
        Point3::new(0.0, 0.0, 0.015),
        Vector3::x(),
        0.015,
        0.1,
        0.003,
    );
    let loc = Localization {
        region: cyl,
        context: None,
        target: Some(vec![]),
    };
    assert!(d.detect(&loc, &intent("pen")).unwrap().is_empty());
}

/// A handle lying left–right on the table, the user on its left or its
/// right: with the handover term weighted as much as the quality (the
/// default leans less), the handover grasp approaches toward the user (the
/// hand comes from the far side, the item is presented to them).
#[test]
fn handover_selection_flips_with_the_users_side() {
    let handle = cylinder_surface(
        Point3::new(0.0, 0.0, 0.015),
        Vector3::x(),
        0.015,
        0.16,
        0.002,
    );
    let table = plane_z(0.0, (-0.2, 0.2), (-0.2, 0.2), 0.004);
    let ctx = merge(&[&handle, &table]);
    let loc = Localization {
        region: handle,
        context: Some(ctx.clone()),
        target: None,
    };
    let d = AntipodalGraspDetector::new(AntipodalConfig {
        task: langgrasp_grasp::TaskConfig {
            handover_weight: 0.6,
            ..Default::default()
        },
        ..AntipodalConfig::default()
    })
    .unwrap();
    let mut sides = Vec::new();
    for user_x in [0.6f32, -0.6] {
        let mut it = intent("screwdriver");
        it.purpose = GraspPurpose::Handover;
        it.user_position = Some(Point3::new(user_x, 0.0, 0.2));
        let grasps = d.detect(&loc, &it).unwrap();
        assert!(!grasps.is_empty());
        assert_collision_free(&grasps, &ctx);
        let top = grasps[0].approach();
        assert!(
            top.x * user_x.signum() > 0.3,
            "user at x = {user_x}: approach {top}"
        );
        sides.push(top.x);
    }
    assert!(sides[0] > 0.0 && sides[1] < 0.0);
    // a plain pick does not care about the user
    let mut it = intent("screwdriver");
    it.user_position = Some(Point3::new(0.6, 0.0, 0.2));
    let a = d.detect(&loc, &it).unwrap();
    it.user_position = Some(Point3::new(-0.6, 0.0, 0.2));
    assert_eq!(a, d.detect(&loc, &it).unwrap());
}

/// A hammer-like object: handle (target) and head (not). With the part
/// named, every grasp closes on handle points only; without, some grasps
/// take the head.
#[test]
fn part_restricted_grasps_close_only_on_target_points() {
    let handle = cylinder_surface(
        Point3::new(0.0, 0.0, 0.015),
        Vector3::x(),
        0.015,
        0.16,
        0.002,
    );
    let head = box_surface(
        Point3::new(0.095, 0.0, 0.015),
        [Vector3::x(), Vector3::y(), Vector3::z()],
        [0.015, 0.05, 0.015],
        0.002,
    );
    let table = plane_z(0.0, (-0.2, 0.25), (-0.2, 0.2), 0.004);
    let region = merge(&[&handle, &head]);
    let target: Vec<u32> = (0..handle.len() as u32).collect();
    let ctx = merge(&[&region, &table]);
    let mut loc = Localization {
        region: region.clone(),
        context: Some(ctx.clone()),
        target: Some(target),
    };
    let mut it = intent("hammer");
    it.part = Some("handle".into());
    let d = detector();
    let grasps = d.detect(&loc, &it).unwrap();
    assert!(grasps.len() >= 3);
    assert_collision_free(&grasps, &ctx);
    let gripper = Gripper::default();
    for (i, g) in grasps.iter().enumerate() {
        let inside = between_fingers(g, &gripper, &region.points);
        let on_handle = inside.iter().filter(|&&k| k < handle.len()).count();
        assert!(on_handle >= 10, "grasp {i} holds {on_handle} handle points");
        assert!(
            on_handle as f32 >= 0.9 * inside.len() as f32,
            "grasp {i} closes on {} head points",
            inside.len() - on_handle
        );
        assert_eq!(g.target.as_ref().unwrap().part.as_deref(), Some("handle"));
    }
    loc.target = None;
    it.part = None;
    let any = d.detect(&loc, &it).unwrap();
    assert!(any.iter().any(|g| {
        let inside = between_fingers(g, &gripper, &region.points);
        inside.iter().filter(|&&k| k >= handle.len()).count() * 2 > inside.len()
    }));
}

#[test]
fn deterministic_for_a_seed() {
    let cyl = cylinder_surface(
        Point3::new(0.0, 0.0, 0.015),
        Vector3::x(),
        0.015,
        0.1,
        0.002,
    );
    let loc = Localization::from_region(cyl);
    let d = detector();
    let a = d.detect(&loc, &intent("pen")).unwrap();
    assert_eq!(a, d.detect(&loc, &intent("pen")).unwrap());
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    assert_eq!(a, pool.install(|| d.detect(&loc, &intent("pen")).unwrap()));
    let b = d.with_seed(7).detect(&loc, &intent("pen")).unwrap();
    assert!(!b.is_empty());
    assert_ne!(a, b, "another seed samples other points");
}

#[test]
fn bad_inputs_are_typed_errors() {
    let d = detector();
    let cyl = cylinder_surface(
        Point3::new(0.0, 0.0, 0.015),
        Vector3::x(),
        0.015,
        0.1,
        0.003,
    );
    let loc = Localization {
        region: cyl.clone(),
        context: None,
        target: Some(vec![0, cyl.len() as u32]),
    };
    let e = d.detect(&loc, &intent("pen")).unwrap_err();
    assert!(matches!(e, Error::InvalidInput { .. }), "{e}");
    let mut nan = cyl.clone();
    nan.points[3].x = f32::NAN;
    assert!(
        d.detect(&Localization::from_region(nan), &intent("pen"))
            .is_err()
    );
    let mut it = intent("pen");
    it.up = Vector3::zeros();
    assert!(
        d.detect(&Localization::from_region(cyl.clone()), &it)
            .is_err()
    );
    let mut bad_normals = cyl;
    bad_normals.normals = Some(vec![Vector3::z(); 3]);
    assert!(
        d.detect(&Localization::from_region(bad_normals), &intent("pen"))
            .is_err()
    );
    for cfg in [
        AntipodalConfig {
            voxel_m: 0.0,
            ..Default::default()
        },
        AntipodalConfig {
            samples: 0,
            ..Default::default()
        },
        AntipodalConfig {
            tilts_deg: vec![95.0],
            ..Default::default()
        },
        AntipodalConfig {
            friction_coef: f32::NAN,
            ..Default::default()
        },
        AntipodalConfig {
            width_margin_m: 0.001,
            ..Default::default()
        },
        AntipodalConfig {
            support_width_margin_m: 0.001,
            ..Default::default()
        },
        AntipodalConfig {
            support_width_margin_m: 0.05,
            ..Default::default()
        },
        AntipodalConfig {
            gripper: Gripper {
                max_opening_m: -1.0,
                ..Gripper::default()
            },
            ..Default::default()
        },
    ] {
        assert!(matches!(
            AntipodalGraspDetector::new(cfg),
            Err(GraspError::InvalidConfig { .. })
        ));
    }
}

/// Region normals, when given, are used (here: flipped normals make every
/// contact non-antipodal, which lowers the scores).
#[test]
fn given_normals_are_used() {
    let c = Point3::new(0.0, 0.0, 0.015);
    let mut cyl = cylinder_surface(c, Vector3::x(), 0.015, 0.1, 0.002);
    let outward: Vec<Vector3<f32>> = cyl
        .points
        .iter()
        .map(|p| Vector3::new(0.0, p.y - c.y, p.z - c.z).normalize())
        .collect();
    cyl.normals = Some(outward.clone());
    let d = detector();
    let good = d
        .detect(&Localization::from_region(cyl.clone()), &intent("pen"))
        .unwrap();
    cyl.normals = Some(outward.iter().map(|n| -n).collect());
    let bad = d
        .detect(&Localization::from_region(cyl), &intent("pen"))
        .unwrap();
    assert!(!good.is_empty());
    assert!(bad.first().is_none_or(|b| b.score < good[0].score - 0.1));
}

/// A 1 cm pen lying on a table whose points carry ±2.5 mm of depth noise,
/// inside a dilated region that holds table points too: the support plane
/// lets the fingertips stop just above the table (a point-only test finds
/// no depth there), and no part of the swept gripper goes below it.
#[test]
fn thin_item_on_a_noisy_table_is_grasped_above_the_table() {
    let dir = Vector3::new(1.0, 0.3, 0.0).normalize();
    let c = Point3::new(0.0, 0.0, 0.005);
    let pen = cylinder_surface(c, dir, 0.005, 0.14, 0.0015);
    let mut table = plane_z(0.0, (-0.2, 0.2), (-0.2, 0.2), 0.003);
    // deterministic pseudo-noise in [−2.5, 2.5] mm
    for (i, p) in table.points.iter_mut().enumerate() {
        p.z += 0.0025
            * ((i as f32 * 12.9898).sin() * 43_758.547)
                .rem_euclid(1.0)
                .mul_add(2.0, -1.0);
    }
    // the region: the pen (target) and the table points within 3 cm of it
    let near: Vec<Point3<f32>> = table
        .points
        .iter()
        .copied()
        .filter(|p| (p - c).cross(&dir).norm() < 0.03 && (p - c).dot(&dir).abs() < 0.1)
        .collect();
    let mut region = pen.clone();
    region.points.extend_from_slice(&near);
    let loc = Localization {
        region,
        context: Some(merge(&[&pen, &table])),
        target: Some((0..pen.len() as u32).collect()),
    };
    let cfg = AntipodalConfig::default();
    let grasps = AntipodalGraspDetector::new(cfg.clone())
        .unwrap()
        .detect(&loc, &intent("pen"))
        .unwrap();
    assert!(!grasps.is_empty(), "no grasp on the pen");
    let gripper = Gripper::default();
    for (i, g) in grasps.iter().take(5).enumerate() {
        // every corner of the swept boxes stays above the true table
        for w in swept_corners(g, &gripper, cfg.approach_sweep_m) {
            assert!(
                w.z > 0.0005,
                "grasp {i}: gripper corner at z = {} ({w:?}) of {g:?}",
                w.z
            );
        }
        // pen points between the fingers
        assert!(
            between_fingers(g, &gripper, &pen.points).len() >= 5,
            "grasp {i}"
        );
    }
    // the best closes across the pen
    let x = grasps[0].closing_axis();
    assert!(
        x.dot(&dir).abs() < 30f32.to_radians().sin(),
        "best closes along {x}"
    );
    // without the plane, the noisy table points block every top-down hand
    let plain = AntipodalGraspDetector::new(AntipodalConfig {
        support_plane: false,
        ..cfg
    })
    .unwrap()
    .detect(&loc, &intent("pen"))
    .unwrap();
    assert!(
        plain.len() < grasps.len(),
        "{} grasps without the plane, {} with it",
        plain.len(),
        grasps.len()
    );
}

/// A wall 8 mm thick, 10 cm long and 6 cm tall standing on a table (the
/// side of a tray), its top 1 cm band a part of its own ("rim"). Asked for
/// the rim, the fingertips stop at the band's bottom: deeper, the pads
/// would meet the body first. Asked for the whole wall, they go deeper.
#[test]
fn a_part_grasp_stops_where_the_part_ends() {
    let wall = box_surface(
        Point3::new(0.0, 0.0, 0.03),
        [Vector3::x(), Vector3::y(), Vector3::z()],
        [0.05, 0.004, 0.03],
        0.002,
    );
    let table = plane_z(0.0, (-0.2, 0.2), (-0.2, 0.2), 0.004);
    let band_bottom = 0.05;
    let target: Vec<u32> = (0..wall.len() as u32)
        .filter(|&i| wall.points[i as usize].z >= band_bottom)
        .collect();
    let ctx = merge(&[&wall, &table]);
    let mut loc = Localization {
        region: wall.clone(),
        context: Some(ctx.clone()),
        target: Some(target),
    };
    // "tray" is not in the catalogue: its parts are taken as asked
    let mut it = intent("tray");
    it.part = Some("rim".into());
    let d = detector();
    let grasps = d.detect(&loc, &it).unwrap();
    assert!(!grasps.is_empty(), "no grasp on the rim");
    assert_collision_free(&grasps, &ctx);
    let tip = |g: &langgrasp_core::Grasp| g.pose * Point3::new(0.0, 0.0, g.depth_m);
    // (the cap is along the approach: the fingertips' centre of a hand
    // tilted 30° may sit a few millimetres below the band's bottom edge)
    for (i, g) in grasps.iter().enumerate() {
        assert!(
            tip(g).z >= band_bottom - 0.005,
            "grasp {i}: fingertips at z = {:.4}, below the rim: {g:?}",
            tip(g).z
        );
    }
    loc.target = None;
    it.part = None;
    let whole = d.detect(&loc, &it).unwrap();
    assert!(
        whole.iter().any(|g| tip(g).z < band_bottom - 0.01),
        "no grasp of the whole wall reaches below the band"
    );
}

/// A pen lying 3.5 cm beside a taller box: a hand opened wide would hit
/// the box before its fingertips reach the pen, and the pen's side
/// normals point away from `up`. The hand is pre-shaped to the pen and
/// approaches straight down.
#[test]
fn a_thin_item_beside_a_neighbour_is_grasped_from_above() {
    let dir = Vector3::x();
    let c = Point3::new(0.0, 0.0, 0.006);
    let pen = cylinder_surface(c, dir, 0.006, 0.14, 0.0015);
    let neighbour = box_surface(
        Point3::new(0.0, 0.035 + 0.02, 0.03),
        [Vector3::x(), Vector3::y(), Vector3::z()],
        [0.06, 0.02, 0.03],
        0.003,
    );
    let table = plane_z(0.0, (-0.2, 0.2), (-0.2, 0.2), 0.003);
    let ctx = merge(&[&pen, &neighbour, &table]);
    let loc = whole_target(&pen, &ctx);
    let grasps = detector().detect(&loc, &intent("pen")).unwrap();
    assert!(!grasps.is_empty(), "no grasp on the pen");
    assert_collision_free(&grasps, &ctx);
    let gripper = Gripper::default();
    let g = &grasps[0];
    assert!(between_fingers(g, &gripper, &pen.points).len() >= 5);
    assert!(g.width_m < gripper.max_opening_m - 0.01, "{g:?}");
    assert!(g.closing_axis().dot(&dir).abs() < 0.5, "{g:?}");
}

/// A pen lying on a shelf and pointing at a camera 25° above it: the camera
/// sees its upper half and its sides down to the widest line, where the
/// pads of a hand from above meet it, 4 mm above the fingertips. The
/// normals seen there lean up only because the camera is above: the
/// contacts are level, and the pen is grasped across its axis.
#[test]
fn a_pen_pointing_at_a_low_camera_is_grasped_across() {
    let cam = Point3::new(0.0, -0.5, 0.23);
    let (r, zc) = (0.0055f32, 0.006f32);
    let mut pts = Vec::new();
    for i in 0..48 {
        let t = std::f32::consts::TAU * i as f32 / 48.0;
        let n = Vector3::new(t.cos(), 0.0, t.sin());
        for j in 0..=93 {
            let p = Point3::new(r * t.cos(), -0.07 + 0.0015 * j as f32, zc + r * t.sin());
            if n.dot(&(cam - p)) > 0.0 {
                pts.push(p);
            }
        }
    }
    let pen = PointCloud::from_points(pts);
    let table = plane_z(0.0, (-0.2, 0.2), (-0.2, 0.2), 0.003);
    let ctx = merge(&[&pen, &table]);
    let loc = whole_target(&pen, &ctx);
    let mut it = intent("pen");
    it.camera_position = cam;
    let grasps = detector().detect(&loc, &it).unwrap();
    assert!(!grasps.is_empty(), "no grasp on the pen");
    assert_collision_free(&grasps, &ctx);
    let g = &grasps[0];
    assert!(g.closing_axis().dot(&Vector3::y()).abs() < 0.3, "{g:?}");
    assert!(
        between_fingers(g, &Gripper::default(), &pen.points).len() >= 5,
        "{g:?}"
    );
}

/// A 7 mm rod (a screwdriver's shaft, pointing at the camera) whose mask
/// misses the outer 1.5 mm of each side, as a segmenter does on a part a
/// few pixels wide: those points
/// are the part's own edge, not another part, and the shaft is grasped.
/// A neighbour's points are no target for all that: with the rod's
/// points all unlabelled but a stub 3 cm away, no grasp closes on the rod.
#[test]
fn a_thin_part_is_grasped_despite_its_mislabelled_edges() {
    let dir = Vector3::y();
    let c = Point3::new(0.0, 0.0, 0.0035);
    // (the lateral surface: its ends are some other part's business)
    let rod = PointCloud::from_points(
        cylinder_surface(c, dir, 0.0035, 0.1, 0.001)
            .points
            .into_iter()
            .filter(|p| p.y.abs() < 0.0495)
            .collect(),
    );
    let table = plane_z(0.0, (-0.2, 0.2), (-0.2, 0.2), 0.003);
    let ctx = merge(&[&rod, &table]);
    let core: Vec<u32> = (0..rod.len() as u32)
        .filter(|&i| rod.points[i as usize].x.abs() < 0.002)
        .collect();
    assert!(core.len() * 2 < rod.len(), "the mask keeps the minority");
    let mut it = intent("screwdriver");
    it.part = Some("shaft".into());
    let loc = Localization {
        region: rod.clone(),
        context: Some(ctx.clone()),
        target: Some(core),
    };
    let grasps = detector().detect(&loc, &it).unwrap();
    assert!(!grasps.is_empty(), "no grasp on the shaft");
    assert_collision_free(&grasps, &ctx);
    assert!(grasps[0].closing_axis().dot(&dir).abs() < 0.3);
    // only a stub 3 cm from the rod is the target: the rod is another item
    let stub = box_surface(
        Point3::new(0.045, 0.0, 0.005),
        [Vector3::x(), Vector3::y(), Vector3::z()],
        [0.01, 0.005, 0.005],
        0.002,
    );
    let mut region = stub.clone();
    region.points.extend_from_slice(&rod.points);
    let loc = Localization {
        region,
        context: Some(merge(&[&stub, &rod, &table])),
        target: Some((0..stub.len() as u32).collect()),
    };
    let grasps = detector().detect(&loc, &intent("box")).unwrap();
    let gripper = Gripper::default();
    for g in &grasps {
        assert!(
            between_fingers(g, &gripper, &rod.points).len()
                <= between_fingers(g, &gripper, &stub.points).len().max(1),
            "a grasp closes mostly on the rod: {g:?}"
        );
    }
}

/// The wall of a tray (10 cm long, 8 mm thick, 6 cm tall, its top 1 cm the
/// "rim") behind a 4.8 cm box, seen by a camera 8 cm above the table: the
/// camera sees the rim band and nothing of the wall below it (the box
/// hides the front face, the wall its own back). Nothing seen says the
/// body goes on below the rim, but nothing says the space there is free
/// either: the pads would go on into what the camera could not see, so
/// the fingertips stop at the rim.
#[test]
fn a_part_grasp_stops_where_the_camera_cannot_see_past_the_part() {
    let cam = Point3::new(0.0, -0.5, 0.08);
    let (band_bottom, top) = (0.05f32, 0.06f32);
    let step = 0.002f32;
    let grid = |n: f32| (0..=(n / step).round() as i32).map(move |i| i as f32 * step);
    // the occluder: y in [-0.055, -0.045], z up to 0.048
    let hidden = |p: &Point3<f32>| {
        let t = (-0.045 - cam.y) / (p.y - cam.y);
        (0.0..1.0).contains(&t) && cam.z + (p.z - cam.z) * t < 0.048 && p.y > -0.045
    };
    let mut wall = Vec::new();
    for u in grid(0.1) {
        for v in grid(top) {
            let p = Point3::new(u - 0.05, -0.004, v);
            if !hidden(&p) {
                wall.push(p);
            }
        }
        for w in grid(0.008) {
            wall.push(Point3::new(u - 0.05, w - 0.004, top));
        }
    }
    let mut occ = Vec::new();
    for u in grid(0.2) {
        for v in grid(0.048) {
            occ.push(Point3::new(u - 0.1, -0.055, v));
        }
        for w in grid(0.01) {
            occ.push(Point3::new(u - 0.1, w - 0.055, 0.048));
        }
    }
    let table: Vec<Point3<f32>> = plane_z(0.0, (-0.2, 0.2), (-0.2, 0.2), 0.004)
        .points
        .into_iter()
        .filter(|p| p.y < -0.055 || p.x.abs() > 0.1)
        .collect();
    let target: Vec<u32> = (0..wall.len() as u32)
        .filter(|&i| wall[i as usize].z >= band_bottom)
        .collect();
    assert!(
        wall.iter().all(|p| p.z > band_bottom - 0.005),
        "the camera sees the wall's body"
    );
    let wall = PointCloud::from_points(wall);
    let ctx = merge(&[
        &wall,
        &PointCloud::from_points(occ),
        &PointCloud::from_points(table),
    ]);
    let loc = Localization {
        region: wall.clone(),
        context: Some(ctx.clone()),
        target: Some(target),
    };
    let mut it = intent("tray");
    it.part = Some("rim".into());
    it.camera_position = cam;
    let grasps = detector().detect(&loc, &it).unwrap();
    assert!(!grasps.is_empty(), "no grasp on the rim");
    assert_collision_free(&grasps, &ctx);
    for (i, g) in grasps.iter().enumerate() {
        let tip = g.pose * Point3::new(0.0, 0.0, g.depth_m);
        assert!(
            tip.z >= band_bottom - 0.005,
            "grasp {i}: fingertips at z = {:.4}, below the rim: {g:?}",
            tip.z
        );
    }
}

/// A curved rod lying on a shelf (a C of 8 mm rod, 2.5 cm radius, open
/// toward −x), seen by a camera 28° above the shelf, a box standing 1 cm
/// outside its middle. Over the hand's opening the C's principal axis is
/// its chord (along y): right at the middle, which the box leaves no room
/// to pinch, and along the rod toward the ends. A hand from above must
/// close across the rod where it is, along the rod's own direction at the
/// sample.
#[test]
fn a_curved_rod_is_pinched_across_where_it_is() {
    let cam = Point3::new(0.0, -0.57, 0.31);
    let (radius, rod) = (0.025f32, 0.004f32);
    let half = std::f32::consts::FRAC_PI_2;
    let centre_at = |a: f32| Point3::new(radius * a.cos(), radius * a.sin(), rod);
    let mut pts = Vec::new();
    for i in 0..=80 {
        let a = -half + std::f32::consts::PI * i as f32 / 80.0;
        let m = Vector3::new(a.cos(), a.sin(), 0.0);
        for j in 0..24 {
            let b = std::f32::consts::TAU * j as f32 / 24.0;
            let n = m * b.cos() + Vector3::z() * b.sin();
            let p = centre_at(a) + n * rod;
            if n.dot(&(cam - p)) > 0.0 {
                pts.push(p);
            }
        }
    }
    let c_rod = PointCloud::from_points(pts);
    let table = plane_z(0.0, (-0.15, 0.15), (-0.15, 0.15), 0.003);
    let axes = [Vector3::x(), Vector3::y(), Vector3::z()];
    let block = box_surface(
        Point3::new(0.05, 0.0, 0.02),
        axes,
        [0.01, 0.02, 0.02],
        0.003,
    );
    let ctx = merge(&[&c_rod, &table, &block]);
    let loc = whole_target(&c_rod, &ctx);
    let mut it = intent("rod");
    it.camera_position = cam;
    let grasps = detector().detect(&loc, &it).unwrap();
    assert!(!grasps.is_empty(), "no grasp on the rod");
    assert_collision_free(&grasps, &ctx);
    let g = &grasps[0];
    // the rod's centre line nearest the grasp, and its direction there
    let c = g.pose.translation.vector;
    let (mut best, mut tangent) = (f32::INFINITY, Vector3::x());
    for i in 0..=720 {
        let a = -half + std::f32::consts::PI * i as f32 / 720.0;
        let q = centre_at(a);
        let d = ((q.x - c.x).powi(2) + (q.y - c.y).powi(2)).sqrt();
        if d < best {
            best = d;
            tangent = Vector3::new(-a.sin(), a.cos(), 0.0);
        }
    }
    assert!(best < 0.008, "the grasp is {best} m off the rod: {g:?}");
    assert!(g.width_m < 0.03, "{g:?}");
    assert!(
        g.closing_axis().dot(&tangent).abs() < 0.4,
        "closing along the rod: {g:?}"
    );
}

/// The report accounts for every orientation and every candidate, names
/// the reasons that apply: a 12 cm ball is wider than the 8.5 cm opening
/// every way, so nothing is returned and `TooWide` is what stopped the
/// hand; the same detection without a report gives the same grasps.
#[test]
fn the_report_says_why_nothing_was_found() {
    let ball = sphere_surface(Point3::new(0.0, 0.0, 0.06), 0.06, 0.004);
    let table = plane_z(0.0, (-0.2, 0.2), (-0.2, 0.2), 0.004);
    let ctx = merge(&[&ball, &table]);
    let loc = whole_target(&ball, &ctx);
    let det = detector();
    let (grasps, report) = det.detect_with_report(&loc, &intent("box")).unwrap();
    assert!(grasps.is_empty(), "{grasps:?}");
    assert_eq!(report.returned, 0);
    assert!(report.samples > 0 && report.target_points > 0, "{report}");
    let rejected: usize = report.rejected.iter().map(|(_, n)| n).sum();
    assert_eq!(
        report.orientations,
        report.candidates + rejected,
        "{report}"
    );
    let most = report.rejected.iter().max_by_key(|(_, n)| *n).unwrap();
    assert_eq!(most.0, langgrasp_grasp::Rejection::TooWide, "{report}");
    assert!(
        report.to_string().contains("wider than the opening"),
        "{report}"
    );
    // the pipeline's "no grasp" message carries the same sentence
    let why = det.explain_empty(&loc, &intent("box")).unwrap();
    assert_eq!(why, report.to_string());

    // a box that fits: candidates, and each is accounted for
    let small = box_surface(
        Point3::new(0.0, 0.0, 0.05),
        [Vector3::x(), Vector3::y(), Vector3::z()],
        [0.02, 0.06, 0.05],
        0.003,
    );
    let ctx = merge(&[&small, &table]);
    let loc = whole_target(&small, &ctx);
    let (grasps, report) = det.detect_with_report(&loc, &intent("box")).unwrap();
    assert!(!grasps.is_empty());
    assert_eq!(report.returned, grasps.len());
    assert_eq!(
        report.candidates,
        report.duplicates + report.collisions + report.unexamined + report.returned,
        "{report}"
    );
    let rejected: usize = report.rejected.iter().map(|(_, n)| n).sum();
    assert_eq!(report.orientations, report.candidates + rejected);
    assert_eq!(det.detect(&loc, &intent("box")).unwrap(), grasps);

    // too few target points: nothing tried
    let few = PointCloud::from_points(small.points[..3].to_vec());
    let (grasps, report) = det
        .detect_with_report(&Localization::from_region(few), &intent("box"))
        .unwrap();
    assert!(grasps.is_empty());
    assert_eq!(
        report,
        langgrasp_grasp::DetectionReport {
            seen_target_points: 3,
            ..Default::default()
        }
    );
    assert!(report.to_string().contains("too few"), "{report}");
}

/// The box of `box_is_grasped_across_its_width_only`, seen from the
/// camera: of its two 10 × 12 cm faces, the one turned away was not seen.
/// A hand closing square across the 4 cm width opens past the seen face by
/// the width margin, and past the unseen one by at least 2 mm more (that
/// face lies somewhere beyond the edge of the top face that was seen).
#[test]
fn an_unseen_jaw_gets_room_for_the_face_it_did_not_see() {
    let a = 20f32.to_radians();
    let ew = Vector3::new(a.cos(), a.sin(), 0.0);
    let el = Vector3::new(-a.sin(), a.cos(), 0.0);
    let c = Point3::new(0.0, 0.0, 0.05);
    let bx = box_surface(c, [ew, el, Vector3::z()], [0.02, 0.06, 0.05], 0.002);
    // the +ew face is turned away from the camera: no point in its middle
    assert!(!bx.points.iter().any(|p| {
        (p - c).dot(&ew) > 0.02 - 1e-4 && (p - c).dot(&el).abs() < 0.05 && p.z < 0.09
    }));
    let table = plane_z(0.0, (-0.2, 0.2), (-0.2, 0.2), 0.004);
    let ctx = merge(&[&bx, &table]);
    let grasps = detector()
        .detect(&whole_target(&bx, &ctx), &intent("box"))
        .unwrap();
    let margin = AntipodalConfig::default().width_margin_m;
    let square: Vec<_> = grasps
        .iter()
        .filter(|g| g.closing_axis().dot(&ew).abs() > 0.995)
        .collect();
    assert!(square.len() >= 3, "{} grasps square across", square.len());
    for g in square {
        // the fingers' inner faces along `ew`, and their room past each face
        let centre = (g.center() - c).dot(&ew);
        let half = g.width_m * 0.5 * g.closing_axis().dot(&ew).abs();
        let (seen, unseen) = (half - centre - 0.02, centre + half - 0.02);
        assert!(seen > margin - 5e-4, "seen side {seen}: {g:?}");
        assert!(unseen > margin + 0.0015, "unseen side {unseen}: {g:?}");
    }
}

/// A 2.4 × 1.6 cm bar 12 cm long (a knife's handle) lying on a table
/// turned `tilt_deg` about the bar's axis (positive: up toward the bar's
/// side turned away from the camera), seen with the table around it:
/// the localization, the bar's centre, the direction across it toward the
/// unseen side, and the table's normal.
fn bar_on_table(tilt_deg: f32) -> (Localization, Point3<f32>, Vector3<f32>, Vector3<f32>) {
    let a = 25f32.to_radians();
    let ew = Vector3::new(a.cos(), a.sin(), 0.0);
    let el = Vector3::new(-a.sin(), a.cos(), 0.0);
    let c = Point3::new(0.0, 0.0, 0.008);
    // the −ew side faces the camera, the +ew side is turned away
    assert!((camera() - c).dot(&ew) < -0.1);
    let bar = box_surface(c, [ew, el, Vector3::z()], [0.012, 0.06, 0.008], 0.002);
    let table = plane_z(0.0, (-0.2, 0.2), (-0.2, 0.2), 0.003);
    let near: Vec<Point3<f32>> = table
        .points
        .iter()
        .copied()
        .filter(|p| (p - c).dot(&ew).abs() < 0.03 && (p - c).dot(&el).abs() < 0.08)
        .collect();
    let tilt = nalgebra::Rotation3::from_axis_angle(
        &nalgebra::Unit::new_normalize(el),
        -tilt_deg.to_radians(),
    );
    let turn =
        |pts: &[Point3<f32>]| PointCloud::from_points(pts.iter().map(|p| tilt * p).collect());
    let (bar, table, near) = (turn(&bar.points), turn(&table.points), turn(&near));
    let mut region = bar.clone();
    region.points.extend_from_slice(&near.points);
    let loc = Localization {
        region,
        context: Some(merge(&[&bar, &table])),
        target: Some((0..bar.len() as u32).collect()),
    };
    (loc, tilt * c, tilt * ew, tilt * Vector3::z())
}

/// The hands from straight above closing square across the bar of
/// [`bar_on_table`], each with its room past the bar's seen and unseen
/// sides.
fn square_across_bar(
    grasps: &[langgrasp_core::Grasp],
    c: Point3<f32>,
    ew: Vector3<f32>,
) -> Vec<(&langgrasp_core::Grasp, f32, f32)> {
    let square: Vec<_> = grasps
        .iter()
        .filter(|g| {
            g.approach().dot(&Vector3::z()) < -0.99 && g.closing_axis().dot(&ew).abs() > 0.99
        })
        .map(|g| {
            let centre = (g.center() - c).dot(&ew);
            let half = g.width_m * 0.5 * g.closing_axis().dot(&ew).abs();
            (g, half - centre - 0.012, centre + half - 0.012)
        })
        .collect();
    assert!(
        square.len() >= 2,
        "{} top-down hands square across",
        square.len()
    );
    square
}

/// The bar of [`bar_on_table`] on a level table: the best hands come from
/// above and stop with their fingertips just above the table, among
/// whatever else lies on it: past the side that was seen they open
/// `support_width_margin_m`, not the larger `width_margin_m`; past the
/// unseen side they keep the full margin (and 2 mm more, for where that
/// side lies).
#[test]
fn a_hand_stopped_by_the_support_opens_less_past_a_side_it_saw() {
    let (loc, c, ew, _) = bar_on_table(0.0);
    // (room past the seen side, room past the unseen side) of each top-down
    // hand closing square across the bar
    let rooms = |support_width_margin_m: f32| -> Vec<(f32, f32)> {
        let cfg = AntipodalConfig {
            support_width_margin_m,
            ..AntipodalConfig::default()
        };
        let grasps = AntipodalGraspDetector::new(cfg)
            .unwrap()
            .detect(&loc, &intent("bar"))
            .unwrap();
        square_across_bar(&grasps, c, ew)
            .into_iter()
            .map(|(g, seen, unseen)| {
                // fingertips just above the table
                let tip = g.center() + g.approach() * g.depth_m;
                assert!(tip.z < 0.006, "fingertips at {}: {g:?}", tip.z);
                (seen, unseen)
            })
            .collect()
    };
    let cfg = AntipodalConfig::default();
    let (swm, wm) = (cfg.support_width_margin_m, cfg.width_margin_m);
    assert!(swm + 0.002 < wm);
    for (seen, unseen) in rooms(swm) {
        assert!((seen - swm).abs() < 5e-4, "seen side {seen}");
        assert!(unseen > wm + 0.0015, "unseen side {unseen}");
    }
    // with the support margin as large as the other, the seen side gets it
    for (seen, _) in rooms(wm) {
        assert!((seen - wm).abs() < 5e-4, "seen side {seen}");
    }
}

/// The bar of [`bar_on_table`] on a table tilted 4° up toward its unseen
/// side (`up` is still vertical): a hand from straight above, widened past
/// that side, would bring the fingertip there under the clearance; it
/// stops that much higher instead, and is still found.
#[test]
fn a_widened_hand_on_a_tilted_support_stops_higher() {
    let (loc, c, ew, n) = bar_on_table(4.0);
    assert!(ew.z > 0.06);
    let cfg = AntipodalConfig::default();
    let grasps = detector().detect(&loc, &intent("bar")).unwrap();
    let gripper = Gripper::default();
    for (g, _, unseen) in square_across_bar(&grasps, c, ew) {
        // past the unseen side the full margin, and every corner of the
        // swept gripper the clearance above the tilted table
        assert!(
            unseen > cfg.width_margin_m + 0.0015,
            "unseen side {unseen}: {g:?}"
        );
        for w in swept_corners(g, &gripper, cfg.approach_sweep_m) {
            let h = w.coords.dot(&n);
            assert!(
                h > cfg.support_clearance_m - 2e-4,
                "corner {h} above the table: {g:?}"
            );
        }
    }
}
