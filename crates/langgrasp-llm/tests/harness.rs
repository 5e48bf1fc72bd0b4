//! The scorer on hand-made plans whose SU/SO/IG/CQ are known exactly.

use langgrasp_core::Plan;
use langgrasp_core::catalog::SceneKind;
use langgrasp_llm::harness::{
    self, BenchCase, CaseResult, Level, LevelSummary, ReplyRecord, Report,
};

fn case(line: &str) -> BenchCase {
    harness::parse_cases(&line.replace('\n', " "))
        .unwrap()
        .remove(0)
}

fn hammer_case() -> BenchCase {
    case(
        r#"{"id": "h", "level": "simple", "scene": {"kind": "table", "objects": ["hammer", "mug", "pen"]},
        "dialogue": ["Hand me the hammer.", "Confirm execution."],
        "expected": {"order": "strict", "steps": [
          {"action": "grasp", "object": ["hammer"], "part": ["head"]},
          {"action": "handover", "object": ["hammer"], "destination": ["user"]}]}}"#,
    )
}

fn food_case() -> BenchCase {
    case(
        r#"{"id": "f", "level": "complex", "scene": {"kind": "table", "objects": ["orange", "apple", "basket", "bowl"]},
        "dialogue": ["Put the food into the basket."],
        "expected": {"order": "any", "steps": [
          {"action": "grasp", "object": ["orange"]},
          {"action": "place", "object": ["orange"], "destination": ["basket"]},
          {"action": "grasp", "object": ["apple"]},
          {"action": "place", "object": ["apple"], "destination": ["basket"]}]}}"#,
    )
}

/// A plan from `action object[:part][>dest]` items.
fn plan(items: &[&str]) -> Plan {
    let steps: Vec<String> = items
        .iter()
        .enumerate()
        .map(|(i, it)| {
            let (head, dest) = match it.split_once('>') {
                Some((h, d)) => (h, Some(d)),
                None => (*it, None),
            };
            let (action, rest) = head.split_once(' ').unwrap();
            let (object, part) = match rest.split_once(':') {
                Some((o, p)) => (o, Some(p)),
                None => (rest, None),
            };
            let mut t = format!(r#"{{"object": "{object}""#);
            if let Some(p) = part {
                t.push_str(&format!(r#", "part": "{p}""#));
            }
            t.push('}');
            let d = match dest {
                Some(d @ ("user" | "table" | "cabinet")) => {
                    format!(r#", "destination": {{"place": "{d}"}}"#)
                }
                Some(d) => format!(r#", "destination": {{"object": "{d}"}}"#),
                None => String::new(),
            };
            format!(
                r#"{{"step": {}, "action": "{action}", "target": {t}{d}}}"#,
                i + 1
            )
        })
        .collect();
    Plan::from_json(&format!(
        r#"{{"version": 1, "task": "t", "steps": [{}]}}"#,
        steps.join(",")
    ))
    .unwrap()
}

fn score(c: &BenchCase, items: &[&str]) -> (f64, f64, Option<f64>) {
    let s = harness::score_plan(c, Some(&plan(items)));
    (s.su, s.so, s.ig)
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() < 1e-12
}

#[test]
fn strict_order_fractions() {
    let c = hammer_case();
    assert_eq!(
        score(&c, &["grasp hammer:head", "handover hammer>user"]),
        (1.0, 1.0, Some(1.0))
    );
    // the part is repeated on the handover: still a part of the hammer
    assert_eq!(
        score(
            &c,
            &[
                "detect hammer",
                "grasp hammer:head",
                "handover hammer:head>user"
            ]
        ),
        (1.0, 1.0, Some(1.0))
    );
    // wrong part: 5 of 6 fields, IG 0, SU unaffected
    let (su, so, ig) = score(&c, &["grasp hammer:handle", "handover hammer>user"]);
    assert_eq!((su, ig), (1.0, Some(0.0)));
    assert!(close(so, 5.0 / 6.0), "{so}");
    // no part: 5 of 5 fields, but IG 0
    assert_eq!(
        score(&c, &["grasp hammer", "handover hammer>user"]),
        (1.0, 1.0, Some(0.0))
    );
    // wrong object: action 2/2, object 0/2, part 0/1, destination 1/1
    let (su, so, ig) = score(&c, &["grasp mug:handle", "handover mug>user"]);
    assert_eq!((su, ig), (0.0, Some(0.0)));
    assert!(close(so, 3.0 / 6.0), "{so}");
    // extra steps: their 2 + 3 fields are wrong
    let (su, so, ig) = score(
        &c,
        &[
            "grasp hammer:head",
            "handover hammer>user",
            "grasp pen",
            "handover pen>user",
        ],
    );
    assert_eq!((su, ig), (0.0, Some(1.0)));
    assert!(close(so, 6.0 / 11.0), "{so}");
    // a missing step: what is there is right
    assert_eq!(score(&c, &["grasp hammer:head"]), (0.0, 1.0, Some(1.0)));
    // steps swapped out of order (the validator rejects a handover first)
    let s = harness::score_plan(
        &c,
        Some(&plan(&["handover hammer>user", "grasp hammer:head"])),
    );
    assert_eq!((s.su, s.so, s.ig), (0.0, 0.0, Some(0.0)));
    assert!(s.why[0].contains("validator"), "{:?}", s.why);
    // no plan
    let s = harness::score_plan(&c, None);
    assert_eq!((s.su, s.so, s.ig), (0.0, 0.0, Some(0.0)));
    // a plan naming an object not in the scene
    let s = harness::score_plan(&c, Some(&plan(&["grasp banana", "handover banana>user"])));
    assert_eq!((s.su, s.so), (0.0, 0.0));
    // text that is not a plan
    let s = harness::score_plan_text(&c, r#"{"version": 1, "task": "t", "steps": [], "x": 1}"#);
    assert_eq!((s.su, s.so), (0.0, 0.0));
}

#[test]
fn any_order_fractions() {
    let c = food_case();
    let all = [
        "grasp orange",
        "place orange>basket",
        "grasp apple",
        "place apple>basket",
    ];
    assert_eq!(score(&c, &all), (1.0, 1.0, None));
    let swapped = [
        "grasp apple:body",
        "place apple>basket",
        "grasp orange",
        "place orange>basket",
    ];
    assert_eq!(score(&c, &swapped), (1.0, 1.0, None));
    // one destination wrong: 9 of 10 fields
    let (su, so, _) = score(
        &c,
        &[
            "grasp apple",
            "place apple>bowl",
            "grasp orange",
            "place orange>basket",
        ],
    );
    assert_eq!(su, 0.0);
    assert!(close(so, 9.0 / 10.0), "{so}");
    // one pair missing
    assert_eq!(
        score(&c, &["grasp orange", "place orange>basket"]),
        (0.0, 1.0, None)
    );
    // the pair for the bowl is not an expected pair: its 3 + 3 fields are wrong
    let (su, so, _) = score(
        &c,
        &[
            "grasp orange",
            "place orange>basket",
            "grasp bowl:rim",
            "place bowl>basket",
        ],
    );
    assert_eq!(su, 0.0);
    assert!(close(so, 5.0 / 11.0), "{so}");
    // the part of a grasp that leaves the part open must be a part of the object
    let pen = case(
        r#"{"id": "p", "level": "simple", "scene": {"objects": ["pen", "cup"]}, "dialogue": ["Pick up the pen."],
        "expected": {"order": "strict", "steps": [{"action": "grasp", "object": ["pen"]}]}}"#,
    );
    assert_eq!(score(&pen, &["grasp pen:cap"]), (1.0, 1.0, None));
}

#[test]
fn clarification_and_level_means() {
    let mut c = hammer_case();
    let q = ReplyRecord::Question("Which one?".into());
    let p = ReplyRecord::Plan("{}".into());
    assert_eq!(harness::score_cq(&c, &[p.clone(), p.clone()]), 1.0);
    assert_eq!(harness::score_cq(&c, &[p.clone(), q.clone()]), 0.0);
    c.expected.clarify = true;
    assert_eq!(harness::score_cq(&c, &[q.clone(), p.clone()]), 1.0);
    assert_eq!(harness::score_cq(&c, &[p.clone(), p]), 0.0);

    let r = |id: &str, su: f64, so: f64, ig: Option<f64>, cq: f64, clarify: bool| CaseResult {
        id: id.into(),
        level: Level::Simple,
        clarify,
        su,
        so,
        ig,
        cq,
        plan: None,
        why: None,
        replies: Vec::new(),
    };
    let a = r("a", 1.0, 1.0, Some(0.5), 1.0, false);
    let b = r("b", 0.0, 0.5, None, 0.0, true);
    let s = LevelSummary::of(&[&a, &b]);
    assert_eq!(
        (s.cases, s.su, s.so, s.ig, s.cq),
        (2, 0.5, 0.75, Some(0.5), 0.5)
    );
    assert!(close(s.overall, (0.5 + 0.75 + 0.5) / 3.0));
    assert_eq!((s.cq_clarify, s.cq_other), (Some(0.0), Some(1.0)));
    let s = LevelSummary::of(&[&b]);
    assert_eq!(s.ig, None);
    assert!(close(s.overall, 0.25));
    let report = Report::from_results("x", vec![a, b]);
    let j = report.to_json();
    assert_eq!(j["levels"]["simple"]["cases"], 2);
    assert!(j["levels"].get("ordinary").is_none());
    assert_eq!(j["cases"][1]["ig"], serde_json::Value::Null);
    let t = report.table();
    assert!(
        t.contains("fine-tuned GPT-4o (paper) | complex | - | 95% | 90% | 60% | 80%"),
        "{t}"
    );
    assert!(
        t.contains("| x (ours) | simple | 2 | 50% | 75% | 50% | 58% | 50% |"),
        "{t}"
    );
}

#[test]
fn case_files_are_checked() {
    let e = harness::parse_cases("\n# comment\n{\"id\": 1}\n").unwrap_err();
    assert!(e.to_string().contains("line 3"), "{e}");
    let c = food_case();
    assert_eq!(c.scene.kind, Some(SceneKind::Table));
    assert_eq!(c.level, Level::Complex);
}
