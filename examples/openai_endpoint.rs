//! Configuring an OpenAI-compatible LLM endpoint as the intent parser.
//!
//! The same config works for OpenAI (`https://api.openai.com/v1`, a
//! fine-tuned `ft:` model id), vLLM (`http://host:8000/v1`), Ollama
//! (`http://localhost:11434/v1`) and the llama.cpp server. The API key is
//! read from the environment variable the config names, never from the
//! config itself.
//!
//! `OPENAI_API_KEY=... cargo run --release --example openai_endpoint -- https://api.openai.com/v1 gpt-4o`
//! (without arguments it only prints the config it would use).

use langgrasp::core::{Dialogue, IntentParser, ParserReply, SceneContext, SceneKind};
use langgrasp::llm::chat::{ChatConfig, ChatIntentParser};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let config = ChatConfig {
        base_url: args
            .next()
            .unwrap_or_else(|| "http://localhost:11434/v1".into()),
        model: args.next().unwrap_or_else(|| "llama3.1".into()),
        api_key_env: Some("OPENAI_API_KEY".into()),
        ..ChatConfig::default()
    };
    println!(
        "config (TOML, for `langgrasp --llm FILE`):\n{}",
        toml::to_string_pretty(&config)?
    );
    if std::env::args().len() < 2 {
        return Ok(());
    }
    let parser = ChatIntentParser::new(config)?;
    let scene = SceneContext::from_objects(
        ["hammer", "mug", "banana", "pen", "scissors", "apple"],
        Some(SceneKind::Table),
    );
    let dialogue = Dialogue::from_user("I need to drive a nail.");
    match parser.parse(&scene, &dialogue)? {
        ParserReply::Plan(p) => println!("plan:\n{}", p.to_json_pretty()),
        ParserReply::Question(q) => println!("question: {q}"),
        other => println!("{other:?}"),
    }
    Ok(())
}
