//! # langgrasp-llm
//!
//! The paper's perception-and-inference module: [`chat::ChatIntentParser`]
//! over any OpenAI-compatible chat-completions endpoint,
//! [`commonsense::CommonsenseParser`] (the offline embedded default), the
//! fine-tuning dataset builder and the SU/SO/IG/CQ evaluation harness of
//! `spec/intent-benchmark.md`.

pub mod chat;
pub mod commonsense;
pub mod error;
pub mod finetune;
pub mod harness;
pub mod prompt;

pub use chat::{ChatConfig, ChatIntentParser, StructuredOutput};
pub use commonsense::CommonsenseParser;
pub use error::LlmError;
pub use finetune::{Dataset, DatasetBuilder, FinetuneConfig};
pub use harness::{BenchCase, Level, Report};
pub use prompt::{plan_json_schema, plan_json_schema_strict, system_prompt};
