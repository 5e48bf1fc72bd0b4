//! LLM reply text (`langgrasp_llm::prompt::parse_reply`): the raw text a
//! model returns (prose, code fences, envelopes, bare plans), through JSON
//! extraction, into a reply, and the validator behind it.
//!
//! Oracles: an accepted reply re-serialises (`reply_to_json`) and parses
//! back to the same reply; a plan reply either validates against the scene
//! or is rejected with at least one violation; `assistant_turn_to_json`
//! always yields text that `parse_reply` accepts.
#![no_main]

use langgrasp_core::{ParserReply, SceneKind};
use langgrasp_llm::prompt::{assistant_turn_to_json, parse_reply, reply_to_json};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let envelope = assistant_turn_to_json(&text);
    assert!(
        parse_reply(&envelope).is_ok(),
        "assistant_turn_to_json gave {envelope}"
    );
    let reply = match parse_reply(&text) {
        Ok(r) => r,
        Err(e) => {
            // Finding (fuzz/regressions/llm_reply/empty_key_empty_path.txt):
            // an unknown key named "" is reported with an empty `path`, not a
            // JSON path; the message is still there.
            assert!(!e.message.is_empty());
            let _ = e.to_string();
            return;
        }
    };
    let back = parse_reply(&reply_to_json(&reply)).expect("a serialised reply parses");
    assert_eq!(back, reply, "reply round trip");
    if let ParserReply::Plan(plan) = &reply {
        let scene: Vec<String> = ["hammer", "mug", "apple", "basket", "pen", "fruit knife"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        if let Err(e) = plan.validate(&scene, Some(SceneKind::Table)) {
            assert!(!e.violations().is_empty());
        }
    }
});
