//! Placing in the simulated world: the pipeline looks for a free spot on
//! the destination instead of releasing at its centre.

use langgrasp::config::Config;
use langgrasp::session::SimSession;
use langgrasp::sim::{ObjectStatus, SceneSpec, WorldEvent};
use langgrasp_core::{Plan, SceneKind};

/// Two items put one after the other on the same container. The second
/// must not be dropped onto (or into) the first: before the release
/// planner, the second release at the container's centre hit the first.
fn two_into(container: &str, first: &str, second: &str, seeds: std::ops::Range<u64>) {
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
        let Some((report, session)) = run(&spec, &plan) else {
            continue;
        };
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

/// `plan` executed on a session of `spec` with the default config: the
/// report and the session (its world), or `None` when the scene cannot be
/// laid out.
fn run(
    spec: &SceneSpec,
    plan: &Plan,
) -> Option<(langgrasp_core::pipeline::ExecutionReport, SimSession)> {
    let session = SimSession::new(&Config::default(), spec, SimSession::offline_parser()).ok()?;
    let report = session.execute(plan).unwrap();
    Some((report, session))
}

/// An apple put into a basket on a cabinet shelf, then the basket handed
/// over by its handle: the apple rises with the basket (it used to be an
/// obstacle to its own container's lift, in every trial), the basket is
/// held out clear of the shelves as far as the camera saw them (the
/// handover pose used to put it under the shelf above), and the user gets
/// both. (A handover can still meet a side wall the camera did not see:
/// those trials are counted, not failed.)
#[test]
fn a_basket_is_handed_over_from_the_cabinet_with_what_is_in_it() {
    let plan = Plan::from_json(
        r#"{"version":1,"task":"the apple in the basket, then the basket to me","steps":[
        {"step":1,"action":"grasp","target":{"object":"apple","part":"body"}},
        {"step":2,"action":"place","target":{"object":"apple"},"destination":{"object":"basket"}},
        {"step":3,"action":"grasp","target":{"object":"basket","part":"handle"}},
        {"step":4,"action":"handover","target":{"object":"basket"},"destination":{"place":"user"}}]}"#,
    )
    .unwrap();
    let (mut lifted, mut handed) = (0, 0);
    for seed in 40..48 {
        let spec = SceneSpec::with_objects(
            SceneKind::Cabinet,
            seed,
            ["mug", "vase", "basket", "apple", "screwdriver", "tape"],
        );
        let Some((report, session)) = run(&spec, &plan) else {
            continue;
        };
        if report.steps[1].result().is_none() {
            continue; // the apple's grasp or place: not what this test is about
        }
        if let Some(f) = report.steps[2].failure() {
            assert!(
                !f.to_string().contains("apple"),
                "seed {seed}: lifting the basket hit the apple in it: {f}"
            );
            continue;
        }
        lifted += 1;
        if let Some(f) = report.steps[3].failure() {
            assert!(
                !f.to_string().contains("shelf") && !f.to_string().contains("apple"),
                "seed {seed}: handover failed: {f}"
            );
            continue;
        }
        let with_user: Vec<String> = session
            .world
            .objects()
            .into_iter()
            .filter(|o| o.status == ObjectStatus::WithUser)
            .map(|o| o.name)
            .collect();
        assert!(
            with_user.contains(&"basket".to_string()) && with_user.contains(&"apple".to_string()),
            "seed {seed}: the user holds {with_user:?}"
        );
        handed += 1;
    }
    assert!(
        lifted >= 3 && handed * 3 >= lifted * 2,
        "{handed} of {lifted} lifted baskets handed over"
    );
}

/// Two items taken out of a cabinet and put on the table, whose spot the
/// camera does not see: the second must not land on the first (the
/// pipeline remembers where it put things).
#[test]
fn items_put_on_a_table_spot_out_of_view_do_not_land_on_each_other() {
    let plan = Plan::from_json(
        r#"{"version":1,"task":"both on the table","steps":[
        {"step":1,"action":"grasp","target":{"object":"apple","part":"body"}},
        {"step":2,"action":"place","target":{"object":"apple"},"destination":{"place":"table"}},
        {"step":3,"action":"grasp","target":{"object":"orange"}},
        {"step":4,"action":"place","target":{"object":"orange"},"destination":{"place":"table"}}]}"#,
    )
    .unwrap();
    let mut both = 0;
    for seed in 0..6 {
        let spec = SceneSpec::with_objects(
            SceneKind::Cabinet,
            seed,
            ["apple", "orange", "water bottle", "mug", "screwdriver"],
        );
        let Some((report, session)) = run(&spec, &plan) else {
            continue;
        };
        if [0usize, 2]
            .iter()
            .any(|&i| report.steps[i].result().is_none())
        {
            continue;
        }
        assert!(
            report.steps[1].result().is_some() && report.steps[3].result().is_some(),
            "seed {seed}: {:?} / {:?}",
            report.steps[1].outcome,
            report.steps[3].outcome
        );
        let supports: Vec<String> = session
            .world
            .events()
            .into_iter()
            .filter_map(|e| match e {
                WorldEvent::Placed(p) => Some(p.support),
                _ => None,
            })
            .collect();
        assert_eq!(supports, ["table", "table"], "seed {seed}");
        both += 1;
    }
    assert!(both >= 2, "only {both} trials held both grasps");
}

/// `plan` run on the cabinet shelf of `objects` at `seed` with the default
/// config: every step must succeed.
fn shelf_case_succeeds(objects: &[&str], seed: u64, plan: &str) {
    let spec = SceneSpec::with_objects(SceneKind::Cabinet, seed, objects.iter().copied());
    let plan = Plan::from_json(plan).unwrap();
    let session = SimSession::new(&Config::default(), &spec, SimSession::offline_parser()).unwrap();
    let report = session.execute(&plan).unwrap();
    assert!(report.success(), "seed {seed}: {:#?}", report.steps);
}

/// "Place the tools on the shelf into the basket" (`cabinet-complex-01`)
/// at seed 50160: the basket stands by the cabinet's side wall, whose
/// lower part near the open front is past the image's edge. The fruit
/// knife, laid across the basket, was released reaching into that wall,
/// where the camera saw nothing; cells out of view are no longer free.
#[test]
fn tools_put_into_a_basket_by_the_wall_stay_where_the_camera_looked() {
    shelf_case_succeeds(
        &[
            "hammer",
            "screwdriver",
            "fruit knife",
            "basket",
            "apple",
            "plate",
        ],
        50160,
        r#"{"version":1,"task":"the tools into the basket","steps":[
        {"step":1,"action":"grasp","target":{"object":"hammer","part":"handle"}},
        {"step":2,"action":"place","target":{"object":"hammer"},"destination":{"object":"basket"}},
        {"step":3,"action":"grasp","target":{"object":"screwdriver","part":"handle"}},
        {"step":4,"action":"place","target":{"object":"screwdriver"},"destination":{"object":"basket"}},
        {"step":5,"action":"grasp","target":{"object":"fruit knife","part":"handle"}},
        {"step":6,"action":"place","target":{"object":"fruit knife"},"destination":{"object":"basket"}}]}"#,
    );
}

/// "Move the apple into the basket" (`cabinet-complex-05`) at seed 21044:
/// the camera saw the apple's near half, and the release put its hidden
/// back half into the basket's far wall. The held item is now taken to go
/// on behind what was seen to its catalogue width.
#[test]
fn an_apple_put_into_a_basket_has_room_for_its_hidden_back() {
    shelf_case_succeeds(
        &["mug", "vase", "basket", "apple", "screwdriver", "tape"],
        21044,
        r#"{"version":1,"task":"the apple into the basket","steps":[
        {"step":1,"action":"grasp","target":{"object":"apple","part":"body"}},
        {"step":2,"action":"place","target":{"object":"apple"},"destination":{"object":"basket"}}]}"#,
    );
}

/// "Take the vase out of the cabinet" (`cabinet-simple-01`) at the seeds
/// of three 4-trial runs: a hand tilted 30° down onto the vase's neck
/// (reaching over its shoulder and under the shelf above) outranked the
/// level grasp by the place term and collided; both now rank as level.
#[test]
fn a_vase_to_be_set_down_is_taken_by_the_neck_with_a_level_hand() {
    for seed in [50040u64, 60041, 60042] {
        shelf_case_succeeds(
            &["mug", "vase", "basket", "apple", "screwdriver", "tape"],
            seed,
            r#"{"version":1,"task":"take the vase out","steps":[
            {"step":1,"action":"grasp","target":{"object":"vase","part":"neck"}},
            {"step":2,"action":"place","target":{"object":"vase"},"destination":{"place":"table"}}]}"#,
        );
    }
}
