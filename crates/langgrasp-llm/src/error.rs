//! The crate's error type.
//!
//! No variant ever holds an API key: messages taken from a server's reply
//! are cut to [`MAX_SERVER_MESSAGE_CHARS`] and have the key replaced by
//! `[REDACTED]` before they are stored (see `chat`), and the key itself
//! lives only in the chat parser's private, redacted-`Debug` holder.

use langgrasp_core::PlanErrors;

/// Longest server-supplied message kept in an error, in characters.
pub const MAX_SERVER_MESSAGE_CHARS: usize = 300;

/// Errors of `langgrasp-llm`.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LlmError {
    /// Any other failure, described in words.
    #[error("{0}")]
    Other(String),
    /// The configuration names an API key source that yields no key.
    #[error("no API key: {source_desc}")]
    MissingApiKey {
        /// Where the key was looked for ("environment variable `OPENAI_API_KEY` is not set").
        source_desc: String,
    },
    /// A configuration value that cannot work.
    #[error("invalid chat config `{field}`: {reason}")]
    InvalidConfig {
        /// The config field.
        field: String,
        /// Why.
        reason: String,
    },
    /// HTTP 401 or 403: the key is missing, wrong, or lacks access. Not retried.
    #[error(
        "HTTP {status} from {url}: unauthorized (check the API key and its access to the model): {message}"
    )]
    Unauthorized {
        /// 401 or 403.
        status: u16,
        /// The endpoint.
        url: String,
        /// The server's message (redacted, shortened).
        message: String,
    },
    /// HTTP 404: wrong base URL or unknown model. Not retried.
    #[error("HTTP 404 from {url}: not found (check base_url and the model '{model}'): {message}")]
    NotFound {
        /// The endpoint.
        url: String,
        /// The model asked for.
        model: String,
        /// The server's message (redacted, shortened).
        message: String,
    },
    /// HTTP 429 on every attempt.
    #[error("HTTP 429 from {url}: rate limited on all {attempts} attempts: {message}")]
    RateLimited {
        /// The endpoint.
        url: String,
        /// Requests made.
        attempts: u32,
        /// The server's last message (redacted, shortened).
        message: String,
    },
    /// Any other HTTP error status (400, or 5xx on every attempt).
    #[error("HTTP {status} from {url} (after {attempts} attempt(s)): {message}")]
    Http {
        /// The status code.
        status: u16,
        /// The endpoint.
        url: String,
        /// Requests made.
        attempts: u32,
        /// The server's message (redacted, shortened).
        message: String,
    },
    /// No complete answer within the timeout, on every attempt.
    #[error("timed out talking to {url} ({attempts} attempt(s), {timeout_s} s each)")]
    Timeout {
        /// The endpoint.
        url: String,
        /// Requests made.
        attempts: u32,
        /// The per-request timeout, seconds.
        timeout_s: f64,
    },
    /// The server could not be reached (refused, reset, unknown host), on every attempt.
    #[error("cannot connect to {url} ({attempts} attempt(s)): {reason}")]
    Connect {
        /// The endpoint.
        url: String,
        /// Requests made.
        attempts: u32,
        /// The transport's message.
        reason: String,
    },
    /// Another transport failure (TLS, bad URL, protocol). Not retried.
    #[error("request to {url} failed: {reason}")]
    Transport {
        /// The endpoint.
        url: String,
        /// The transport's message.
        reason: String,
    },
    /// A 2xx response that is not a chat-completions answer (no choices,
    /// no message content, not JSON).
    #[error("malformed chat-completions response: {reason}")]
    MalformedResponse {
        /// What is missing or wrong.
        reason: String,
    },
    /// The model's answer was not a reply envelope (not JSON, truncated,
    /// unknown fields or actions), still after the repair rounds.
    #[error("the model's reply was malformed after {rounds} repair round(s): {reason}")]
    MalformedReply {
        /// Repair rounds tried.
        rounds: u32,
        /// The last problem (with the field path).
        reason: String,
    },
    /// The model's plan broke the rules of `spec/plan.md` for this scene,
    /// still after the repair rounds.
    #[error("the model's plan is invalid after {rounds} repair round(s): {errors}")]
    InvalidPlan {
        /// Repair rounds tried.
        rounds: u32,
        /// The validator's findings on the last plan.
        errors: PlanErrors,
    },
    /// A dialogue the parser cannot answer (empty, or its last turn is not the user's).
    #[error("invalid dialogue: {reason}")]
    InvalidDialogue {
        /// Why.
        reason: String,
    },
    /// The scene image could not be encoded as PNG.
    #[error("cannot encode the scene image: {reason}")]
    Image {
        /// The encoder's message.
        reason: String,
    },
}

impl LlmError {
    /// Whether a later identical request might succeed (rate limits,
    /// server errors, timeouts, connection failures).
    pub fn is_transient(&self) -> bool {
        matches!(
            self,
            LlmError::RateLimited { .. } | LlmError::Timeout { .. } | LlmError::Connect { .. }
        ) || matches!(self, LlmError::Http { status, .. } if *status >= 500)
    }
}

impl From<LlmError> for langgrasp_core::Error {
    fn from(e: LlmError) -> Self {
        langgrasp_core::Error::backend("langgrasp-llm", e)
    }
}
