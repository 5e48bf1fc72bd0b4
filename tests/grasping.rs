//! Grasps in the simulated world that used to fail, kept holding.

use langgrasp::config::Config;
use langgrasp::session::SimSession;
use langgrasp::sim::SceneSpec;
use langgrasp_core::{Plan, SceneKind};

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

/// A mug on a cabinet shelf with its handle turned to the back wall,
/// hidden behind its own body (the public benchmark's `cabinet-simple-05`,
/// "pick up the mug by the handle", at the seed its first trial draws).
/// The pipeline picks the mug up, sets it down turned round where it
/// stood, looks again and grasps the handle; with the turn switched off
/// the whole mug is grasped instead, and the simulator's judge refuses
/// that as the wrong part.
#[test]
fn a_mug_with_its_handle_out_of_view_is_turned_round_to_find_it() {
    let plan = Plan::from_json(
        r#"{"version":1,"task":"pick up the mug by the handle","steps":[
        {"step":1,"action":"grasp","target":{"object":"mug","part":"handle"}}]}"#,
    )
    .unwrap();
    let spec = SceneSpec::with_objects(
        SceneKind::Cabinet,
        14,
        ["pen", "scissors", "sponge", "mug", "apple", "vase", "mouse"],
    );
    let turns = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let seen = turns.clone();
    let observer = move |e: &langgrasp_core::PipelineEvent| {
        if let langgrasp_core::PipelineEvent::TurnedForPart { yaw_deg, .. } = e {
            seen.lock().unwrap().push(*yaw_deg);
        }
    };
    let session = SimSession::with_observer(
        &Config::default(),
        &spec,
        SimSession::offline_parser(),
        Some(Box::new(observer)),
    )
    .unwrap();
    let report = session.execute(&plan).unwrap();
    assert!(report.success(), "{:?}", report.steps[0].outcome);
    let turns = turns.lock().unwrap().clone();
    assert_eq!(turns.len(), 1, "{turns:?}");
    assert!(turns[0].abs() >= 89.0, "{turns:?}");
    // set down once (the turn), then held by the handle
    let events = session.world.events();
    let placed = events
        .iter()
        .filter(|e| matches!(e, langgrasp::sim::WorldEvent::Placed(p) if p.object == "mug"))
        .count();
    assert_eq!(placed, 1);
    assert!(events.iter().any(|e| matches!(e,
        langgrasp::sim::WorldEvent::Grasped { object, part, .. } if object == "mug" && part == "handle")));

    let mut config = Config::default();
    config.pipeline.turn_for_hidden_part = false;
    let session = SimSession::new(&config, &spec, SimSession::offline_parser()).unwrap();
    let report = session.execute(&plan).unwrap();
    let failure = report.steps[0].failure().expect("grasped without the turn");
    assert!(failure.to_string().contains("wrong part"), "{failure}");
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
    let plan = Plan::from_json(
        r#"{"version":1,"task":"pick up the mug by the handle","steps":[
        {"step":1,"action":"grasp","target":{"object":"mug","part":"handle"}}]}"#,
    )
    .unwrap();
    for seed in [10014u64, 19014] {
        let spec = SceneSpec::with_objects(
            SceneKind::Cabinet,
            seed,
            ["pen", "scissors", "sponge", "mug", "apple", "vase", "mouse"],
        );
        let why = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let seen = why.clone();
        let observer = move |e: &langgrasp_core::PipelineEvent| {
            if let langgrasp_core::PipelineEvent::TurnedForPart { why, .. } = e {
                seen.lock().unwrap().push(*why);
            }
        };
        let session = SimSession::with_observer(
            &Config::default(),
            &spec,
            SimSession::offline_parser(),
            Some(Box::new(observer)),
        )
        .unwrap();
        let report = session.execute(&plan).unwrap();
        assert!(
            report.success(),
            "seed {seed}: {:?}",
            report.steps[0].outcome
        );
        assert_eq!(
            *why.lock().unwrap(),
            [langgrasp_core::TurnReason::NoGraspOnPart],
            "seed {seed}"
        );
        assert!(session.world.events().iter().any(|e| matches!(e,
            langgrasp::sim::WorldEvent::Grasped { object, part, .. } if object == "mug" && part == "handle")));

        let mut config = Config::default();
        config.pipeline.turn_for_hidden_part = false;
        let session = SimSession::new(&config, &spec, SimSession::offline_parser()).unwrap();
        let report = session.execute(&plan).unwrap();
        let failure = report.steps[0].failure().expect("grasped without the turn");
        assert!(
            failure.to_string().contains("no grasp"),
            "seed {seed}: {failure}"
        );
    }
}

/// A mug on the table (the public benchmark's `table-ordinary-01`, "I am a
/// bit thirsty", at two of its trials' seeds) with its handle in view, but
/// every grasp tried on it as the mug stands fails to hold it (seed 5015:
/// the fingers close on the body; seed 6015: they slip). The pipeline then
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
    for (seed, refused) in [(5015u64, "wrong part"), (6015, "slipped")] {
        let spec = SceneSpec::with_objects(
            SceneKind::Table,
            seed,
            ["pen", "mug", "banana", "hammer", "scissors", "apple"],
        );
        let why = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
        let seen = why.clone();
        let observer = move |e: &langgrasp_core::PipelineEvent| {
            if let langgrasp_core::PipelineEvent::TurnedForPart { why, .. } = e {
                seen.lock().unwrap().push(*why);
            }
        };
        let session = SimSession::with_observer(
            &Config::default(),
            &spec,
            SimSession::offline_parser(),
            Some(Box::new(observer)),
        )
        .unwrap();
        let report = session.execute(&plan).unwrap();
        assert!(report.success(), "seed {seed}: {:?}", report.steps);
        assert_eq!(
            *why.lock().unwrap(),
            [langgrasp_core::TurnReason::NotHeldOnPart],
            "seed {seed}"
        );
        assert!(session.world.events().iter().any(|e| matches!(e,
            langgrasp::sim::WorldEvent::Grasped { object, part, .. } if object == "mug" && part == "handle")));

        let mut config = Config::default();
        config.pipeline.turn_for_hidden_part = false;
        let session = SimSession::new(&config, &spec, SimSession::offline_parser()).unwrap();
        let report = session.execute(&plan).unwrap();
        let failure = report.steps[0].failure().expect("held without the turn");
        assert!(
            failure.to_string().contains(refused),
            "seed {seed}: {failure}"
        );
    }
}

/// `cabinet-simple-05` at seed 14014: the mug's handle is out of view, so
/// the mug is turned; the handle is then in view but every grasp tried on
/// it slips, so the mug is turned again (`max_part_turns` = 2) and held by
/// the handle. With one turn allowed the step ends in the slip.
#[test]
fn a_second_turn_follows_a_handle_that_slips_after_the_first() {
    let plan = Plan::from_json(
        r#"{"version":1,"task":"pick up the mug by the handle","steps":[
        {"step":1,"action":"grasp","target":{"object":"mug","part":"handle"}}]}"#,
    )
    .unwrap();
    let spec = SceneSpec::with_objects(
        SceneKind::Cabinet,
        14014,
        ["pen", "scissors", "sponge", "mug", "apple", "vase", "mouse"],
    );
    let why = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let seen = why.clone();
    let observer = move |e: &langgrasp_core::PipelineEvent| {
        if let langgrasp_core::PipelineEvent::TurnedForPart { why, .. } = e {
            seen.lock().unwrap().push(*why);
        }
    };
    let session = SimSession::with_observer(
        &Config::default(),
        &spec,
        SimSession::offline_parser(),
        Some(Box::new(observer)),
    )
    .unwrap();
    let report = session.execute(&plan).unwrap();
    assert!(report.success(), "{:?}", report.steps[0].outcome);
    use langgrasp_core::TurnReason::{NotHeldOnPart, PartNotInView};
    assert_eq!(*why.lock().unwrap(), [PartNotInView, NotHeldOnPart]);

    let mut config = Config::default();
    config.pipeline.max_part_turns = 1;
    let session = SimSession::new(&config, &spec, SimSession::offline_parser()).unwrap();
    let report = session.execute(&plan).unwrap();
    let failure = report.steps[0].failure().expect("held after one turn");
    assert!(failure.to_string().contains("slipped"), "{failure}");
}
