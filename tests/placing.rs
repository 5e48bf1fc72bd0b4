//! Placing in the simulated world: the pipeline looks for a free spot on
//! the destination instead of releasing at its centre.

use langgrasp::config::Config;
use langgrasp::session::SimSession;
use langgrasp::sim::{SceneSpec, WorldEvent};
use langgrasp_core::{Plan, SceneKind};

/// Two items put one after the other on the same container. The second
/// must not be dropped onto (or into) the first: before the release
/// planner, the second release at the container's centre hit the first.
fn two_into(container: &str, first: &str, second: &str, seeds: std::ops::Range<u64>) {
    let config = Config::default();
    let plan = Plan::from_json(&format!(
        r#"{{"version":1,"task":"put both in the {container}","steps":[
        {{"step":1,"action":"grasp","target":{{"object":"{first}"}}}},
        {{"step":2,"action":"place","target":{{"object":"{first}"}},"destination":{{"object":"{container}"}}}},
        {{"step":3,"action":"grasp","target":{{"object":"{second}"}}}},
        {{"step":4,"action":"place","target":{{"object":"{second}"}},"destination":{{"object":"{container}"}}}}]}}"#
    ))
    .unwrap();
    let mut both_grasped = 0;
    for seed in seeds {
        let spec = SceneSpec::with_objects(
            SceneKind::Table,
            seed,
            [first, second, container, "pen", "mug"],
        );
        let Ok(session) = SimSession::new(&config, &spec, SimSession::offline_parser()) else {
            continue;
        };
        let report = session.execute(&plan).unwrap();
        // Grasp failures are the detector's business; this test is about
        // the places of trials whose grasps held.
        let grasps_held = [0usize, 2]
            .iter()
            .all(|&i| report.steps[i].result().is_some());
        if !grasps_held {
            continue;
        }
        both_grasped += 1;
        for (i, item) in [(1usize, first), (3, second)] {
            assert!(
                report.steps[i].result().is_some(),
                "seed {seed}: placing the {item} into the {container} failed: {:?}",
                report.steps[i].outcome
            );
            let placed = session
                .world
                .events()
                .into_iter()
                .rev()
                .find_map(|e| match e {
                    WorldEvent::Placed(p) if p.object == item => Some(p),
                    _ => None,
                });
            let p = placed.unwrap_or_else(|| panic!("seed {seed}: no place of the {item}"));
            assert!(
                p.inside.as_deref() == Some(container) || p.support == container,
                "seed {seed}: the {item} ended on the {} (inside {:?}), not in the {container}",
                p.support,
                p.inside
            );
        }
    }
    assert!(
        both_grasped >= 2,
        "only {both_grasped} trials held both grasps"
    );
}

#[test]
fn a_second_item_on_a_plate_goes_beside_the_first() {
    two_into("plate", "banana", "apple", 0..6);
}

#[test]
fn items_in_a_basket_avoid_its_handle() {
    two_into("basket", "orange", "apple", 0..6);
}
