//! Property tests (proptest, 1,000 cases each) for the core conventions:
//! the GraspNet row round trip, deprojection / projection, the workspace
//! safety check against a naive box test, and the plan JSON round trip of
//! generated valid plans.

use langgrasp_core::CameraIntrinsics;
use langgrasp_core::arm::{ArmCommand, Motion, SafetyViolation, Workspace};
use langgrasp_core::catalog::{self, Place, SceneKind};
use langgrasp_core::grasp::{GRASPNET_ROW_LEN, Grasp};
use langgrasp_core::nalgebra::{
    Isometry3, Point3, Quaternion, Translation3, UnitQuaternion, Vector3,
};
use langgrasp_core::plan::{Action, Destination, Plan, Step, Target};
use proptest::prelude::*;

const CASES: u32 = 1000;

fn config() -> ProptestConfig {
    ProptestConfig {
        cases: CASES,
        ..ProptestConfig::default()
    }
}

/// A random unit quaternion: a point of the 4-D box, normalised (close to
/// uniform on the sphere; the rare near-zero sample becomes the identity's
/// neighbourhood instead of being rejected, so no case is discarded).
fn rotation() -> impl Strategy<Value = UnitQuaternion<f32>> {
    (-1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0, -1.0f32..1.0).prop_map(|(w, x, y, z)| {
        let q = Quaternion::new(w, x, y, z);
        let q = if q.norm() < 1e-3 {
            Quaternion::new(1.0, x, y, z)
        } else {
            q
        };
        UnitQuaternion::from_quaternion(q)
    })
}

fn grasp() -> impl Strategy<Value = Grasp> {
    (
        rotation(),
        (-2.0f32..2.0, -2.0f32..2.0, -2.0f32..2.0),
        0.0f32..0.15,
        -0.05f32..0.08,
        0.0f32..0.05,
        -1.0f32..2.0,
    )
        .prop_map(
            |(rot, (x, y, z), width_m, depth_m, height_m, score)| Grasp {
                pose: Isometry3::from_parts(Translation3::new(x, y, z), rot),
                width_m,
                depth_m,
                height_m,
                score,
                target: None,
            },
        )
}

proptest! {
    #![proptest_config(config())]

    /// `to_graspnet` then `from_graspnet` returns the grasp: the rotation
    /// within 1e-5 per matrix entry, every other number exactly.
    #[test]
    fn graspnet_round_trip(g in grasp(), id in 0u16..1000) {
        let row = g.to_graspnet(f32::from(id));
        prop_assert_eq!(row.len(), GRASPNET_ROW_LEN);
        let (back, back_id) = Grasp::from_graspnet(&row).unwrap();
        prop_assert_eq!(back_id, f32::from(id));
        let r0 = g.pose.rotation.to_rotation_matrix();
        let r1 = back.pose.rotation.to_rotation_matrix();
        let err = (r0.matrix() - r1.matrix()).abs().max();
        prop_assert!(err < 1e-5, "rotation differs by {err}");
        prop_assert_eq!(back.pose.translation, g.pose.translation);
        prop_assert_eq!(
            (back.width_m, back.depth_m, back.height_m, back.score),
            (g.width_m, g.depth_m, g.height_m, g.score)
        );
        // The row itself is a fixed point too.
        let row2 = back.to_graspnet(back_id);
        for (a, b) in row.iter().zip(&row2) {
            prop_assert!((a - b).abs() < 1e-5, "{row:?} vs {row2:?}");
        }
        // GraspNet column 0 is our approach (z), column 1 our closing axis (x).
        let approach = Vector3::new(row[4], row[7], row[10]);
        let closing = Vector3::new(row[5], row[8], row[11]);
        prop_assert!((approach - g.approach()).norm() < 1e-5);
        prop_assert!((closing - g.closing_axis()).norm() < 1e-5);
    }

    /// Deprojecting pixel `(u, v)` at any depth and projecting the point
    /// gives `(u, v)` back, and `project_to_pixel` returns the same pixel.
    #[test]
    fn deproject_then_project_returns_the_pixel(
        (w, h, fx, fy, cxf, cyf) in (1u32..2000, 1u32..2000, 1.0f64..3000.0, 1.0f64..3000.0, 0.0f64..1.0, 0.0f64..1.0),
        (uf, vf) in (0.0f64..1.0, 0.0f64..1.0),
        z in 0.05f32..20.0,
    ) {
        let cx = (cxf * f64::from(w)).min(f64::from(w) - 0.5);
        let cy = (cyf * f64::from(h)).min(f64::from(h) - 0.5);
        let k = CameraIntrinsics::new(w, h, fx, fy, cx, cy).unwrap();
        let u = ((uf * f64::from(w)) as u32).min(w - 1);
        let v = ((vf * f64::from(h)) as u32).min(h - 1);
        let p = k.deproject(u as f32, v as f32, z);
        prop_assert!((p.z - z).abs() <= f32::EPSILON * z);
        let (u2, v2) = k.project(&p).unwrap();
        let tol = 1e-3 + 4.0 * f32::EPSILON * (w.max(h) as f32);
        prop_assert!((u2 - u as f32).abs() < tol && (v2 - v as f32).abs() < tol,
            "({u}, {v}) -> {p:?} -> ({u2}, {v2})");
        prop_assert_eq!(k.project_to_pixel(&p), Some((u, v)));
        // x grows with u, y with v (optical frame: x right, y down).
        prop_assert_eq!(p.x > 0.0, (u as f32) > cx as f32);
        prop_assert_eq!(p.y > 0.0, (v as f32) > cy as f32);
        // Points behind the camera never project.
        prop_assert!(k.project(&Point3::new(p.x, p.y, -z)).is_none());
    }
}

/// The naive test: every coordinate finite and inside `[min, max]`, and the
/// height at least table + clearance.
fn naive_inside(ws: &Workspace, p: &Point3<f32>) -> bool {
    let finite = p.x.is_finite() && p.y.is_finite() && p.z.is_finite();
    finite
        && ws.min_m[0] <= p.x
        && p.x <= ws.max_m[0]
        && ws.min_m[1] <= p.y
        && p.y <= ws.max_m[1]
        && ws.min_m[2] <= p.z
        && p.z <= ws.max_m[2]
        && p.z >= ws.table_height_m + ws.min_height_above_table_m
}

fn workspace() -> impl Strategy<Value = Workspace> {
    (
        (-1.0f32..0.0, -1.0f32..0.0, -0.5f32..0.2),
        (0.05f32..1.0, 0.05f32..1.0, 0.1f32..1.2),
        -0.3f32..0.3,
        0.0f32..0.05,
        0.05f32..1.0,
        5.0f32..100.0,
    )
        .prop_map(|(lo, size, table, clearance, speed, force)| Workspace {
            min_m: [lo.0, lo.1, lo.2],
            max_m: [lo.0 + size.0, lo.1 + size.1, lo.2 + size.2],
            table_height_m: table,
            min_height_above_table_m: clearance,
            max_speed_m_s: speed,
            max_force_n: force,
        })
}

/// Points near and across the box faces, and some non-finite ones.
fn coordinate() -> impl Strategy<Value = f32> {
    prop_oneof![
        20 => -1.5f32..1.5,
        1 => Just(f32::NAN),
        1 => Just(f32::INFINITY),
        1 => Just(f32::NEG_INFINITY),
    ]
}

proptest! {
    #![proptest_config(config())]

    /// `Workspace::check_point` accepts exactly the points the naive box
    /// test accepts, and names the right reason when it refuses.
    #[test]
    fn workspace_point_check_agrees_with_a_naive_box_test(
        ws in workspace(), x in coordinate(), y in coordinate(), z in coordinate()
    ) {
        let p = Point3::new(x, y, z);
        let got = ws.check_point("p", &p);
        prop_assert_eq!(got.is_ok(), naive_inside(&ws, &p), "{:?} {:?}", p, got);
        match got {
            Err(SafetyViolation::NonFinite { .. }) => prop_assert!(!(x.is_finite() && y.is_finite() && z.is_finite())),
            Err(SafetyViolation::OutsideWorkspace { .. }) => {
                prop_assert!((0..3).any(|i| p[i] < ws.min_m[i] || p[i] > ws.max_m[i]));
            }
            Err(SafetyViolation::TooLow { .. }) => {
                prop_assert!(z < ws.table_height_m + ws.min_height_above_table_m);
            }
            Err(other) => prop_assert!(false, "unexpected {other:?}"),
            Ok(()) => {}
        }
    }

    /// A grasp command passes the check exactly when the naive test accepts
    /// its centre, fingertips, lifted centre and lifted fingertips, and the
    /// speed, force and width are within the limits.
    #[test]
    fn workspace_grasp_check_agrees_with_a_naive_box_test(
        ws in workspace(),
        rot in rotation(),
        (x, y, z) in (-1.2f32..1.2, -1.2f32..1.2, -0.6f32..1.4),
        depth_m in -0.02f32..0.06,
        lift_m in prop_oneof![9 => 0.0f32..0.3, 1 => Just(-0.1f32)],
        width_m in prop_oneof![9 => 0.0f32..0.1, 1 => Just(-0.01f32), 1 => Just(f32::NAN)],
        speed in 0.0f32..1.2,
        force in -5.0f32..120.0,
    ) {
        let grasp = Grasp {
            pose: Isometry3::from_parts(Translation3::new(x, y, z), rot),
            width_m,
            depth_m,
            height_m: 0.02,
            score: 0.5,
            target: None,
        };
        let cmd = ArmCommand::Grasp {
            grasp: grasp.clone(),
            lift_m,
            motion: Motion { speed_m_s: speed, force_n: force },
        };
        let c = Point3::new(x, y, z);
        let tips = c + rot * Vector3::z() * depth_m;
        let up = Vector3::z() * lift_m;
        let limits_ok = speed > 0.0 && speed <= ws.max_speed_m_s && (0.0..=ws.max_force_n).contains(&force);
        let naive = limits_ok
            && width_m >= 0.0
            && lift_m >= 0.0
            && [c, tips, c + up, tips + up].iter().all(|p| naive_inside(&ws, p));
        let got = ws.check_command(&cmd);
        prop_assert_eq!(got.is_ok(), naive, "{:?}", got);
        if !limits_ok {
            prop_assert!(matches!(got, Err(SafetyViolation::Speed { .. } | SafetyViolation::Force { .. })), "{:?}", got);
        }
    }
}

/// A valid plan built step by step from the catalogue: the gripper holds at
/// most one item, a place / handover follows a grasp of the same object,
/// destinations are containers or places of the scene kind.
#[derive(Debug, Clone)]
struct Generated {
    plan: Plan,
    scene: Vec<String>,
    kind: Option<SceneKind>,
}

fn target(o: &'static catalog::ObjectInfo, part: Option<usize>, attrs: &[String]) -> Target {
    Target {
        object: o.name.to_string(),
        part: part.map(|i| o.parts[i % o.parts.len()].to_string()),
        attributes: (!attrs.is_empty()).then(|| attrs.to_vec()),
    }
}

fn valid_plan() -> impl Strategy<Value = Generated> {
    let attr = "[a-z][a-z ]{0,20}";
    let segment = (
        0usize..catalog::OBJECTS.len(),
        proptest::option::of(0usize..4),
        proptest::collection::vec(attr, 0..3),
        0u8..6, // 0 detect, 1 grasp only, 2 place table, 3 place cabinet, 4 place container, 5 handover
        0usize..catalog::OBJECTS.len(), // container choice
        any::<bool>(), // a detect before the release
    );
    (
        proptest::collection::vec(segment, 1..6),
        prop_oneof![
            Just(None),
            Just(Some(SceneKind::Table)),
            Just(Some(SceneKind::Cabinet))
        ],
        "[A-Za-z][A-Za-z ,.'\u{e9}\u{4e2d}]{0,80}",
        proptest::collection::vec(0usize..catalog::OBJECTS.len(), 0..4),
    )
        .prop_map(|(segments, kind, task, extra)| {
            let mut steps = Vec::new();
            let mut scene: Vec<String> = extra
                .iter()
                .map(|&i| catalog::OBJECTS[i].name.to_string())
                .collect();
            let containers: Vec<_> = catalog::OBJECTS
                .iter()
                .filter(|o| o.accepts_items)
                .collect();
            fn push(steps: &mut Vec<Step>, action: Action, t: Target, d: Option<Destination>) {
                steps.push(Step {
                    step: steps.len() as u32 + 1,
                    action,
                    target: t,
                    destination: d,
                });
            }
            for (oi, part, attrs, what, ci, detect_first) in segments {
                let o = &catalog::OBJECTS[oi];
                scene.push(o.name.to_string());
                let t = target(o, part, &attrs);
                if what == 0 {
                    push(&mut steps, Action::Detect, t, None);
                    continue;
                }
                push(&mut steps, Action::Grasp, t.clone(), None);
                let dest = match what {
                    2 => Some((
                        Action::Place,
                        Destination::Place {
                            place: Place::Table,
                        },
                    )),
                    3 if kind != Some(SceneKind::Table) => Some((
                        Action::Place,
                        Destination::Place {
                            place: Place::Cabinet,
                        },
                    )),
                    4 => {
                        // a container other than the held object
                        let c = containers
                            .iter()
                            .cycle()
                            .skip(ci)
                            .find(|c| c.name != o.name)
                            .copied();
                        c.map(|c| {
                            scene.push(c.name.to_string());
                            (
                                Action::Place,
                                Destination::Object {
                                    object: c.name.to_string(),
                                    part: None,
                                },
                            )
                        })
                    }
                    5 => Some((Action::Handover, Destination::user())),
                    _ => None,
                };
                match dest {
                    Some((a, d)) => {
                        // A named place is not an object: only containers are detected.
                        if detect_first && matches!(d, Destination::Object { .. }) {
                            push(&mut steps, Action::Detect, Target::object(d.name()), None)
                        }
                        push(&mut steps, a, t, Some(d));
                    }
                    None => {
                        // the gripper must be empty before the next grasp
                        push(
                            &mut steps,
                            Action::Place,
                            t,
                            Some(Destination::Place {
                                place: Place::Table,
                            }),
                        );
                    }
                }
            }
            scene.sort();
            scene.dedup();
            Generated {
                plan: Plan {
                    version: 1,
                    task,
                    steps,
                },
                scene,
                kind,
            }
        })
}

proptest! {
    #![proptest_config(config())]

    /// Generated valid plans validate, and their JSON (compact and pretty)
    /// parses back to the same plan, which still validates.
    #[test]
    fn plan_json_round_trip_for_valid_plans(g in valid_plan()) {
        prop_assert!(g.plan.validate(&g.scene, g.kind).is_ok(), "{:?}", g.plan.validate(&g.scene, g.kind));
        let compact = g.plan.to_json();
        let back = Plan::from_json(&compact).unwrap();
        prop_assert_eq!(&back, &g.plan);
        let pretty = Plan::from_json(&g.plan.to_json_pretty()).unwrap();
        prop_assert_eq!(&pretty, &g.plan);
        prop_assert!(back.validate(&g.scene, g.kind).is_ok());
        // Removing the scene's objects breaks it: validation is not vacuous.
        prop_assert!(g.plan.validate(&[], g.kind).is_err());
        // Dropping the first grasp breaks a plan whose next action step releases.
        if let Some(i) = g.plan.steps.iter().position(|s| s.action == Action::Grasp) {
            let mut broken = g.plan.clone();
            broken.steps.remove(i);
            for (j, s) in broken.steps.iter_mut().enumerate() {
                s.step = j as u32 + 1;
            }
            let releases = broken.steps[i..].iter().find(|s| s.action != Action::Detect)
                .is_some_and(|s| matches!(s.action, Action::Place | Action::Handover));
            if releases {
                prop_assert!(broken.validate(&g.scene, g.kind).is_err());
            }
        }
    }
}

// ------------------------------------------------------------------------
// Regression tests for bugs the fuzzers found in core code (both fixed).

/// fuzz/regressions/graspnet_row/half_turn_decoded_wrong.bin: a proper
/// rotation by 180° decodes to a different rotation, because
/// `Grasp::from_graspnet` re-orthonormalises with `Rotation3::from_matrix_eps`
/// started at the identity (which does not move for a half turn).
#[test]
fn regression_graspnet_half_turns_round_trip() {
    // Exact half turns (quaternion w = 0): the matrix is symmetric.
    for (x, y, z) in [
        (1.0, 0.0, 0.0),
        (0.0, 1.0, 0.0),
        (0.0, 0.0, 1.0),
        (0.049_863_62, 107_479_120.0, -134_259_660.0), // the fuzzer's input
        (1.0, 1.0, 0.0),
        (0.3, -0.5, 0.8),
    ] {
        let rot = UnitQuaternion::from_quaternion(Quaternion::new(0.0, x, y, z));
        let g = Grasp {
            pose: Isometry3::from_parts(Translation3::new(0.1, 0.2, 0.5), rot),
            width_m: 0.05,
            depth_m: 0.02,
            height_m: 0.02,
            score: 0.9,
            target: None,
        };
        let (back, _) = Grasp::from_graspnet(&g.to_graspnet(1.0)).unwrap();
        let err = (back.pose.rotation.to_rotation_matrix().matrix()
            - rot.to_rotation_matrix().matrix())
        .abs()
        .max();
        assert!(
            err < 1e-5,
            "half turn about ({x}, {y}, {z}): rotation differs by {err}"
        );
    }
}

/// fuzz/regressions/intrinsics_json/fx_overflows_f32.json: intrinsics with
/// `fx = 6.8e89` pass validation, but `deproject` / `project` compute in
/// f32, where that focal length is infinite, so every projection is NaN.
#[test]
fn regression_intrinsics_that_overflow_f32_are_refused() {
    let text = std::fs::read(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../fuzz/regressions/intrinsics_json/fx_overflows_f32.json"
    ))
    .unwrap();
    let r = langgrasp_core::camera::CameraInfo::from_json_str(&String::from_utf8_lossy(&text));
    assert!(
        matches!(r, Err(langgrasp_core::Error::InvalidIntrinsics { .. })),
        "{r:?}"
    );
}

/// fuzz/regressions/intrinsics_json/fx_round_trip_last_digit.json: a focal
/// length of 1.122e19 written back to JSON and parsed again came back one
/// ulp off, because serde_json's default float parser is not correctly
/// rounded. The workspace enables serde_json's `float_roundtrip`.
#[test]
fn regression_intrinsics_json_round_trips_every_float() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../fuzz/regressions/intrinsics_json/fx_round_trip_last_digit.json"
    ))
    .unwrap();
    let info = langgrasp_core::camera::CameraInfo::from_json_str(&text).unwrap();
    let back =
        langgrasp_core::camera::CameraInfo::from_json_str(&serde_json::to_string(&info).unwrap())
            .unwrap();
    assert_eq!(back, info);
}
