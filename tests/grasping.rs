//! Grasps in the simulated world that used to fail, kept holding.

use langgrasp::config::Config;
use langgrasp::config::Strategy;
use langgrasp::core::pipeline::ExecutionReport;
use langgrasp::eval::{LocalizationRow, e2e_session, localization_experiment};
use langgrasp::session::SimSession;
use langgrasp::sim::{SceneSpec, WorldEvent};
use langgrasp_core::TurnReason::{NoGraspOnPart, NotHeldOnPart, PartNotInView};
use langgrasp_core::{PipelineEvent, Plan, SceneKind, TurnReason};
use std::sync::{Arc, Mutex};

/// A roll of tape on a cabinet shelf just behind a mug (the scenes of the
/// public benchmark's `cabinet-ordinary-04`, at the seeds its end-to-end
/// trials draw): the mug hides the tape's near wall and the tip of any
/// finger outside its far wall. The tape is pinched across a wall.
/// Without `occluder_depth_m`, a finger behind the mug counted as inside
/// it and every such pinch was refused (the tilted grasps left slipped or
/// cut the wall: seeds 28, 2028, 6028); without `thin_tilt_penalty`, a
/// tilted pinch that cuts the curved wall outranked the straight one
/// (seed 3028).
#[test]
fn a_roll_of_tape_behind_a_mug_is_pinched_across_its_wall() {
    let plan = Plan::from_json(
        r#"{"version":1,"task":"pick up the tape","steps":[
        {"step":1,"action":"grasp","target":{"object":"tape","part":"body"}}]}"#,
    )
    .unwrap();
    for seed in [28u64, 2028, 3028, 6028] {
        let spec = SceneSpec::with_objects(
            SceneKind::Cabinet,
            seed,
            ["mug", "vase", "basket", "apple", "screwdriver", "tape"],
        );
        let session =
            SimSession::new(&Config::default(), &spec, SimSession::offline_parser()).unwrap();
        let report = session.execute(&plan).unwrap();
        assert!(
            report.steps[0].result().is_some(),
            "seed {seed}: {:?}",
            report.steps[0].outcome
        );
    }
}

/// `plan` executed in the scene an end-to-end trial (`langgrasp eval e2e`)
/// draws at `seed` ([`langgrasp::eval::e2e_session`]).
fn run_trial_scene(kind: SceneKind, seed: u64, objects: &[&str], plan: &Plan) -> ExecutionReport {
    let session = e2e_session(&Config::default(), kind, seed, objects).unwrap();
    session.execute(plan).unwrap()
}

/// "Put the spoon in the bowl and then hand me the bowl" (the public
/// benchmark's `table-complex-05`) at four seeds of its end-to-end trials:
/// the user stands higher than the table, and the handover term, measured
/// toward the user in 3-D, marked every hand from above down. A hand from
/// the side pinching the rim vertically then outranked them, its lower
/// finger reaching under the rim into what the camera could not see, and
/// hit the bowl in all four. Measured across the table, a hand from above
/// is neutral: the bowl is taken by its rim from above and handed over.
#[test]
fn a_bowl_to_be_handed_over_is_taken_by_its_rim_from_above() {
    let plan = Plan::from_json(
        r#"{"version":1,"task":"the spoon into the bowl, then the bowl to me","steps":[
        {"step":1,"action":"grasp","target":{"object":"spoon","part":"handle"}},
        {"step":2,"action":"place","target":{"object":"spoon"},"destination":{"object":"bowl"}},
        {"step":3,"action":"grasp","target":{"object":"bowl","part":"rim"}},
        {"step":4,"action":"handover","target":{"object":"bowl"},"destination":{"place":"user"}}]}"#,
    )
    .unwrap();
    for seed in [15034u64, 21034, 50139, 60137] {
        let objects = ["fruit knife", "orange", "apple", "basket", "spoon", "bowl"];
        let report = run_trial_scene(SceneKind::Table, seed, &objects, &plan);
        assert!(report.success(), "seed {seed}: {:#?}", report.steps);
        let bowl = report.steps[2].result().unwrap();
        let approach = bowl.arm_pose.unwrap().rotation * nalgebra::Vector3::z();
        assert!(
            approach.z < -0.9,
            "seed {seed}: the rim taken from {approach:?}"
        );
    }
}

/// Thin walls and handles handed over, at seeds of the end-to-end trials
/// where the best-ranked pinch had its closing axis 13–20° out of level
/// (the normal on the narrow rim or handle top blending in the face below):
/// one pad on the top edge, the other lower down, it slipped off a cup
/// (`table-simple-02`), hit a mug by its handle (`table-ordinary-01`) and
/// cut into a roll of tape (`cabinet-ordinary-04`). Such pinches now lose
/// `thin_tilt_penalty`: each item is held by a level pinch and handed over.
#[test]
fn thin_walls_and_handles_are_pinched_level() {
    let cases: [(SceneKind, u64, &[&str], &str, &str); 3] = [
        (
            SceneKind::Table,
            23001,
            &[
                "cup",
                "cell phone",
                "screwdriver",
                "carrot",
                "plate",
                "tape",
                "mouse",
            ],
            "cup",
            "body",
        ),
        (
            SceneKind::Table,
            50063,
            &["pen", "mug", "banana", "hammer", "scissors", "apple"],
            "mug",
            "handle",
        ),
        (
            SceneKind::Cabinet,
            60114,
            &["mug", "vase", "basket", "apple", "screwdriver", "tape"],
            "tape",
            "body",
        ),
    ];
    for (kind, seed, objects, object, part) in cases {
        let plan = Plan::from_json(&format!(
            r#"{{"version":1,"task":"hand me the {object}","steps":[
            {{"step":1,"action":"grasp","target":{{"object":"{object}","part":"{part}"}}}},
            {{"step":2,"action":"handover","target":{{"object":"{object}"}},"destination":{{"place":"user"}}}}]}}"#
        ))
        .unwrap();
        let report = run_trial_scene(kind, seed, objects, &plan);
        assert!(
            report.success(),
            "{object} at seed {seed}: {:#?}",
            report.steps
        );
        let held = report.steps[0].result().unwrap();
        let closing = held.arm_pose.unwrap().rotation * nalgebra::Vector3::x();
        assert!(
            closing.z.abs() <= 0.17,
            "{object} at seed {seed}: closing along {closing:?}"
        );
    }
}

/// Runs `plan` in the scene `spec` with `config`, recording each turn the
/// pipeline made for a part: why, and by how many degrees.
fn run_recording_turns(
    config: &Config,
    spec: &SceneSpec,
    plan: &Plan,
) -> (SimSession, ExecutionReport, Vec<(TurnReason, f32)>) {
    let turns = Arc::new(Mutex::new(Vec::new()));
    let seen = turns.clone();
    let observer = move |e: &PipelineEvent| {
        if let PipelineEvent::TurnedForPart { why, yaw_deg, .. } = e {
            seen.lock().unwrap().push((*why, *yaw_deg));
        }
    };
    let session = SimSession::with_observer(
        config,
        spec,
        SimSession::offline_parser(),
        Some(Box::new(observer)),
    )
    .unwrap();
    let report = session.execute(plan).unwrap();
    let turns = turns.lock().unwrap().clone();
    (session, report, turns)
}

/// The reasons of `turns`, in order.
fn reasons(turns: &[(TurnReason, f32)]) -> Vec<TurnReason> {
    turns.iter().map(|t| t.0).collect()
}

/// Whether the mug was ever held by its handle in `session`'s world.
fn held_by_the_handle(session: &SimSession) -> bool {
    session.world.events().iter().any(|e| {
        matches!(e, WorldEvent::Grasped { object, part, .. } if object == "mug" && part == "handle")
    })
}

/// "Pick up the mug by the handle" (`cabinet-simple-05`).
fn mug_by_the_handle() -> Plan {
    Plan::from_json(
        r#"{"version":1,"task":"pick up the mug by the handle","steps":[
        {"step":1,"action":"grasp","target":{"object":"mug","part":"handle"}}]}"#,
    )
    .unwrap()
}

/// The cabinet shelf of `cabinet-simple-05` at `seed`.
fn mug_shelf(seed: u64) -> SceneSpec {
    SceneSpec::with_objects(
        SceneKind::Cabinet,
        seed,
        ["pen", "scissors", "sponge", "mug", "apple", "vase", "mouse"],
    )
}

/// The same run with the turn switched off (`turn_for_hidden_part`) or
/// allowed `max_part_turns` times: the first step's failure, as text.
fn first_step_failure(spec: &SceneSpec, plan: &Plan, turn: bool, max_part_turns: usize) -> String {
    let mut config = Config::default();
    config.pipeline.turn_for_hidden_part = turn;
    config.pipeline.max_part_turns = max_part_turns;
    let session = SimSession::new(&config, spec, SimSession::offline_parser()).unwrap();
    let report = session.execute(plan).unwrap();
    report.steps[0]
        .failure()
        .map(|f| f.to_string())
        .unwrap_or_else(|| panic!("the step did not fail: {:?}", report.steps[0].outcome))
}

/// A mug on a cabinet shelf with its handle turned to the back wall,
/// hidden behind its own body (the public benchmark's `cabinet-simple-05`,
/// "pick up the mug by the handle", at the seed its first trial draws).
/// The pipeline picks the mug up, sets it down turned round where it
/// stood, looks again and grasps the handle; with the turn switched off
/// the whole mug is grasped instead, and the simulator's judge refuses
/// that as the wrong part.
#[test]
fn a_mug_with_its_handle_out_of_view_is_turned_round_to_find_it() {
    let (plan, spec) = (mug_by_the_handle(), mug_shelf(14));
    let (session, report, turns) = run_recording_turns(&Config::default(), &spec, &plan);
    assert!(report.success(), "{:?}", report.steps[0].outcome);
    assert_eq!(reasons(&turns), [PartNotInView], "{turns:?}");
    assert!(turns[0].1.abs() >= 89.0, "{turns:?}");
    // set down once (the turn), then held by the handle
    let placed = session
        .world
        .events()
        .iter()
        .filter(|e| matches!(e, WorldEvent::Placed(p) if p.object == "mug"))
        .count();
    assert_eq!(placed, 1);
    assert!(held_by_the_handle(&session));

    let failure = first_step_failure(&spec, &plan, false, 2);
    assert!(failure.contains("wrong part"), "{failure}");
}

/// The mug of `cabinet-simple-05` at two more of its trials' seeds: its
/// handle in view, but not graspable as the mug stands (seed 10014: a
/// sliver of the handle seen past the body, too few points to sample;
/// seed 19014: the handle seen, every grasp on it touching the body or
/// closing on nothing). The pipeline turns the mug, looks again and holds
/// it by the handle; with the turn switched off the step fails with no
/// grasp found.
#[test]
fn a_mug_whose_handle_cannot_be_grasped_as_it_stands_is_turned() {
    let plan = mug_by_the_handle();
    for seed in [10014u64, 19014] {
        let spec = mug_shelf(seed);
        let (session, report, turns) = run_recording_turns(&Config::default(), &spec, &plan);
        assert!(
            report.success(),
            "seed {seed}: {:?}",
            report.steps[0].outcome
        );
        assert_eq!(reasons(&turns), [NoGraspOnPart], "seed {seed}");
        assert!(held_by_the_handle(&session), "seed {seed}");

        let failure = first_step_failure(&spec, &plan, false, 2);
        assert!(failure.contains("no grasp"), "seed {seed}: {failure}");
    }
}

/// A mug on the table (the public benchmark's `table-ordinary-01`, "I am a
/// bit thirsty", at two of its trials' seeds) with its handle in view, but
/// every grasp tried on it as the mug stands fails to hold it (they slip;
/// until pinches out of level on thin parts were ranked down, the last at
/// seed 5015 closed on the body, and seed 6015, held at once now, was the
/// other seed here). The pipeline then
/// turns the mug once, looks again, holds it by the handle and hands it
/// over; with the turn switched off the step fails as the arm reported.
#[test]
fn a_mug_whose_handle_does_not_hold_as_it_stands_is_turned() {
    let plan = Plan::from_json(
        r#"{"version":1,"task":"hand the user the mug","steps":[
        {"step":1,"action":"grasp","target":{"object":"mug","part":"handle"}},
        {"step":2,"action":"handover","target":{"object":"mug"},"destination":{"place":"user"}}]}"#,
    )
    .unwrap();
    for (seed, refused) in [(5015u64, "slipped"), (19015, "slipped")] {
        let spec = SceneSpec::with_objects(
            SceneKind::Table,
            seed,
            ["pen", "mug", "banana", "hammer", "scissors", "apple"],
        );
        let (session, report, turns) = run_recording_turns(&Config::default(), &spec, &plan);
        assert!(report.success(), "seed {seed}: {:?}", report.steps);
        assert_eq!(reasons(&turns), [NotHeldOnPart], "seed {seed}");
        assert!(held_by_the_handle(&session), "seed {seed}");

        let failure = first_step_failure(&spec, &plan, false, 2);
        assert!(failure.contains(refused), "seed {seed}: {failure}");
    }
}

/// `cabinet-simple-05` at seed 14014: the mug's handle is out of view, so
/// the mug is turned; the handle is then in view but every grasp tried on
/// it slips, so the mug is turned again (`max_part_turns` = 2) and held by
/// the handle. With one turn allowed the step ends in the slip.
#[test]
fn a_second_turn_follows_a_handle_that_slips_after_the_first() {
    let (plan, spec) = (mug_by_the_handle(), mug_shelf(14014));
    let (session, report, turns) = run_recording_turns(&Config::default(), &spec, &plan);
    assert!(report.success(), "{:?}", report.steps[0].outcome);
    assert_eq!(reasons(&turns), [PartNotInView, NotHeldOnPart]);
    assert!(held_by_the_handle(&session));

    let failure = first_step_failure(&spec, &plan, true, 1);
    assert!(failure.contains("slipped"), "{failure}");
}

/// The expansion row of Table 4's `target` ("apple", "fruit knife
/// handle", …) at one trial seed (`eval localization --trials 1 --seed S`).
fn table4_expansion_row(config: &Config, seed: u64, target: &str) -> LocalizationRow {
    let rows =
        localization_experiment(config, &[Strategy::Expansion], 1, seed, &mut |_, _| {}).unwrap();
    rows.into_iter().find(|r| r.target == target).unwrap()
}

/// Table 4's apple in the cabinet, localized by the paper's expansion (the
/// dilated mask only), at four trial seeds (`eval localization --seed S
/// --trials 1`) where it stands in a corner, 4–30 mm from the back and
/// side walls. The rim of background the dilation keeps holds strips of
/// both boards, not the parts behind the apple or above the strips: a
/// hand whose far finger went down behind the apple, or was swept back
/// up along a board, met no point and hit the wall. With the boards
/// continued where the camera saw no free space, the top grasp holds.
#[test]
fn an_apple_in_a_cabinet_corner_is_taken_clear_of_the_walls() {
    let apple_row = |config: &Config, seed: u64| table4_expansion_row(config, seed, "apple");
    let mut without = Config::default();
    without.detector.walls = false;
    for seed in [21u64, 26, 101, 155] {
        let row = apple_row(&Config::default(), seed);
        assert_eq!(row.successes, 1, "seed {seed}: {:?}", row.failures);
        let row = apple_row(&without, seed);
        assert_eq!(
            row.failures.get("collision"),
            Some(&1),
            "seed {seed} without walls: {row:?}"
        );
    }
}

/// Table 4's knife handle on the table, localized by the paper's expansion,
/// at four trial seeds where every grasp used to be given up. At 48 and
/// 177 the knife lies almost under the camera: its handle's sides are
/// barely seen, the mask leaves them off, and the part cap took them for
/// more of the knife under the handle, stopping the fingertips 4 mm into
/// a 15 mm handle. At 44 and 61 RANSAC joined the ring of table around
/// the handle to the blade 7 mm up, a support plane 18° out of level that
/// the handle sank into. Now each is held by its handle.
#[test]
fn a_knife_handle_lying_under_the_camera_is_grasped() {
    for seed in [48u64, 177, 44, 61] {
        let row = table4_expansion_row(&Config::default(), seed, "fruit knife handle");
        assert_eq!(row.successes, 1, "seed {seed}: {:?}", row.failures);
    }
}
