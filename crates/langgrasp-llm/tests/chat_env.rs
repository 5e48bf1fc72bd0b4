//! The API key from an environment variable (its own test binary: the one
//! test here is the only code of this process that touches the environment).

mod chat_support;

use chat_support::{ok, serve};
use langgrasp_core::{Dialogue, IntentParser, SceneContext, SceneKind};
use langgrasp_llm::LlmError;
use langgrasp_llm::chat::{ChatConfig, ChatIntentParser};

#[test]
fn the_key_comes_from_the_named_variable_and_only_goes_into_the_header() {
    const VAR: &str = "LANGGRASP_CHAT_ENV_TEST_KEY";
    const KEY: &str = "sk-env-7c1d0e9a2b";
    // SAFETY: this binary has one test and no other thread reads or
    // writes the environment while it runs.
    unsafe { std::env::set_var(VAR, format!("  {KEY}\n")) };
    let plan = r#"{"reply":"plan","text":null,"plan":{"version":1,"task":"Pick up the pen.","steps":[{"step":1,"action":"grasp","target":{"object":"pen","part":null,"attributes":null},"destination":null}]}}"#;
    let server = serve(vec![ok(plan)]);
    let mut c = ChatConfig::openai_compatible(server.base_url(), "gpt-4o");
    c.api_key_env = Some(VAR.into());
    let p = ChatIntentParser::new(c.clone()).unwrap();
    assert!(!format!("{p:?}").contains(KEY));
    let scene = SceneContext::from_objects(["pen", "mug"], Some(SceneKind::Table));
    let reply = p
        .parse(&scene, &Dialogue::from_user("Pick up the pen."))
        .unwrap();
    assert_eq!(reply.plan().unwrap().steps[0].target.object, "pen");
    let reqs = server.finish();
    assert_eq!(
        reqs[0].header("authorization"),
        Some("Bearer sk-env-7c1d0e9a2b")
    );
    assert!(
        !reqs[0].body.contains(KEY),
        "the key is never in the request body"
    );

    // SAFETY: as above.
    unsafe { std::env::set_var(VAR, "") };
    let e = ChatIntentParser::new(c.clone()).unwrap_err();
    assert!(matches!(e, LlmError::MissingApiKey { .. }), "{e:?}");
    assert!(e.to_string().contains("LANGGRASP_CHAT_ENV_TEST_KEY"));
    // SAFETY: as above.
    unsafe { std::env::remove_var(VAR) };
    let e = ChatIntentParser::new(c).unwrap_err();
    assert_eq!(
        e.to_string(),
        "no API key: environment variable `LANGGRASP_CHAT_ENV_TEST_KEY` is not set"
    );
}
