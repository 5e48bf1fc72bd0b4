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
