//! The fine-tuning dataset builder: chat JSONL with validated plans, the
//! scene image on the first user turn, a seeded stratified split, stats.

use langgrasp_core::catalog::SceneKind;
use langgrasp_core::{Dialogue, IntentParser, ParserReply, Plan, RgbImage, SceneContext};
use langgrasp_llm::commonsense::CommonsenseParser;
use langgrasp_llm::finetune::{DatasetBuilder, FinetuneConfig};
use langgrasp_llm::harness::{self, Level};
use serde_json::Value;

fn scene() -> SceneContext {
    SceneContext::from_objects(["pen", "mug", "hammer", "apple"], Some(SceneKind::Table))
}

#[test]
fn teacher_dialogues_become_chat_examples() {
    let mut sc = scene();
    sc.image = Some(RgbImage::from_pixel(4, 3, image::Rgb([10, 200, 30])));
    let mut b = DatasetBuilder::new(FinetuneConfig::default());
    let t = CommonsenseParser::new();
    assert!(b.add_from_teacher(
        "a",
        Some(Level::Ordinary),
        &sc,
        &["I need to drive a nail.", "Confirm execution."],
        &t
    ));
    let ds = b.build();
    let ex = ds.train.iter().chain(&ds.validation).next().unwrap();
    let line: Value = serde_json::from_str(&ex.to_jsonl_line()).unwrap();
    let m = line["messages"].as_array().unwrap();
    let roles: Vec<&str> = m.iter().map(|x| x["role"].as_str().unwrap()).collect();
    assert_eq!(roles, ["system", "user", "assistant", "user", "assistant"]);
    assert_eq!(m[0]["content"], langgrasp_llm::prompt::system_prompt(&sc));
    // the first user turn: object list, instruction, image as a PNG data URL
    let parts = m[1]["content"].as_array().unwrap();
    assert_eq!(parts[1]["text"], "I need to drive a nail.");
    let url = parts[2]["image_url"]["url"].as_str().unwrap();
    assert!(url.starts_with("data:image/png;base64,"));
    use base64::Engine as _;
    let png = base64::engine::general_purpose::STANDARD
        .decode(&url["data:image/png;base64,".len()..])
        .unwrap();
    let back = image::load_from_memory(&png).unwrap().to_rgb8();
    assert_eq!(back.get_pixel(3, 2).0, [10, 200, 30]);
    // later user turns are plain text; assistant turns carry the plan
    assert_eq!(m[3]["content"], "Confirm execution.");
    let reply: Value = serde_json::from_str(m[2]["content"].as_str().unwrap()).unwrap();
    assert_eq!(reply["reply"], "plan");
    let plan: Plan = serde_json::from_value(reply["plan"].clone()).unwrap();
    plan.validate(&sc.objects, sc.kind).unwrap();
    assert_eq!(plan.steps[0].target.part.as_deref(), Some("head"));
    let s = &ds.stats.levels["ordinary"];
    assert_eq!(
        (
            s.examples,
            s.user_turns,
            s.plans,
            s.plan_steps,
            s.with_image
        ),
        (1, 2, 2, 4, 1)
    );
}

/// A teacher that answers with a plan naming an object not in the scene.
struct Liar;
impl IntentParser for Liar {
    fn name(&self) -> &str {
        "liar"
    }
    fn parse(&self, _: &SceneContext, _: &Dialogue) -> langgrasp_core::Result<ParserReply> {
        let p = Plan::from_json(
            r#"{"version":1,"task":"t","steps":[{"step":1,"action":"grasp","target":{"object":"banana"}}]}"#,
        )
        .unwrap();
        Ok(ParserReply::Plan(p))
    }
}

#[test]
fn invalid_plans_and_broken_recordings_are_rejected() {
    let sc = scene();
    let mut b = DatasetBuilder::new(FinetuneConfig::default());
    assert!(!b.add_from_teacher("bad", None, &sc, &["Give me a banana."], &Liar));
    assert!(
        b.rejected()[0].reason.contains("not in the scene"),
        "{:?}",
        b.rejected()
    );
    // recorded: a question, then a plan
    let mut d = Dialogue::new();
    d.push_user("Give me something.");
    d.push_assistant("Which one?");
    d.push_user("The pen.");
    d.push_assistant(
        r#"{"version":1,"task":"t","steps":[{"step":1,"action":"grasp","target":{"object":"pen"}},{"step":2,"action":"handover","target":{"object":"pen"},"destination":{"place":"user"}}]}"#,
    );
    assert!(b.add_recorded("rec", Some(Level::Simple), &sc, &d));
    // an invalid recorded plan (the pen has no blade), an unanswered turn
    let mut bad = Dialogue::new();
    bad.push_user("Give me the pen.");
    bad.push_assistant(r#"{"version":1,"task":"t","steps":[{"step":1,"action":"grasp","target":{"object":"pen","part":"blade"}}]}"#);
    assert!(!b.add_recorded("bad-part", None, &sc, &bad));
    let mut open = Dialogue::from_user("Give me the pen.");
    assert!(!b.add_recorded("open", None, &sc, &open));
    open.push_assistant("Which pen?");
    assert!(!b.add_recorded("question-only", None, &sc, &open));
    let ds = b.build();
    assert_eq!(ds.train.len() + ds.validation.len(), 1);
    assert_eq!(ds.stats.rejected.len(), 4);
    let s = &ds.stats.levels["simple"];
    assert_eq!((s.questions, s.plans), (1, 1));
    assert!(ds.stats.table().contains("bad-part"));
}

#[test]
fn the_split_is_seeded_stratified_and_stable() {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/benchmarks/intent/public.jsonl");
    let Ok(cases) = harness::load_cases(&path) else {
        eprintln!("skipped: {} not found", path.display());
        return;
    };
    let t = CommonsenseParser::new();
    let build = |seed: u64, n: usize| {
        let mut b = DatasetBuilder::new(FinetuneConfig {
            validation_fraction: 0.25,
            seed,
            include_image: true,
        });
        assert_eq!(b.add_cases(&cases[..n], &t), n);
        b.build()
    };
    let a = build(7, cases.len());
    let b = build(7, cases.len());
    assert_eq!(a, b);
    let ids = |d: &langgrasp_llm::finetune::Dataset| {
        d.validation
            .iter()
            .map(|e| e.id.clone())
            .collect::<Vec<_>>()
    };
    assert_ne!(ids(&a), ids(&build(8, cases.len())));
    for (l, s) in &a.stats.levels {
        assert_eq!(
            s.validation,
            (s.examples as f64 * 0.25).round() as usize,
            "{l}"
        );
        assert_eq!(s.train + s.validation, s.examples);
    }
    let dir = std::env::temp_dir().join(format!("lg-ft-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    a.write(dir.join("train.jsonl"), dir.join("val.jsonl"))
        .unwrap();
    let train = std::fs::read_to_string(dir.join("train.jsonl")).unwrap();
    assert_eq!(train.lines().count(), a.train.len());
    for line in train.lines() {
        let v: Value = serde_json::from_str(line).unwrap();
        assert_eq!(v.as_object().unwrap().len(), 1, "only `messages`");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
