//! The offline parser on the public benchmark (`shared/benchmarks/intent/public.jsonl`),
//! scored by the harness against the targets of issue 6.

use langgrasp_llm::commonsense::CommonsenseParser;
use langgrasp_llm::harness::{self, Level};
use std::path::PathBuf;

fn public_cases() -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/benchmarks/intent/public.jsonl");
    if p.exists() {
        Some(p)
    } else {
        eprintln!("skipped: {} not found", p.display());
        None
    }
}

#[test]
fn offline_parser_meets_the_targets_on_the_public_benchmark() {
    let Some(path) = public_cases() else { return };
    let cases = harness::load_cases(&path).unwrap();
    assert_eq!(cases.len(), 64);
    let report = harness::evaluate(&CommonsenseParser::new(), &cases);
    println!("{}", report.table());
    for l in Level::ALL {
        let s = report.level(l).unwrap();
        assert!(s.su >= 0.97, "{l:?} SU {}", s.su);
        assert!(s.so >= 0.999_999, "{l:?} SO {}", s.so);
        assert!(s.ig.unwrap() >= 0.90, "{l:?} IG {:?}", s.ig);
    }
    let (c, o) = report.cq_split();
    assert!(c.unwrap() >= 0.9 && o.unwrap() >= 0.9, "CQ {c:?} {o:?}");
    // the JSON interface
    let j = report.to_json();
    for l in ["simple", "ordinary", "complex"] {
        for k in ["cases", "su", "so", "ig", "overall", "cq"] {
            assert!(j["levels"][l].get(k).is_some(), "{l}.{k}");
        }
    }
    let first = &j["cases"][0];
    for k in ["id", "su", "so", "ig", "cq", "plan", "why"] {
        assert!(first.get(k).is_some(), "cases[0].{k}");
    }
}
