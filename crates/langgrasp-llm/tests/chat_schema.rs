//! The reply and plan schemas against a JSON Schema validator, and the
//! envelope written for fine-tuning against the strict schema.

use langgrasp_core::{ParserReply, Plan};
use langgrasp_llm::prompt;
use serde_json::{Value, json};

fn validator(schema: &Value) -> jsonschema::Validator {
    jsonschema::validator_for(schema).expect("a valid JSON Schema")
}

const SPEC_EXAMPLE: &str = r#"{"version": 1, "task": "The user wants to drive a nail; hand over the hammer handle first.",
  "steps": [
    {"step": 1, "action": "detect",   "target": {"object": "hammer"}},
    {"step": 2, "action": "grasp",    "target": {"object": "hammer", "part": "head"}},
    {"step": 3, "action": "handover", "target": {"object": "hammer", "part": "head"},
     "destination": {"place": "user"}}]}"#;

fn place_plan() -> Plan {
    Plan::from_json(
        r#"{"version":1,"task":"Put the apple in the basket.","steps":[
      {"step":1,"action":"grasp","target":{"object":"apple","attributes":["red"]}},
      {"step":2,"action":"place","target":{"object":"apple"},"destination":{"object":"basket"}}]}"#,
    )
    .unwrap()
}

#[test]
fn the_loose_plan_schema_accepts_the_spec_example_and_rejects_extras() {
    let v = validator(&prompt::plan_json_schema());
    let ex: Value = serde_json::from_str(SPEC_EXAMPLE).unwrap();
    assert!(v.is_valid(&ex));
    let mut bad = ex.clone();
    bad["steps"][0]["pose"] = json!([0, 0, 0]);
    assert!(!v.is_valid(&bad));
    let mut bad = ex.clone();
    bad["steps"][0]["action"] = json!("throw");
    assert!(!v.is_valid(&bad));
    let mut bad = ex;
    bad["steps"][2]["destination"] = json!({"place": "kitchen"});
    assert!(!v.is_valid(&bad));
}

#[test]
fn the_strict_schema_wants_every_key_and_our_envelopes_satisfy_it() {
    let strict = validator(&prompt::reply_json_schema(true));
    let loose = validator(&prompt::reply_json_schema(false));
    for reply in [
        ParserReply::Plan(Plan::from_json(SPEC_EXAMPLE).unwrap()),
        ParserReply::Plan(place_plan()),
        ParserReply::Question("Which mug?".into()),
        ParserReply::Decline("There is no wrench here.".into()),
    ] {
        let text = prompt::reply_to_json(&reply);
        let v: Value = serde_json::from_str(&text).unwrap();
        let errs: Vec<String> = strict.iter_errors(&v).map(|e| e.to_string()).collect();
        assert!(errs.is_empty(), "{text}: {errs:?}");
        assert!(loose.is_valid(&v));
        assert_eq!(prompt::parse_reply(&text).unwrap(), reply);
    }
    // the compact form (keys left out) is loose-valid but not strict-valid
    let compact: Value =
        json!({"reply": "plan", "plan": serde_json::from_str::<Value>(SPEC_EXAMPLE).unwrap()});
    assert!(loose.is_valid(&compact));
    assert!(!strict.is_valid(&compact));
    // hostile shapes are rejected by the schema as well as by the parser
    let motions =
        json!({"reply": "plan", "plan": null, "text": null, "motions": [[0.1, 0.2, 0.3]]});
    assert!(!strict.is_valid(&motions));
    assert!(prompt::parse_reply(&motions.to_string()).is_err());
    let kind = json!({"reply": "execute", "plan": null, "text": "movej"});
    assert!(!strict.is_valid(&kind));
    assert!(prompt::parse_reply(&kind.to_string()).is_err());
}

#[test]
fn the_response_format_wraps_the_strict_schema() {
    let rf = prompt::response_format_json_schema();
    assert_eq!(rf["type"], "json_schema");
    assert_eq!(rf["json_schema"]["strict"], true);
    assert_eq!(rf["json_schema"]["schema"], prompt::reply_json_schema(true));
    let s = &rf["json_schema"]["schema"];
    assert_eq!(s["type"], "object");
    assert_eq!(s["required"], json!(["reply", "plan", "text"]));
    assert_eq!(
        s["$defs"]["Action"]["enum"],
        json!(["detect", "grasp", "place", "handover"])
    );
}
