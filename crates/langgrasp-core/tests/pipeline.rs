//! Pipeline tests with test doubles for the module traits (the real modules
//! live in the sibling crates) and the core reference parser and arm.

use langgrasp_core::nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use langgrasp_core::pipeline::{ExecutionReport, PipelineEvent, StepOutcome};
use langgrasp_core::reference::{RecordingArm, ReplayParser};
use langgrasp_core::*;
use std::sync::{Arc, Mutex};

const W: u32 = 16;
const H: u32 = 12;

/// A camera 0.6 m above the table looking straight down.
fn frame() -> RgbdFrame {
    let k = CameraIntrinsics::new(W, H, 20.0, 20.0, 7.5, 5.5).unwrap();
    let depth = DepthImage::new(W, H, vec![550; (W * H) as usize], 0.001).unwrap();
    let down = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f32::consts::PI);
    let pose = Isometry3::from_parts(Translation3::new(0.3, 0.0, 0.6), down);
    RgbdFrame::new(RgbImage::new(W, H), depth, k, pose).unwrap()
}

fn scene() -> SceneContext {
    SceneContext::from_objects(["hammer", "mug", "basket"], Some(SceneKind::Table))
}

/// Finds every object in a fixed square; a part only when `parts` says so.
struct SquareSegmenter {
    parts: bool,
    missing: Vec<&'static str>,
}
impl PartSegmenter for SquareSegmenter {
    fn name(&self) -> &str {
        "square"
    }
    fn segment(&self, frame: &RgbdFrame, q: &SegmentQuery) -> Result<Vec<Segment>> {
        if self.missing.contains(&q.object.as_str()) || (q.part.is_some() && !self.parts) {
            return Ok(vec![]);
        }
        let mask = Mask::from_fn(frame.intrinsics.width, frame.intrinsics.height, |u, v| {
            (5..10).contains(&u) && (4..8).contains(&v)
        });
        Ok(vec![Segment {
            object: q.object.clone(),
            part: q.part.clone(),
            mask,
            score: 0.9,
            part_fallback: false,
        }])
    }
}

/// Deprojects the mask's pixels.
struct MaskPixels;
impl Localizer for MaskPixels {
    fn name(&self) -> &str {
        "mask-pixels"
    }
    fn localize(&self, frame: &RgbdFrame, mask: &Mask) -> Result<Localization> {
        let mut pts = Vec::new();
        for i in mask.indices() {
            let (u, v) = (i % frame.intrinsics.width, i / frame.intrinsics.width);
            if let Some(z) = frame.depth.depth_m(u, v) {
                pts.push(frame.intrinsics.deproject(u as f32, v as f32, z));
            }
        }
        Ok(Localization::from_region(PointCloud::from_points(pts)))
    }
}

/// Proposes a top-down grasp at the region centroid, optionally offset.
struct CentroidDetector {
    offset_m: Vector3<f32>,
    seen: Arc<Mutex<Vec<GraspIntent>>>,
}
impl GraspDetector for CentroidDetector {
    fn name(&self) -> &str {
        "centroid"
    }
    fn detect(&self, loc: &Localization, intent: &GraspIntent) -> Result<Vec<Grasp>> {
        self.seen.lock().unwrap().push(intent.clone());
        let Some(c) = loc.region.centroid() else {
            return Ok(vec![]);
        };
        // approach along the camera's optical axis (down onto the table)
        let g = Grasp::from_axes(
            c - Vector3::z() * 0.02 + self.offset_m,
            Vector3::z(),
            Vector3::x(),
            0.05,
            0.02,
            0.02,
        )?;
        Ok(vec![Grasp { score: 0.7, ..g }])
    }
}

fn hammer_handover() -> Plan {
    Plan::from_json(
        r#"{"version":1,"task":"Hand the hammer over by its head.","steps":[
        {"step":1,"action":"detect","target":{"object":"hammer"}},
        {"step":2,"action":"grasp","target":{"object":"hammer","part":"head"}},
        {"step":3,"action":"handover","target":{"object":"hammer"},"destination":{"place":"user"}}]}"#,
    )
    .unwrap()
}

struct Rig {
    lg: LangGrasp,
    arm: Arc<RecordingArm>,
    events: Arc<Mutex<Vec<PipelineEvent>>>,
    intents: Arc<Mutex<Vec<GraspIntent>>>,
}

fn rig(parser: ReplayParser, seg: SquareSegmenter, offset_m: Vector3<f32>) -> Rig {
    rig_with(parser, seg, offset_m, PipelineConfig::default())
}

fn rig_with(
    parser: ReplayParser,
    seg: SquareSegmenter,
    offset_m: Vector3<f32>,
    config: PipelineConfig,
) -> Rig {
    let arm = Arc::new(RecordingArm::new(Workspace::default()));
    let events = Arc::new(Mutex::new(Vec::new()));
    let intents = Arc::new(Mutex::new(Vec::new()));
    let ev = events.clone();
    let lg = LangGrasp::builder()
        .parser(parser)
        .segmenter(seg)
        .localizer(MaskPixels)
        .detector(CentroidDetector {
            offset_m,
            seen: intents.clone(),
        })
        .arm(arm.clone())
        .config(config)
        .observer(move |e| ev.lock().unwrap().push(e.clone()))
        .build()
        .unwrap();
    Rig {
        lg,
        arm,
        events,
        intents,
    }
}

/// The commands the rig's arm executed, by name.
fn command_names(r: &Rig) -> Vec<&'static str> {
    r.arm.commands().iter().map(|c| c.name()).collect()
}

/// The arm's failure that ended `report` at the hammer's grasp (step 2).
fn grasp_arm_failure(report: &ExecutionReport) -> &ArmFailure {
    let (step, f) = report.first_failure().expect("a step failed");
    assert_eq!((step.step, f.stage), (2, Stage::Arm), "{f}");
    match &f.error {
        Error::ArmFailed { failure, .. } => failure,
        other => panic!("not an arm failure: {other}"),
    }
}

fn ok_seg() -> SquareSegmenter {
    SquareSegmenter {
        parts: true,
        missing: vec![],
    }
}

#[test]
fn a_handover_runs_every_step_in_order() {
    let r = rig(
        ReplayParser::plan(hammer_handover()),
        ok_seg(),
        Vector3::zeros(),
    );
    let mut d = Dialogue::from_user("I need to drive a nail");
    let report = r.lg.run(&scene(), &mut d, &mut |_| None, &frame()).unwrap();
    assert!(report.success(), "{:?}", report.first_failure());
    let cmds = r.arm.commands();
    assert_eq!(
        cmds.iter().map(|c| c.name()).collect::<Vec<_>>(),
        ["grasp", "handover"]
    );
    // The grasp was sent in the world frame: 5 cm below the camera's 0.6 m... i.e. on the table.
    let ArmCommand::Grasp { grasp, .. } = &cmds[0] else {
        panic!()
    };
    assert!(
        (grasp.center().z - (0.6 - 0.55 + 0.02)).abs() < 1e-3,
        "{}",
        grasp.center()
    );
    assert!(
        grasp.approach().z < -0.99,
        "approach is downward in the world"
    );
    assert_eq!(grasp.target.as_ref().unwrap().part.as_deref(), Some("head"));
    let intent = &r.intents.lock().unwrap()[0];
    assert_eq!(intent.purpose, GraspPurpose::Handover);
    assert_eq!(intent.part.as_deref(), Some("head"));
    assert!(
        (intent.up - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-5,
        "world up is the camera's -z"
    );
    // Events: plan, then for each step a start and a finish, in order.
    let ev = r.events.lock().unwrap();
    let starts: Vec<u32> = ev
        .iter()
        .filter_map(|e| match e {
            PipelineEvent::StepStarted { step, .. } => Some(*step),
            _ => None,
        })
        .collect();
    assert_eq!(starts, [1, 2, 3]);
    assert!(matches!(ev[0], PipelineEvent::Plan(_)));
    assert_eq!(
        d.turns.len(),
        2,
        "the plan is recorded as an assistant turn"
    );
}

#[test]
fn an_object_not_in_view_is_a_segment_failure_and_nothing_moves() {
    let r = rig(
        ReplayParser::plan(hammer_handover()),
        SquareSegmenter {
            parts: true,
            missing: vec!["hammer"],
        },
        Vector3::zeros(),
    );
    let report =
        r.lg.execute(&hammer_handover(), &scene(), &frame())
            .unwrap();
    let (step, f) = report.first_failure().unwrap();
    assert_eq!(step.step, 1);
    assert_eq!(f.stage, Stage::Segment);
    assert!(matches!(f.error, Error::NotInView { ref object, .. } if object == "hammer"));
    assert!(f.detection.is_none() && f.grasps.is_empty());
    assert!(matches!(report.steps[2].outcome, StepOutcome::Skipped));
    assert!(r.arm.commands().is_empty());
}

#[test]
fn a_missing_part_falls_back_to_the_whole_object_and_says_so() {
    let r = rig(
        ReplayParser::plan(hammer_handover()),
        SquareSegmenter {
            parts: false,
            missing: vec![],
        },
        Vector3::zeros(),
    );
    let report =
        r.lg.execute(&hammer_handover(), &scene(), &frame())
            .unwrap();
    assert!(report.success());
    let det = report.steps[1]
        .result()
        .unwrap()
        .detection
        .as_ref()
        .unwrap();
    assert!(det.segment.part_fallback);
    assert_eq!(r.intents.lock().unwrap()[0].part, None);
}

#[test]
fn a_grasp_outside_the_workspace_is_refused_before_the_arm() {
    // 2 m sideways: outside the default 0.8 m box.
    let r = rig(
        ReplayParser::plan(hammer_handover()),
        ok_seg(),
        Vector3::new(2.0, 0.0, 0.0),
    );
    let report =
        r.lg.execute(&hammer_handover(), &scene(), &frame())
            .unwrap();
    let (_, f) = report.first_failure().unwrap();
    assert_eq!(f.stage, Stage::Safety);
    assert!(matches!(
        f.error,
        Error::Safety(SafetyViolation::OutsideWorkspace { .. })
    ));
    assert!(r.arm.commands().is_empty(), "nothing was sent to the arm");
}

#[test]
fn a_grasp_into_the_table_is_refused() {
    // 6 cm further down: fingertips below the table top.
    let r = rig(
        ReplayParser::plan(hammer_handover()),
        ok_seg(),
        Vector3::new(0.0, 0.0, 0.06),
    );
    let report =
        r.lg.execute(&hammer_handover(), &scene(), &frame())
            .unwrap();
    let (_, f) = report.first_failure().unwrap();
    assert_eq!(f.stage, Stage::Safety, "{f}");
    assert!(r.arm.commands().is_empty());
}

#[test]
fn an_arm_failure_stops_the_plan() {
    let r = rig(
        ReplayParser::plan(hammer_handover()),
        ok_seg(),
        Vector3::zeros(),
    );
    r.arm
        .fail_next(ArmFailure::Collision { with: "mug".into() });
    let report =
        r.lg.execute(&hammer_handover(), &scene(), &frame())
            .unwrap();
    assert!(matches!(
        grasp_arm_failure(&report),
        ArmFailure::Collision { .. }
    ));
    let (_, f) = report.first_failure().unwrap();
    assert!(matches!(report.steps[2].outcome, StepOutcome::Skipped));
    // the failure keeps what was seen and the grasps ranked, for pictures
    let det = f
        .detection
        .as_ref()
        .expect("the failed grasp step had looked");
    assert!(!det.localization.region.is_empty());
    assert!(!f.grasps.is_empty());
    // the failed grasp and then a stop; never the handover
    assert_eq!(command_names(&r), ["grasp", "stop"]);
}

#[test]
fn a_part_grasp_that_slips_turns_the_object_once_and_looks_again() {
    let r = rig(
        ReplayParser::plan(hammer_handover()),
        ok_seg(),
        Vector3::zeros(),
    );
    r.arm.fail_next(ArmFailure::Slipped);
    let report =
        r.lg.execute(&hammer_handover(), &scene(), &frame())
            .unwrap();
    let names = command_names(&r);
    let events = r.events.lock().unwrap().clone();
    let turns: Vec<_> = events
        .iter()
        .filter_map(|e| match e {
            PipelineEvent::TurnedForPart { why, .. } => Some(*why),
            _ => None,
        })
        .collect();
    // the slipped grasp on the head; the whole hammer picked up and set
    // down turned; a fresh look, the head held, and the handover
    assert!(report.success(), "{:?}", report.first_failure());
    assert_eq!(names, ["grasp", "grasp", "place", "grasp", "handover"]);
    assert_eq!(turns, [TurnReason::NotHeldOnPart]);

    // with the turn switched off the slip ends the step
    let r = rig_with(
        ReplayParser::plan(hammer_handover()),
        ok_seg(),
        Vector3::zeros(),
        PipelineConfig {
            turn_for_hidden_part: false,
            ..PipelineConfig::default()
        },
    );
    r.arm.fail_next(ArmFailure::Slipped);
    let report =
        r.lg.execute(&hammer_handover(), &scene(), &frame())
            .unwrap();
    assert!(matches!(grasp_arm_failure(&report), ArmFailure::Slipped));
    assert_eq!(command_names(&r), ["grasp", "stop"]);
}

#[test]
fn no_grasp_is_a_detect_failure() {
    struct Nothing;
    impl GraspDetector for Nothing {
        fn name(&self) -> &str {
            "nothing"
        }
        fn detect(&self, _: &Localization, _: &GraspIntent) -> Result<Vec<Grasp>> {
            Ok(vec![])
        }
        fn explain_empty(&self, loc: &Localization, _: &GraspIntent) -> Option<String> {
            Some(format!("{} points, all too wide", loc.region.len()))
        }
    }
    let arm = Arc::new(RecordingArm::default());
    // (boxed: the explanation is forwarded through Box and Arc)
    let boxed: Box<dyn GraspDetector> = Box::new(Nothing);
    let lg = LangGrasp::builder()
        .parser(ReplayParser::plan(hammer_handover()))
        .segmenter(ok_seg())
        .localizer(MaskPixels)
        .detector(boxed)
        .arm(arm.clone())
        .build()
        .unwrap();
    let report = lg.execute(&hammer_handover(), &scene(), &frame()).unwrap();
    let (_, f) = report.first_failure().unwrap();
    assert_eq!(f.stage, Stage::Detect);
    let Error::NoGrasp { reason } = &f.error else {
        panic!("{:?}", f.error);
    };
    // the detector's explanation rides along in the message
    assert!(reason.contains("points, all too wide"), "{reason}");
    assert!(f.detection.is_some() && f.grasps.is_empty());
    assert!(arm.commands().is_empty());
}

#[test]
fn an_invalid_plan_executes_nothing() {
    let r = rig(
        ReplayParser::plan(hammer_handover()),
        ok_seg(),
        Vector3::zeros(),
    );
    let bad = Plan::from_json(r#"{"version":1,"task":"t","steps":[{"step":1,"action":"grasp","target":{"object":"mug","part":"blade"}}]}"#).unwrap();
    let e = r.lg.execute(&bad, &scene(), &frame()).unwrap_err();
    assert!(matches!(e, Error::Plan(_)));
    // and a plan naming an object not in the scene is refused even from the parser
    let lg = rig(ReplayParser::plan(bad), ok_seg(), Vector3::zeros());
    let e = lg
        .lg
        .converse(&scene(), &mut Dialogue::from_user("x"), &mut |_| None)
        .unwrap_err();
    assert!(matches!(e, Error::Plan(_)));
    assert!(r.arm.commands().is_empty() && lg.arm.commands().is_empty());
}

#[test]
fn place_into_a_container_locates_it_and_releases_above_it() {
    let plan = Plan::from_json(
        r#"{"version":1,"task":"Put the mug in the basket.","steps":[
        {"step":1,"action":"grasp","target":{"object":"mug","part":"handle"}},
        {"step":2,"action":"place","target":{"object":"mug"},"destination":{"object":"basket"}}]}"#,
    )
    .unwrap();
    let r = rig(ReplayParser::plan(plan.clone()), ok_seg(), Vector3::zeros());
    let report = r.lg.execute(&plan, &scene(), &frame()).unwrap();
    assert!(report.success(), "{:?}", report.first_failure());
    let place = report.steps[1].result().unwrap();
    assert!(place.detection.is_some(), "the basket was located");
    let cmds = r.arm.commands();
    let ArmCommand::Place { pose, .. } = &cmds[1] else {
        panic!("{cmds:?}")
    };
    // the basket's top is at 5 cm; the release is above it
    assert!(
        pose.translation.vector.z > 0.05,
        "{}",
        pose.translation.vector
    );
}

#[test]
fn dialogue_questions_answers_and_limits() {
    let q = ParserReply::Question("Which fruit?".into());
    let plan = ParserReply::Plan(hammer_handover());
    let r = rig(
        ReplayParser::new(vec![q.clone(), plan]),
        ok_seg(),
        Vector3::zeros(),
    );
    let mut d = Dialogue::from_user("give me something");
    let mut asked = Vec::new();
    let p =
        r.lg.converse(&scene(), &mut d, &mut |q| {
            asked.push(q.to_string());
            Some("the hammer".into())
        })
        .unwrap();
    assert_eq!(p, hammer_handover());
    assert_eq!(asked, ["Which fruit?"]);
    assert_eq!(
        d.user_turns().collect::<Vec<_>>(),
        ["give me something", "the hammer"]
    );

    let r = rig(
        ReplayParser::new(vec![q.clone()]),
        ok_seg(),
        Vector3::zeros(),
    );
    let e =
        r.lg.converse(&scene(), &mut Dialogue::from_user("x"), &mut |_| {
            Some("hmm".into())
        })
        .unwrap_err();
    assert!(matches!(e, Error::TooManyQuestions { rounds: 4 }), "{e}");
    let e =
        r.lg.converse(&scene(), &mut Dialogue::from_user("x"), &mut |_| None)
            .unwrap_err();
    assert!(matches!(e, Error::Unanswered { .. }));
    let r = rig(
        ReplayParser::new(vec![ParserReply::Decline("I cannot throw things.".into())]),
        ok_seg(),
        Vector3::zeros(),
    );
    let e =
        r.lg.converse(
            &scene(),
            &mut Dialogue::from_user("throw the hammer"),
            &mut |_| None,
        )
        .unwrap_err();
    assert!(matches!(e, Error::Declined { .. }));
    assert!(r.arm.commands().is_empty());
}

#[test]
fn the_builder_names_what_is_missing() {
    let e = LangGrasp::builder()
        .parser(ReplayParser::plan(hammer_handover()))
        .build()
        .unwrap_err();
    assert!(matches!(e, Error::MissingComponent("segmenter")));
}

/// The recording arm, except that every place hits the wall.
struct PlacesHitTheWall(RecordingArm);
impl ArmBackend for PlacesHitTheWall {
    fn name(&self) -> &str {
        "places-hit-the-wall"
    }
    fn workspace(&self) -> Workspace {
        self.0.workspace()
    }
    fn execute(&self, command: &ArmCommand) -> Result<ArmReport> {
        if let ArmCommand::Place { .. } = command {
            return Err(Error::ArmFailed {
                action: "place".into(),
                failure: ArmFailure::Collision {
                    with: "wall".into(),
                },
            });
        }
        self.0.execute(command)
    }
    fn stop(&self) -> Result<()> {
        self.0.stop()
    }
}

#[test]
fn a_refused_release_keeps_the_destination_and_the_pose_for_pictures() {
    let plan = Plan::from_json(
        r#"{"version":1,"task":"Put the hammer into the basket.","steps":[
        {"step":1,"action":"grasp","target":{"object":"hammer"}},
        {"step":2,"action":"place","target":{"object":"hammer"},"destination":{"object":"basket"}}]}"#,
    )
    .unwrap();
    let lg = LangGrasp::builder()
        .parser(ReplayParser::plan(plan.clone()))
        .segmenter(ok_seg())
        .localizer(MaskPixels)
        .detector(CentroidDetector {
            offset_m: Vector3::zeros(),
            seen: Arc::new(Mutex::new(Vec::new())),
        })
        .arm(PlacesHitTheWall(RecordingArm::new(Workspace::default())))
        .build()
        .unwrap();
    let report = lg.execute(&plan, &scene(), &frame()).unwrap();
    let (step, f) = report.first_failure().unwrap();
    assert_eq!((step.step, f.stage), (2, Stage::Arm), "{f}");
    assert!(matches!(
        &f.error,
        Error::ArmFailed {
            failure: ArmFailure::Collision { with },
            ..
        } if with == "wall"
    ));
    let det = f.detection.as_ref().expect("the basket was looked at");
    assert_eq!(det.segment.object, "basket");
    let pose = f
        .arm_pose
        .as_deref()
        .expect("the release pose that was refused");
    assert!(pose.translation.vector.iter().all(|v| v.is_finite()));
}
