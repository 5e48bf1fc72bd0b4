//! The `langgrasp` command as a user runs it.

use std::process::Command;

fn langgrasp() -> Command {
    Command::new(env!("CARGO_BIN_EXE_langgrasp"))
}

fn shared(path: &str) -> Option<std::path::PathBuf> {
    let p = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared")
        .join(path);
    p.exists().then_some(p)
}

#[test]
fn help_teaches_the_main_job() {
    let out = langgrasp().arg("--help").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("langgrasp demo"), "{text}");
    for sub in [
        "demo",
        "run",
        "eval",
        "scene",
        "finetune-data",
        "calibrate",
        "config",
    ] {
        assert!(text.contains(sub), "{sub} missing from --help");
    }
}

#[test]
fn the_default_config_prints_and_reads_back() {
    let out = langgrasp().arg("config").output().unwrap();
    assert!(out.status.success());
    let text = String::from_utf8(out.stdout).unwrap();
    let cfg = langgrasp::config::Config::parse(&text).unwrap();
    assert_eq!(cfg, langgrasp::config::Config::default());
    let dir = tempdir();
    let bad = dir.join("bad.toml");
    std::fs::write(&bad, "[localiser]\nstrategy = \"mask\"\n").unwrap();
    let out = langgrasp()
        .args(["--config", bad.to_str().unwrap(), "config"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("localiser"));
}

fn tempdir() -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!(
        "langgrasp-cli-{}-{:?}",
        std::process::id(),
        std::thread::current().id()
    ));
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A small, clean render so the test is quick.
fn small_config(dir: &std::path::Path) -> std::path::PathBuf {
    let p = dir.join("small.toml");
    std::fs::write(
        &p,
        "[sim]\nwidth = 640\nheight = 360\nnoise = false\nsegmenter_errors = false\n",
    )
    .unwrap();
    p
}

#[test]
fn demo_declines_an_object_that_is_not_there_with_a_non_zero_exit() {
    let dir = tempdir();
    let cfg = small_config(&dir);
    let out = langgrasp()
        .args([
            "--config",
            cfg.to_str().unwrap(),
            "demo",
            "Hand me the wrench.",
            "--non-interactive",
            "--out",
        ])
        .arg(dir.join("out"))
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&out.stdout)
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("wrench"), "{text}");
}

#[test]
fn demo_prints_the_plan_and_the_steps() {
    let dir = tempdir();
    let cfg = small_config(&dir);
    let json = dir.join("run.json");
    let out = langgrasp()
        .args([
            "--config",
            cfg.to_str().unwrap(),
            "demo",
            "Hand me the banana.",
            "--non-interactive",
            "--json",
        ])
        .arg(&json)
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("\"action\": \"grasp\""), "{text}");
    assert!(text.contains("step 1 grasp banana"), "{text}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["plan"]["steps"][0]["target"]["object"], "banana");
    assert_eq!(v["success"].as_bool(), Some(out.status.success()));
}

#[test]
fn eval_intent_writes_the_interface_json() {
    let Some(cases) = shared("benchmarks/intent/public.jsonl") else {
        eprintln!("NOTICE: ../shared/benchmarks/intent/public.jsonl not found; skipped");
        return;
    };
    let dir = tempdir();
    let json = dir.join("intent.json");
    let out = langgrasp()
        .args(["eval", "intent", "--cases"])
        .arg(&cases)
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    for level in ["simple", "ordinary", "complex"] {
        let l = &v["levels"][level];
        for k in ["cases", "su", "so", "ig", "overall", "cq"] {
            assert!(!l[k].is_null() || k == "ig", "{level}.{k} missing");
        }
        assert!(l["su"].as_f64().unwrap() <= 1.0);
    }
    assert!(v["cases"].as_array().unwrap().len() >= 64);
}

#[test]
fn run_refuses_missing_files_with_a_message() {
    let out = langgrasp()
        .args([
            "run",
            "--rgb",
            "/nonexistent/c.png",
            "--depth",
            "/nonexistent/d.png",
            "--intrinsics",
            "/nonexistent/k.json",
            "--mask-dir",
            "/nonexistent",
            "hand me the banana",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/k.json"));
}
