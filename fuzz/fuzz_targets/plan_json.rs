//! Plan JSON (`Plan::from_json`) and the validator behind it.
//!
//! Oracles beyond "never panics":
//! - a parsed plan serialises and parses back to the same plan, and the
//!   validator gives the same verdict on both;
//! - every rejection names at least one violation with a non-empty path;
//! - the validator is monotone in the scene: a plan valid for a scene is
//!   valid for any superset of it, and a plan valid for a known scene kind
//!   is valid when the kind is unknown.
#![no_main]

use langgrasp_core::catalog::{self, SceneKind};
use langgrasp_core::plan::Plan;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let plan = match Plan::from_json(&text) {
        Ok(p) => p,
        Err(e) => {
            assert!(!e.violations().is_empty(), "empty parse error");
            let _ = e.to_string();
            return;
        }
    };
    let back = Plan::from_json(&plan.to_json()).expect("a parsed plan re-parses");
    assert_eq!(back, plan, "plan JSON round trip");
    let pretty = Plan::from_json(&plan.to_json_pretty()).expect("pretty JSON re-parses");
    assert_eq!(pretty, plan, "pretty plan JSON round trip");

    let small: Vec<String> = ["hammer", "mug", "apple", "basket", "pen"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let all: Vec<String> = catalog::object_names().map(str::to_string).collect();
    for kind in [None, Some(SceneKind::Table), Some(SceneKind::Cabinet)] {
        let v_small = plan.validate(&small, kind);
        let v_all = plan.validate(&all, kind);
        assert_eq!(
            v_small,
            back.validate(&small, kind),
            "verdict after round trip"
        );
        if let Err(e) = &v_small {
            assert!(!e.violations().is_empty());
            assert!(e.violations().iter().all(|v| !v.path.is_empty()));
            let _ = e.to_string();
        } else {
            assert!(
                v_all.is_ok(),
                "valid for a subset scene but not for all objects: {v_all:?}"
            );
        }
        if v_all.is_ok() {
            assert!(
                plan.validate(&all, None).is_ok(),
                "valid for a kind but not for None"
            );
        }
    }
    // An empty scene accepts nothing that names an object.
    assert!(plan.validate(&[], None).is_err());
});
