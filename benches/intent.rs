//! Latency of the offline intent parser per user turn (target: ≤ 1 ms).
//!
//! `cargo bench -p langgrasp-llm --bench intent -- --warm-up-time 1 --measurement-time 3`
//!
//! Each benchmark answers the last user turn of a dialogue; the parser
//! replays the earlier turns, so the multi-turn figure is the cost of the
//! final turn including that replay.

// criterion's macros generate undocumented items
#![allow(missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use langgrasp_core::catalog::SceneKind;
use langgrasp_core::{Dialogue, IntentParser, SceneContext};
use langgrasp_llm::commonsense::CommonsenseParser;
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let p = CommonsenseParser::new();
    let cases: [(&str, &[&str], &[&str]); 5] = [
        (
            "simple",
            &["pen", "mug", "banana", "hammer", "scissors", "apple"],
            &["Hand me the hammer, please."],
        ),
        (
            "ordinary",
            &["fruit knife", "orange", "apple", "basket", "spoon", "bowl"],
            &["I'd like to peel and cut this orange, give me something for it."],
        ),
        (
            "complex",
            &[
                "hammer",
                "fruit knife",
                "carrot",
                "orange",
                "cell phone",
                "basket",
            ],
            &["I want to hang a picture. Give me the tool and then put the phone in the basket."],
        ),
        (
            "group",
            &["cell phone", "mouse", "tape", "basket", "banana", "pen"],
            &["Clear the office things off the table into the basket."],
        ),
        (
            "clarify-3-turns",
            &["apple", "orange", "banana", "pen", "mug"],
            &[
                "Give me a fruit.",
                "The apple, please.",
                "Confirm execution.",
            ],
        ),
    ];
    let mut g = c.benchmark_group("commonsense_turn");
    for (name, objects, turns) in cases {
        let scene = SceneContext::from_objects(objects.iter().copied(), Some(SceneKind::Table));
        let mut d = Dialogue::new();
        for (i, t) in turns.iter().enumerate() {
            d.push_user(*t);
            if i + 1 < turns.len() {
                let r = p.parse(&scene, &d).unwrap();
                d.push_reply(&r);
            }
        }
        assert!(p.parse(&scene, &d).unwrap().plan().is_some(), "{name}");
        g.bench_function(name, |b| {
            b.iter(|| p.parse(black_box(&scene), black_box(&d)).unwrap())
        });
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
