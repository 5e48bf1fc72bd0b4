//! The API key never appears in anything a run writes: stdout, stderr, the
//! JSON results, the fine-tuning set.

use std::io::{Read, Write};
use std::net::TcpListener;
use std::process::Command;
use std::time::Duration;

const KEY: &str = "sk-test-7f3c1d9a0b2e4c6f8a1b3d5e7f9a0c2e";

/// A chat-completions endpoint on 127.0.0.1 that answers every request with
/// `status` (and echoes the Authorization header back in its body, as a
/// careless gateway might).
fn server(status: &'static str, requests: usize) -> (String, std::thread::JoinHandle<Vec<String>>) {
    let l = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = format!("http://{}/v1", l.local_addr().unwrap());
    let h = std::thread::spawn(move || {
        let mut seen = Vec::new();
        l.set_nonblocking(false).unwrap();
        for _ in 0..requests {
            let Ok((mut s, _)) = l.accept() else { break };
            s.set_read_timeout(Some(Duration::from_secs(5))).unwrap();
            let mut buf = vec![0u8; 1 << 20];
            let mut got = Vec::new();
            // read headers and body (Content-Length)
            loop {
                let n = s.read(&mut buf).unwrap_or(0);
                if n == 0 {
                    break;
                }
                got.extend_from_slice(&buf[..n]);
                let text = String::from_utf8_lossy(&got);
                if let Some(end) = text.find("\r\n\r\n") {
                    let len = text[..end]
                        .lines()
                        .find_map(|l| {
                            l.to_ascii_lowercase()
                                .strip_prefix("content-length:")
                                .map(|v| v.trim().parse::<usize>().unwrap_or(0))
                        })
                        .unwrap_or(0);
                    if got.len() >= end + 4 + len {
                        break;
                    }
                }
            }
            let req = String::from_utf8_lossy(&got).to_string();
            let auth = req
                .lines()
                .find(|l| l.to_ascii_lowercase().starts_with("authorization"))
                .unwrap_or("")
                .to_string();
            let body = format!("{{\"error\": {{\"message\": \"bad key: {auth}\"}}}}");
            let _ = write!(
                s,
                "HTTP/1.1 {status}\r\nContent-Type: application/json\r\nContent-Length: {}\r\nConnection: close\r\n\r\n{body}",
                body.len()
            );
            seen.push(req);
        }
        seen
    });
    (addr, h)
}

#[test]
fn no_output_of_a_run_contains_the_api_key() {
    let dir = std::env::temp_dir().join(format!("langgrasp-secrets-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (url, srv) = server("401 Unauthorized", 1);
    let llm = dir.join("llm.toml");
    std::fs::write(&llm, format!("base_url = \"{url}\"\nmodel = \"ft:gpt-4o:test\"\napi_key_env = \"LANGGRASP_TEST_KEY\"\nmax_retries = 0\n")).unwrap();
    let cases = dir.join("cases.jsonl");
    std::fs::write(
        &cases,
        r#"{"id": "t-1", "level": "simple", "scene": {"kind": "table", "objects": ["pen", "mug"]}, "dialogue": ["Pick up the pen."], "expected": {"order": "strict", "steps": [{"action": "grasp", "object": ["pen"]}]}}"#,
    )
    .unwrap();
    let json = dir.join("out.json");
    let out = Command::new(env!("CARGO_BIN_EXE_langgrasp"))
        .env("LANGGRASP_TEST_KEY", KEY)
        .args(["eval", "intent", "--cases"])
        .arg(&cases)
        .arg("--llm")
        .arg(&llm)
        .arg("--json")
        .arg(&json)
        .output()
        .unwrap();
    let seen = srv.join().unwrap();
    // The key did go to the endpoint, in the header, so the test is real...
    assert!(
        seen.iter().any(|r| r.contains(KEY)),
        "the request carried no key"
    );
    // ...and came back in the error body, yet no output repeats it.
    let mut outputs = vec![
        String::from_utf8_lossy(&out.stdout).to_string(),
        String::from_utf8_lossy(&out.stderr).to_string(),
    ];
    if let Ok(t) = std::fs::read_to_string(&json) {
        outputs.push(t);
    }
    assert!(
        outputs
            .iter()
            .any(|o| o.contains("401") || o.to_lowercase().contains("unauthor")),
        "{outputs:?}"
    );
    for o in &outputs {
        assert!(!o.contains(KEY), "the key leaked into an output: {o}");
        assert!(
            !o.contains(&KEY[3..20]),
            "part of the key leaked into an output: {o}"
        );
    }
}
