//! End-to-end tests of the simulated world: camera, labels, judge and arm.

use langgrasp_core::{
    ArmBackend, ArmCommand, ArmFailure, Error, FrameSource, Grasp, GraspTarget, Motion,
    SafetyViolation, SceneKind,
};
use langgrasp_sim::camera::look_at;
use langgrasp_sim::{
    GraspOutcome, MeshFormat, MeshFrame, NoiseModel, ObjectStatus, Scene, SceneObject, SceneSpec,
    SimArm, SimCamera, SimError, SimWorld, WorldEvent,
};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use std::sync::Arc;

fn at(x: f32, y: f32, z: f32) -> Isometry3<f32> {
    Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::identity())
}

fn world_with(kind: SceneKind, items: &[(&str, Isometry3<f32>)]) -> Arc<SimWorld> {
    let scene = Scene {
        kind,
        seed: 0,
        objects: items
            .iter()
            .map(|(n, p)| SceneObject {
                name: n.to_string(),
                pose: *p,
            })
            .collect(),
    };
    Arc::new(SimWorld::new(scene).unwrap())
}

fn target(object: &str, part: Option<&str>) -> GraspTarget {
    GraspTarget {
        object: object.into(),
        part: part.map(Into::into),
    }
}

/// Has the arm execute `grasp` and lift the item by `lift_m`; panics if
/// it fails.
fn grasp_and_lift(arm: &SimArm, grasp: Grasp, lift_m: f32) {
    arm.execute(&ArmCommand::Grasp {
        grasp,
        lift_m,
        motion: Motion::default(),
    })
    .unwrap();
}

/// Top-down grasp closing along world y.
fn top_down(c: Point3<f32>, width: f32, depth: f32) -> Grasp {
    Grasp::from_axes(c, -Vector3::z(), Vector3::y(), width, depth, 0.02).unwrap()
}

#[test]
fn rendered_depth_matches_analytic_distances() {
    // A sponge (a 0.10 × 0.07 × 0.03 m box) seen straight from above.
    let world = world_with(SceneKind::Table, &[("sponge", at(0.3, 0.0, 0.0))]);
    let pose = look_at(Point3::new(0.3, 0.0, 0.65), Point3::new(0.3, 0.0, 0.0)).unwrap();
    let cam = SimCamera::new(world.clone())
        .with_resolution(160, 90)
        .unwrap()
        .with_pose(pose)
        .unwrap()
        .with_noise(None);
    let frame = cam.capture_frame().unwrap();
    let gt = frame.ground_truth.clone().unwrap();
    let mut on_box = 0;
    for v in 0..90u32 {
        for u in 0..160u32 {
            let i = (v * 160 + u) as usize;
            let d = frame.depth.depth_m(u, v).unwrap();
            let want = if gt.instance_ids[i] == 1 { 0.62 } else { 0.65 };
            if gt.instance_ids[i] == 1 {
                on_box += 1;
            }
            assert!((d - want).abs() < 0.001, "pixel ({u},{v}): {d} vs {want}");
        }
    }
    // the top face projects to about (0.10 × 0.07) · (f / 0.62)² pixels
    let f = 644.0 * 160.0 / 1280.0;
    let expected = 0.10 * 0.07 * (f / 0.62f32).powi(2);
    assert!(
        (on_box as f32 - expected).abs() < 0.25 * expected,
        "{on_box} vs {expected}"
    );

    // A tilted camera: every table pixel matches the ray–plane intersection.
    let pose = look_at(Point3::new(0.0, 0.1, 0.6), Point3::new(0.3, -0.05, 0.0)).unwrap();
    let cam = SimCamera::new(world)
        .with_resolution(96, 54)
        .unwrap()
        .with_pose(pose)
        .unwrap()
        .with_noise(None);
    let r = cam.render().unwrap();
    let k = cam.intrinsics();
    let mut checked = 0;
    for v in 0..54 {
        for u in 0..96 {
            let i = v * 96 + u;
            if r.ground_truth.instance_ids[i] != 0 || r.depth_m[i] == 0.0 {
                continue;
            }
            let dc = Vector3::new(
                (u as f32 - k.cx as f32) / k.fx as f32,
                (v as f32 - k.cy as f32) / k.fy as f32,
                1.0,
            );
            let dw = pose.rotation * dc;
            let t = -pose.translation.vector.z / dw.z; // z_cam = t because dc.z = 1
            assert!(
                (r.depth_m[i] - t).abs() < 1e-4,
                "({u},{v}) {} vs {t}",
                r.depth_m[i]
            );
            checked += 1;
        }
    }
    assert!(checked > 3000, "{checked}");
}

#[test]
fn labels_agree_with_depth_and_deproject_onto_the_surface() {
    for kind in [SceneKind::Table, SceneKind::Cabinet] {
        let world = Arc::new(SimWorld::from_spec(&SceneSpec::new(kind, 5)).unwrap());
        let cam = SimCamera::new(world.clone())
            .with_resolution(128, 72)
            .unwrap()
            .with_noise(None);
        let frame = cam.capture().unwrap();
        let gt = frame.ground_truth.clone().unwrap();
        gt.validate().unwrap();
        let exact_depth = cam.render().unwrap().depth_m;
        assert_eq!(gt.instances.len(), world.objects().len());
        let mut seen = std::collections::HashSet::new();
        let (mut labelled, mut outliers) = (0usize, 0usize);
        for v in 0..72u32 {
            for u in 0..128u32 {
                let i = (v * 128 + u) as usize;
                let (inst, part) = (gt.instance_ids[i], gt.part_ids[i]);
                if inst == 0 {
                    assert_eq!(part, 0);
                    continue;
                }
                seen.insert(inst);
                assert!(part > 0);
                assert_eq!(
                    gt.parts[part as usize - 1].instance,
                    inst,
                    "part belongs to its instance"
                );
                let z = frame
                    .depth
                    .depth_m(u, v)
                    .expect("a labelled pixel has depth");
                let exact = exact_depth[i];
                let pe =
                    frame.camera_to_world * frame.intrinsics.deproject(u as f32, v as f32, exact);
                let de = world.distance_to_object_m(inst as usize - 1, &pe).unwrap();
                labelled += 1;
                if de > 1e-4 {
                    outliers += 1;
                }
                assert!(
                    de < 0.006,
                    "exact: {kind:?} ({u},{v}) {} {de}",
                    gt.instances[inst as usize - 1].object
                );
                let p_cam = frame.intrinsics.deproject(u as f32, v as f32, z);
                let p = frame.camera_to_world * p_cam;
                let d = world.distance_to_object_m(inst as usize - 1, &p).unwrap();
                assert!(
                    d < 0.006 && (de > 1e-4 || d < 0.001),
                    "{kind:?} pixel ({u},{v}) of {} is {d} m off its surface",
                    gt.instances[inst as usize - 1].object
                );
            }
        }
        assert!(seen.len() >= 3, "{kind:?}: {} items in view", seen.len());
        // every pixel within 0.1 mm of its surface
        // land up to 5 mm off the surface; all others within 0.1 mm.
        assert!(
            outliers == 0,
            "{kind:?}: {outliers} of {labelled} pixels off the surface"
        );
    }
}

#[test]
fn noise_is_seeded_grows_with_depth_and_can_be_switched_off() {
    let world = world_with(SceneKind::Table, &[("sponge", at(0.3, 0.0, 0.0))]);
    let pose = look_at(Point3::new(0.3, 0.25, 0.65), Point3::new(0.3, 0.25, 0.0)).unwrap();
    let only_noise = NoiseModel {
        shadows: false,
        edge_dropout: 0.0,
        holes: 0,
        seed: 9,
        ..NoiseModel::default()
    };
    let mk = || {
        SimCamera::new(world.clone())
            .with_resolution(160, 90)
            .unwrap()
            .with_pose(pose)
            .unwrap()
            .with_noise(Some(only_noise))
    };
    let (a, b) = (mk(), mk());
    let (fa, fb) = (a.capture_frame().unwrap(), b.capture_frame().unwrap());
    assert_eq!(fa.depth, fb.depth, "same seed, same noise");
    let fa2 = a.capture_frame().unwrap();
    assert_ne!(fa.depth, fa2.depth, "the next capture draws new noise");
    // flat table at 0.65 m: measured spread matches σ = z² σ_d / (f b)
    let exact = a.render().unwrap();
    let mut r = exact.depth_m.clone();
    let mut sum2 = 0.0f64;
    let mut n = 0;
    a.apply_noise(&only_noise, &mut r, 77);
    for (x, e) in r.iter().zip(&exact.depth_m) {
        if *e > 0.0 {
            sum2 += f64::from(x - e).powi(2);
            n += 1;
        }
    }
    let sd = (sum2 / f64::from(n)).sqrt() as f32;
    let fx = a.intrinsics().fx as f32;
    let want = only_noise.sigma_m(0.65, fx);
    assert!((sd - want).abs() < 0.2 * want, "σ {sd} vs {want}");
    assert!(only_noise.sigma_m(1.3, fx) > 3.9 * only_noise.sigma_m(0.65, fx));
    let off = SimCamera::new(world)
        .with_resolution(160, 90)
        .unwrap()
        .with_pose(pose)
        .unwrap()
        .with_noise(None);
    let want: Vec<u16> = exact
        .depth_m
        .iter()
        .map(|z| (z * 1000.0).round() as u16)
        .collect();
    assert_eq!(off.capture_frame().unwrap().depth.data(), &want[..]);
}

#[test]
fn stereo_shadow_falls_left_of_a_foreground_object() {
    let world = world_with(SceneKind::Table, &[("water bottle", at(0.3, 0.0, 0.0))]);
    let pose = look_at(Point3::new(0.3, 0.0, 0.65), Point3::new(0.3, 0.0, 0.0)).unwrap();
    let cam = SimCamera::new(world)
        .with_resolution(160, 90)
        .unwrap()
        .with_pose(pose)
        .unwrap();
    let shadows_only = NoiseModel {
        disparity_sigma_px: 0.0,
        edge_dropout: 0.0,
        holes: 0,
        ..NoiseModel::default()
    };
    let exact = cam.render().unwrap();
    let mut d = exact.depth_m.clone();
    cam.apply_noise(&shadows_only, &mut d, 0);
    let row = 45usize;
    let cols: Vec<usize> = (0..160)
        .filter(|&u| exact.ground_truth.instance_ids[row * 160 + u] == 1)
        .collect();
    let (first, last) = (cols[0], *cols.last().unwrap());
    let dropped: Vec<usize> = (0..160)
        .filter(|&u| exact.depth_m[row * 160 + u] > 0.0 && d[row * 160 + u] == 0.0)
        .collect();
    assert!(!dropped.is_empty(), "a shadow band exists");
    assert!(
        dropped.iter().all(|&u| u < first),
        "shadow {dropped:?} left of the bottle at {first}..{last}"
    );
    // band width f b (1/z_f − 1/z_b) behind the bottle's left edge
    let f = 644.0 * 160.0 / 1280.0;
    let (zf, zb) = (exact.depth_m[row * 160 + first], 0.65);
    let want = f * 0.095 * (1.0 / zf - 1.0 / zb);
    assert!(
        (dropped.len() as f32 - want).abs() <= 1.5,
        "{} px vs {want}",
        dropped.len()
    );
}

#[test]
fn camera_looking_away_is_a_typed_error() {
    let world = Arc::new(SimWorld::from_spec(&SceneSpec::new(SceneKind::Table, 1)).unwrap());
    let up = look_at(Point3::new(0.3, 0.0, 0.5), Point3::new(0.3, 0.0, 2.0)).unwrap();
    let cam = SimCamera::new(world.clone())
        .with_resolution(64, 36)
        .unwrap()
        .with_pose(up)
        .unwrap();
    assert!(matches!(cam.capture_frame(), Err(SimError::NothingInView)));
    let e = cam.capture().unwrap_err();
    assert!(
        matches!(
            e.downcast_backend::<SimError>(),
            Some(SimError::NothingInView)
        ),
        "{e}"
    );
    let nan = Isometry3::from_parts(
        Translation3::new(f32::NAN, 0.0, 0.0),
        UnitQuaternion::identity(),
    );
    assert!(matches!(
        SimCamera::new(world.clone()).with_pose(nan),
        Err(SimError::InvalidCamera { .. })
    ));
    assert!(look_at(Point3::new(0.0, 0.0, 1.0), Point3::new(0.0, 0.0, 1.0)).is_err());
    assert!(SimCamera::new(world).with_resolution(0, 10).is_err());
}

#[test]
fn a_good_mug_body_grasp_succeeds_and_the_mug_is_lifted_and_placed() {
    let world = world_with(
        SceneKind::Table,
        &[("mug", at(0.3, 0.0, 0.0)), ("apple", at(0.3, 0.25, 0.0))],
    );
    let g = top_down(Point3::new(0.3, 0.0, 0.08), 0.084, 0.02);
    let j = world.judge_grasp(&g, &target("mug", Some("body")), 0.5);
    assert_eq!(j.outcome, GraspOutcome::Success, "{}", j.reason);
    assert!(j.force_closure);
    assert_eq!(j.part.as_deref(), Some("body"));
    let w = j.contact_width_m.unwrap();
    assert!((w - 0.08).abs() < 0.002, "contact width {w}");
    // pure: nothing changed
    assert!(world.held().is_none());

    let arm = SimArm::new(world.clone());
    let mut grasp = g.clone();
    grasp.target = Some(target("mug", Some("body")));
    let rep = arm
        .execute(&ArmCommand::Grasp {
            grasp: grasp.clone(),
            lift_m: 0.1,
            motion: Motion::default(),
        })
        .unwrap();
    assert_eq!(rep.holding.as_deref(), Some("mug"));
    let mug = world.object(0).unwrap();
    assert_eq!(mug.status, ObjectStatus::Held);
    assert!((mug.pose.translation.vector.z - 0.1).abs() < 1e-5, "lifted");
    // the camera sees it where it is now
    let cam = SimCamera::new(world.clone())
        .with_resolution(128, 72)
        .unwrap()
        .with_noise(None);
    let f = cam.capture_frame().unwrap();
    let gt = f.ground_truth.unwrap();
    let i = gt.instance_ids.iter().position(|&k| k == 1).unwrap();
    let (u, v) = ((i % 128) as f32, (i / 128) as f32);
    let p = f.camera_to_world
        * f.intrinsics
            .deproject(u, v, f.depth.depth_m(u as u32, v as u32).unwrap());
    assert!(world.distance_to_object_m(0, &p).unwrap() < 0.002);

    // place it on the free table spot
    let spot = world.place_targets().table;
    let mut pose = world.held().unwrap().gripper_pose;
    pose.translation.vector = Vector3::new(spot.x, spot.y, 0.085);
    arm.execute(&ArmCommand::Place {
        pose,
        depth_m: 0.02,
        motion: Motion::default(),
    })
    .unwrap();
    let mug = world.object(0).unwrap();
    assert_eq!(mug.status, ObjectStatus::InScene);
    let (lo, _) = world.model(0).unwrap().aabb_m(&mug.pose);
    assert!(
        lo.z.abs() < 1e-3,
        "resting on the table, lowest point {}",
        lo.z
    );
    assert!((mug.pose.translation.vector.x - spot.x).abs() < 1e-4);
    match world.events().last() {
        Some(WorldEvent::Placed(r)) => {
            assert_eq!((r.support.as_str(), r.inside.as_deref()), ("table", None))
        }
        e => panic!("{e:?}"),
    }
    world.scene().validate().unwrap();
}

#[test]
fn bad_grasps_fail_for_the_right_reason() {
    let world = world_with(SceneKind::Table, &[("mug", at(0.3, 0.0, 0.0))]);
    let mug = |p| target("mug", p);
    // fingers through the table
    let j = world.judge_grasp(
        &top_down(Point3::new(0.3, 0.0, 0.02), 0.084, 0.03),
        &mug(None),
        0.5,
    );
    assert_eq!(
        j.failure(),
        Some(&ArmFailure::Collision {
            with: "table".into()
        }),
        "{}",
        j.reason
    );
    // closing on air
    let j = world.judge_grasp(
        &top_down(Point3::new(0.3, 0.2, 0.06), 0.05, 0.02),
        &mug(None),
        0.5,
    );
    assert_eq!(j.failure(), Some(&ArmFailure::MissedTarget), "{}", j.reason);
    // too wide to fit: the fingers land on the rim
    let j = world.judge_grasp(
        &top_down(Point3::new(0.3, 0.0, 0.11), 0.06, 0.03),
        &mug(None),
        0.5,
    );
    assert_eq!(
        j.failure(),
        Some(&ArmFailure::Collision { with: "mug".into() }),
        "{}",
        j.reason
    );
    // a side grasp around the handle's upright: right for "handle", wrong for "body"
    let side = Grasp::from_axes(
        Point3::new(0.368, 0.0, 0.052),
        -Vector3::x(),
        Vector3::y(),
        0.03,
        0.01,
        0.02,
    )
    .unwrap();
    let j = world.judge_grasp(&side, &mug(Some("handle")), 0.5);
    assert!(j.is_success(), "{}", j.reason);
    let j = world.judge_grasp(&side, &mug(Some("body")), 0.5);
    assert_eq!(
        j.failure(),
        Some(&ArmFailure::WrongPart {
            got: "handle".into()
        }),
        "{}",
        j.reason
    );
    // wrong object
    let j = world.judge_grasp(&side, &target("cup", None), 0.5);
    assert_eq!(j.failure(), Some(&ArmFailure::MissedTarget));
    // off-centre along the finger width (5 mm): normals 7° off the contact line
    let off = top_down(Point3::new(0.3, 0.027, 0.08), 0.084, 0.02);
    let off =
        Grasp::from_axes(off.center(), -Vector3::z(), Vector3::x(), 0.084, 0.02, 0.02).unwrap();
    let j = world.judge_grasp(&off, &mug(Some("body")), 0.5);
    assert_eq!(j.failure(), Some(&ArmFailure::Slipped), "{}", j.reason);
    assert!(!j.force_closure);
    let j = world.judge_grasp(&off, &mug(Some("body")), 2.0);
    assert!(
        j.force_closure && j.is_success(),
        "a grippier pad holds it: {}",
        j.reason
    );
    // too weak to carry the weight
    let g = top_down(Point3::new(0.3, 0.0, 0.08), 0.084, 0.02);
    let j = world.judge_grasp_with(&g, Some(&mug(None)), 0.5, 1.0);
    assert_eq!(j.failure(), Some(&ArmFailure::Slipped), "{}", j.reason);
    // NaN pose
    let mut nan = g.clone();
    nan.pose.translation.vector.x = f32::NAN;
    let j = world.judge_grasp(&nan, &mug(None), 0.5);
    assert!(matches!(j.failure(), Some(ArmFailure::Unreachable { .. })));

    // through the arm: the safety layer refuses NaN, a failed grasp is ArmFailed
    let arm = SimArm::new(world.clone());
    let e = arm
        .execute(&ArmCommand::Grasp {
            grasp: nan,
            lift_m: 0.1,
            motion: Motion::default(),
        })
        .unwrap_err();
    assert!(
        matches!(e, Error::Safety(SafetyViolation::NonFinite { .. })),
        "{e}"
    );
    let mut air = top_down(Point3::new(0.3, 0.2, 0.06), 0.05, 0.02);
    air.target = Some(mug(None));
    let e = arm
        .execute(&ArmCommand::Grasp {
            grasp: air,
            lift_m: 0.1,
            motion: Motion::default(),
        })
        .unwrap_err();
    assert!(
        matches!(
            e,
            Error::ArmFailed {
                failure: ArmFailure::MissedTarget,
                ..
            }
        ),
        "{e}"
    );
    for cmd in [
        ArmCommand::Place {
            pose: at(0.3, 0.0, 0.2),
            depth_m: 0.02,
            motion: Motion::default(),
        },
        ArmCommand::Handover {
            pose: at(0.3, 0.0, 0.2),
            depth_m: 0.02,
            user_position: Point3::new(0.3, -0.7, 0.3),
            motion: Motion::default(),
        },
    ] {
        let e = arm.execute(&cmd).unwrap_err();
        assert!(
            matches!(
                e,
                Error::ArmFailed {
                    failure: ArmFailure::NothingHeld,
                    ..
                }
            ),
            "{e}"
        );
    }
    assert!(world.events().is_empty());
}

#[test]
fn placing_into_a_bowl_and_handing_over_a_hammer() {
    let world = world_with(
        SceneKind::Table,
        &[
            ("apple", at(0.25, -0.2, 0.0)),
            ("bowl", at(0.3, 0.15, 0.0)),
            ("hammer", at(0.3, -0.02, 0.0)),
        ],
    );
    let arm = SimArm::new(world.clone());
    let mut g = top_down(Point3::new(0.25, -0.2, 0.07), 0.084, 0.025);
    g.target = Some(target("apple", None));
    grasp_and_lift(&arm, g.clone(), 0.15);
    let bowl = world.place_targets().get("bowl").unwrap();
    let mut pose = world.held().unwrap().gripper_pose;
    pose.translation.vector = Vector3::new(bowl.x, bowl.y, bowl.z + 0.1);
    let rep = arm
        .execute(&ArmCommand::Place {
            pose,
            depth_m: 0.02,
            motion: Motion::default(),
        })
        .unwrap();
    assert!(rep.message.contains("in the bowl"), "{}", rep.message);
    match world.events().last() {
        Some(WorldEvent::Placed(r)) => {
            assert_eq!(r.support, "bowl");
            assert_eq!(r.inside.as_deref(), Some("bowl"));
        }
        e => panic!("{e:?}"),
    }
    world.scene().validate().unwrap();

    // the hammer by its handle, then handed over twice as far as orientations go
    let mut h = top_down(Point3::new(0.22, -0.02, 0.035), 0.045, 0.02);
    h.target = Some(target("hammer", Some("handle")));
    let j = world.judge_grasp(&h, h.target.as_ref().unwrap(), 0.5);
    assert!(j.is_success(), "{}", j.reason);
    grasp_and_lift(&arm, h.clone(), 0.2);
    let held = world.held().unwrap();
    assert_eq!(held.part, "handle");
    // turn the gripper so the hammer's head (+x of the model) points at the user (−y)
    let turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -std::f32::consts::FRAC_PI_2);
    let pose = Isometry3::from_parts(
        Translation3::new(0.3, -0.35, 0.3),
        turn * held.gripper_pose.rotation,
    );
    let user = Point3::new(0.3, -0.7, 0.35);
    let rep = arm
        .execute(&ArmCommand::Handover {
            pose,
            depth_m: 0.02,
            user_position: user,
            motion: Motion::default(),
        })
        .unwrap();
    match world.events().last() {
        Some(WorldEvent::HandedOver(r)) => {
            assert_eq!(r.part_toward_user, "head", "{}", rep.message);
            assert_eq!(r.grasped_part, "handle");
        }
        e => panic!("{e:?}"),
    }
    assert_eq!(world.object(2).unwrap().status, ObjectStatus::WithUser);
    assert!(
        !world
            .scene_context()
            .objects
            .contains(&"hammer".to_string())
    );
}

#[test]
fn handover_reports_the_part_facing_the_user() {
    let world = world_with(SceneKind::Table, &[("hammer", at(0.3, 0.0, 0.0))]);
    let arm = SimArm::new(world.clone());
    let mut h = top_down(Point3::new(0.22, 0.0, 0.035), 0.045, 0.02);
    h.target = Some(target("hammer", Some("handle")));
    grasp_and_lift(&arm, h, 0.2);
    let held = world.held().unwrap();
    // head pointing away from the user (+y): the handle end is nearer to them
    let turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f32::consts::FRAC_PI_2);
    let pose = Isometry3::from_parts(
        Translation3::new(0.3, -0.3, 0.3),
        turn * held.gripper_pose.rotation,
    );
    arm.execute(&ArmCommand::Handover {
        pose,
        depth_m: 0.02,
        user_position: Point3::new(0.3, -0.7, 0.35),
        motion: Motion::default(),
    })
    .unwrap();
    match world.events().last() {
        Some(WorldEvent::HandedOver(r)) => assert_eq!(r.part_toward_user, "handle"),
        e => panic!("{e:?}"),
    }
}

#[test]
fn cabinet_walls_and_shelves_block_grasps() {
    let world = world_with(SceneKind::Cabinet, &[("water bottle", at(0.45, 0.0, 0.02))]);
    let bottle = target("water bottle", None);
    // from the top: the approach would come down through the middle shelf
    let g = top_down(Point3::new(0.45, 0.0, 0.21), 0.075, 0.02);
    let j = world.judge_grasp(&g, &bottle, 0.5);
    assert_eq!(
        j.failure(),
        Some(&ArmFailure::Collision {
            with: "shelf".into()
        }),
        "{}",
        j.reason
    );
    // from the front, horizontally: fine
    let front = Grasp::from_axes(
        Point3::new(0.45, 0.0, 0.10),
        Vector3::x(),
        Vector3::y(),
        0.075,
        0.0,
        0.02,
    )
    .unwrap();
    let j = world.judge_grasp(&front, &bottle, 0.5);
    assert!(j.is_success(), "{}", j.reason);
    assert_eq!(j.part.as_deref(), Some("body"));
    // reaching in through the side wall
    let world = world_with(
        SceneKind::Cabinet,
        &[("water bottle", at(0.45, 0.35, 0.02))],
    );
    let side = Grasp::from_axes(
        Point3::new(0.45, 0.35, 0.10),
        -Vector3::y(),
        Vector3::x(),
        0.075,
        0.0,
        0.02,
    )
    .unwrap();
    let j = world.judge_grasp(&side, &bottle, 0.5);
    assert_eq!(
        j.failure(),
        Some(&ArmFailure::Collision {
            with: "wall".into()
        }),
        "{}",
        j.reason
    );
    let t = world.place_targets();
    let c = t.cabinet.unwrap();
    assert!((c.z - 0.32).abs() < 1e-6);
}

#[test]
fn meshes_export_in_world_and_camera_frames() {
    let world = world_with(
        SceneKind::Table,
        &[("mug", at(0.3, 0.0, 0.0)), ("banana", at(0.2, 0.2, 0.0))],
    );
    let m = world.object_mesh(0, MeshFrame::World).unwrap();
    assert!(m.triangles.len() > 50);
    assert!(m.triangle_parts.iter().any(|p| p == "handle"));
    // every vertex lies on the model's surface
    for v in &m.vertices {
        assert!(world.distance_to_object_m(0, v).unwrap() < 1e-3);
    }
    let cam = SimCamera::new(world.clone());
    let mc = world
        .object_mesh(0, MeshFrame::Camera(cam.camera_to_world()))
        .unwrap();
    let back = cam.camera_to_world() * mc.vertices[0];
    assert!((back - m.vertices[0]).norm() < 1e-5);
    let dir = std::env::temp_dir().join(format!("langgrasp-sim-mesh-{}", std::process::id()));
    let files = world
        .export_meshes(&dir, MeshFrame::World, MeshFormat::Ply)
        .unwrap();
    assert_eq!(files.len(), 2);
    let text = std::fs::read_to_string(&files[0]).unwrap();
    assert!(
        text.starts_with("ply\n") && text.contains(&format!("element face {}", m.triangles.len()))
    );
    let files = world
        .export_meshes(&dir, MeshFrame::World, MeshFormat::Obj)
        .unwrap();
    assert!(std::fs::read_to_string(&files[1]).unwrap().contains("\nf "));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn frames_save_like_a_recording_and_load_back() {
    let world = Arc::new(SimWorld::from_spec(&SceneSpec::new(SceneKind::Table, 3)).unwrap());
    let cam = SimCamera::new(world).with_resolution(64, 36).unwrap();
    let f = cam.capture().unwrap();
    let dir = std::env::temp_dir().join(format!("langgrasp-sim-frame-{}", std::process::id()));
    let files = langgrasp_sim::save_frame(&f, &dir, "f0").unwrap();
    let back = langgrasp_core::RgbdFrame::load(
        &files.rgb,
        &files.depth,
        &files.intrinsics,
        f.camera_to_world,
    )
    .unwrap();
    assert_eq!(back.depth, f.depth);
    assert_eq!(back.rgb, f.rgb);
    assert_eq!(back.intrinsics, f.intrinsics);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn world_camera_and_arm_are_send_and_sync() {
    fn check<T: Send + Sync>() {}
    check::<SimWorld>();
    check::<SimCamera>();
    check::<SimArm>();
    // camera and arm share one world: what the arm does, the camera sees
    let world = world_with(SceneKind::Table, &[("apple", at(0.3, 0.0, 0.0))]);
    let cam = SimCamera::new(world.clone())
        .with_resolution(64, 36)
        .unwrap()
        .with_noise(None);
    let before = cam
        .capture_frame()
        .unwrap()
        .ground_truth
        .unwrap()
        .instance_ids
        .iter()
        .filter(|&&k| k == 1)
        .count();
    let arm = SimArm::new(world.clone());
    let mut g = top_down(Point3::new(0.3, 0.0, 0.07), 0.084, 0.025);
    g.target = Some(target("apple", None));
    grasp_and_lift(&arm, g, 0.3);
    let after = cam
        .capture_frame()
        .unwrap()
        .ground_truth
        .unwrap()
        .instance_ids
        .iter()
        .filter(|&&k| k == 1)
        .count();
    assert!(
        before > 0 && after > before,
        "lifted toward the camera, the apple looks bigger: {before} -> {after}"
    );
}

/// The tape roll's walls are 16 vertical facets: whatever the pads touch
/// on them has a level normal, found from the facet itself (GJK's ray
/// normal on a polyhedron is off by up to 30° near its edges), and a
/// radial grasp across the middle of a facet pair meets faces facing each
/// other, and holds.
#[test]
fn contact_normals_are_the_faces_normals() {
    let world = world_with(SceneKind::Table, &[("tape", at(0.3, 0.0, 0.0))]);
    for k in 0..16 {
        // through the middle of a facet pair, and off it
        let a = (k as f32 * 22.5 + if k % 2 == 0 { 11.25 } else { 4.0 }).to_radians();
        let radial = Vector3::new(a.cos(), a.sin(), 0.0);
        let c = Point3::new(0.3, 0.0, 0.05) + radial * 0.043;
        let g = Grasp::from_axes(c, -Vector3::z(), radial, 0.028, 0.03, 0.02).unwrap();
        let j = world.judge_grasp(&g, &target("tape", None), 0.5);
        let contacts = j.contacts.as_ref().expect("both pads touch the wall");
        for ct in contacts {
            assert!(
                ct.normal.z.abs() < 1e-3 && (ct.normal.norm() - 1.0).abs() < 1e-4,
                "grasp {k}: normal {:?}",
                ct.normal
            );
        }
        if k % 2 == 0 {
            // (the inner pad also meets the neighbouring facets' edges,
            // which bend toward it: the patch's normal turns by a few
            // degrees, well inside the friction cone)
            let d = contacts[0].normal.dot(&contacts[1].normal);
            assert!(d < -0.98, "grasp {k}: facets at {d}");
            assert!(j.is_success(), "grasp {k}: {}", j.reason);
        }
    }
}

/// A spoon put in a bowl lies across it (17 cm of spoon, 13 cm of bowl),
/// its handle up on the rim: lifting the bowl by the rim away from it lifts
/// the spoon too, as resting in the bowl.
#[test]
fn a_spoon_lying_across_a_bowl_rises_with_it() {
    let world = world_with(
        SceneKind::Table,
        &[("spoon", at(0.25, -0.2, 0.0)), ("bowl", at(0.3, 0.15, 0.0))],
    );
    let arm = SimArm::new(world.clone());
    let mut g = top_down(Point3::new(0.2, -0.2, 0.011), 0.03, 0.008);
    g.target = Some(target("spoon", Some("handle")));
    grasp_and_lift(&arm, g, 0.15);
    let bowl = world.place_targets().get("bowl").unwrap();
    let mut pose = world.held().unwrap().gripper_pose;
    pose.translation.vector = Vector3::new(bowl.x, bowl.y, bowl.z + 0.1);
    arm.execute(&ArmCommand::Place {
        pose,
        depth_m: 0.008,
        motion: Motion::default(),
    })
    .unwrap();
    let spoon = world.object(0).unwrap();
    let along = spoon.pose * Vector3::x();
    let across = Vector3::new(-along.y, along.x, 0.0).normalize();
    // the rim (radii 6.4 to 7.5 cm, 5 to 6 cm up) across from the spoon
    let c = Point3::new(0.3, 0.15, 0.06) + across * 0.07;
    let rim = Grasp::from_axes(c, -Vector3::z(), across, 0.026, 0.008, 0.02).unwrap();
    let j = world.judge_grasp(&rim, &target("bowl", Some("rim")), 0.5);
    assert!(j.is_success(), "{}", j.reason);
    let mut rim = rim;
    rim.target = Some(target("bowl", Some("rim")));
    grasp_and_lift(&arm, rim, 0.1);
    assert_eq!(world.object(0).unwrap().status, ObjectStatus::Carried);
    assert!(world.object(0).unwrap().pose.translation.z > spoon.pose.translation.z + 0.09);
}

/// A pinch across the cup's tapered 5 mm wall, 4 cm deep: the pads lie flat
/// on its two faces, the inner one meeting the wall lower down than the
/// outer one (the wall leans): the grasp holds, two patches facing each
/// other (the line between their centroids is 38° off the normals).
#[test]
fn a_pinch_across_a_thin_wall_holds() {
    let world = world_with(SceneKind::Table, &[("cup", at(0.3, 0.0, 0.0))]);
    let t = target("cup", None);
    for k in 0..8 {
        let a = (k as f32 * 45.0 + 11.25).to_radians();
        let radial = Vector3::new(a.cos(), a.sin(), 0.0);
        // the wall's middle at the rim: radii 3.5 to 4 cm
        let c = Point3::new(0.3, 0.0, 0.1) + radial * 0.0375;
        let g = Grasp::from_axes(c, -Vector3::z(), radial, 0.02, 0.04, 0.02).unwrap();
        let j = world.judge_grasp(&g, &t, 0.5);
        assert!(j.is_success(), "grasp {k}: {}", j.reason);
    }
}
