//! The crate's error type.

/// Errors of `langgrasp-llm`.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LlmError {
    /// Placeholder while the chat parser is written.
    #[error("{0}")]
    Other(String),
}
