//! [`ChatIntentParser`]: an [`IntentParser`] over the OpenAI
//! chat-completions protocol (`POST {base_url}/chat/completions`), which
//! OpenAI, OpenAI-compatible gateways, vLLM, Ollama and the llama.cpp
//! server all speak.
//!
//! # What is sent
//!
//! One request per answer (plus repair rounds), with the whole dialogue:
//! 1. a `system` message: [`prompt::system_prompt`] for the scene (task,
//!    the four actions, the plan format, part conventions, the scene's
//!    objects and their catalogue parts, when to ask, no motions ever);
//! 2. the first user turn as content parts: the scene's object list
//!    ([`prompt::scene_objects_text`]), the user's words, and, when the
//!    scene has an image, the image as a `data:image/png;base64,...` URL
//!    (first turn only, as in the paper);
//! 3. every later turn as plain text; the parser's own earlier answers are
//!    sent as assistant messages in the reply-envelope form.
//!
//! The reply must be the envelope of [`crate::prompt`]:
//! `{"reply": "plan" | "question" | "decline", "plan": PLAN | null, "text": STRING | null}`.
//! With [`StructuredOutput::JsonSchema`] the request carries
//! `response_format = {"type": "json_schema", "json_schema": {"strict": true, ...}}`
//! with the envelope's schema (generated from the Rust plan types by
//! schemars); with [`StructuredOutput::Auto`] (the default) a `400` whose
//! message mentions `response_format`, `json_schema` or `schema` makes the
//! parser fall back to `{"type": "json_object"}` and then to no
//! `response_format` at all, and remember that for later calls.
//!
//! # What comes back
//!
//! The reply text is parsed ([`prompt::parse_reply`]) and a plan is
//! validated against the scene ([`Plan::validate`]). A reply that fails
//! either is sent back to the model with the reason (for example
//! "`steps[2].target.part`: 'blade' is not a part of 'mug' (its parts:
//! handle, body)") up to [`ChatConfig::max_repair_rounds`] times; then the
//! call fails with [`LlmError::MalformedReply`] or [`LlmError::InvalidPlan`].
//! Nothing but a validated plan, a question or a decline ever leaves
//! [`ChatIntentParser::parse`]: a reply asking for motions, poses or other
//! fields is a malformed reply, whatever the user's text said.
//!
//! # Failures
//!
//! 429, 5xx, 408, timeouts and connection failures are retried up to
//! [`ChatConfig::max_retries`] times with exponential backoff
//! (`retry_backoff_s · 2^i`, capped at `max_backoff_s`; a `Retry-After` of a
//! few seconds is honoured within the same cap). 401/403
//! ([`LlmError::Unauthorized`]), 404 ([`LlmError::NotFound`]) and other 4xx
//! ([`LlmError::Http`]) fail at once.
//!
//! # Secrets
//!
//! The API key is read only from the environment variable named by
//! [`ChatConfig::api_key_env`] or from the file named by
//! [`ChatConfig::api_key_file`] (never from the config itself: a config
//! with an `api_key` field is rejected). It is held in a private wrapper
//! whose `Debug` prints `<redacted>`, it is sent only in the
//! `Authorization: Bearer` header, and every server message that goes
//! into an error or a log line has the key replaced by `[REDACTED]`.
//!
//! # Examples
//!
//! ```no_run
//! use langgrasp_core::{Dialogue, IntentParser, SceneContext, SceneKind};
//! use langgrasp_llm::chat::{ChatConfig, ChatIntentParser};
//!
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! // Ollama on this machine (no key): `ollama pull qwen2.5vl:7b` first.
//! let ollama = ChatIntentParser::new(ChatConfig::ollama("qwen2.5vl:7b"))?;
//!
//! // A vLLM server (`vllm serve Qwen/Qwen2.5-VL-7B-Instruct`), key in $VLLM_API_KEY.
//! let mut vllm = ChatConfig::openai_compatible("http://gpu-box:8000/v1", "Qwen/Qwen2.5-VL-7B-Instruct");
//! vllm.api_key_env = Some("VLLM_API_KEY".into());
//! let vllm = ChatIntentParser::new(vllm)?;
//!
//! // OpenAI, a fine-tuned GPT-4o, key in $OPENAI_API_KEY.
//! let openai = ChatIntentParser::new(ChatConfig::openai("ft:gpt-4o-2024-08-06:acme:langgrasp:abc123"))?;
//!
//! // Or from a TOML/JSON config file: {"base_url": "...", "model": "...", "api_key_file": "/run/secrets/llm"}
//! let cfg: ChatConfig = serde_json::from_str(r#"{"base_url": "http://127.0.0.1:8080/v1", "model": "llama"}"#)?;
//! let llama_cpp = ChatIntentParser::new(cfg)?;
//!
//! let scene = SceneContext::from_objects(["mug", "hammer", "pen"], Some(SceneKind::Table));
//! let mut dialogue = Dialogue::from_user("I am a bit thirsty.");
//! let reply = openai.parse(&scene, &dialogue)?;
//! dialogue.push_reply(&reply);
//! if let Some(plan) = reply.plan() {
//!     println!("{}", plan.to_json_pretty()); // validated against the scene
//! }
//! # let _ = (ollama, vllm, llama_cpp);
//! # Ok(())
//! # }
//! ```

use crate::error::{LlmError, MAX_SERVER_MESSAGE_CHARS};
use crate::prompt;
use base64::Engine as _;
use langgrasp_core::dialogue::{Dialogue, ParserReply, Role, SceneContext};
use langgrasp_core::{IntentParser, Plan};
use serde::{Deserialize, Serialize};
use serde_json::{Value, json};
use std::fmt;
use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicU8, Ordering};
use std::time::Duration;

/// Largest response body read from the server, bytes.
pub const MAX_RESPONSE_BYTES: u64 = 4 << 20;

/// Longest model reply echoed back to the model in a repair round, characters.
const MAX_ECHO_CHARS: usize = 4000;

/// How the request asks for JSON.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StructuredOutput {
    /// `json_schema` first; on a 400 about `response_format`, `json_object`,
    /// then none (remembered for later calls).
    #[default]
    Auto,
    /// Always `{"type": "json_schema", "json_schema": {"strict": true, ...}}`.
    JsonSchema,
    /// Always `{"type": "json_object"}` (JSON mode).
    JsonObject,
    /// No `response_format`: the system prompt alone asks for JSON.
    None,
}

/// Configuration of a [`ChatIntentParser`] (serde: JSON or TOML; unknown
/// fields, an inline `api_key` among them, are rejected).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ChatConfig {
    /// The API root, e.g. `https://api.openai.com/v1`,
    /// `http://localhost:11434/v1` (Ollama), `http://host:8000/v1` (vLLM).
    /// The request goes to `{base_url}/chat/completions`.
    pub base_url: String,
    /// The model id, fine-tuned `ft:...` ids included.
    pub model: String,
    /// Sampling temperature; `None` leaves it to the server.
    pub temperature: Option<f32>,
    /// Most tokens in an answer (`max_tokens`); `None` leaves it to the server.
    pub max_tokens: Option<u32>,
    /// Seconds to establish a connection.
    pub connect_timeout_s: f64,
    /// Seconds for one whole request (connect, send, wait, read).
    pub request_timeout_s: f64,
    /// Name of the environment variable that holds the API key.
    pub api_key_env: Option<String>,
    /// File whose content (trimmed) is the API key.
    pub api_key_file: Option<PathBuf>,
    /// Retries after the first attempt on 429, 5xx, 408, timeouts and
    /// connection failures.
    pub max_retries: u32,
    /// First backoff, seconds (doubles each retry).
    pub retry_backoff_s: f64,
    /// Longest backoff, seconds.
    pub max_backoff_s: f64,
    /// How the request asks for JSON.
    pub structured_output: StructuredOutput,
    /// How many times an invalid reply is sent back with the reason.
    pub max_repair_rounds: u32,
    /// Whether the scene image is sent on the first user turn.
    pub send_image: bool,
}

impl Default for ChatConfig {
    fn default() -> Self {
        ChatConfig {
            base_url: "https://api.openai.com/v1".into(),
            model: "gpt-4o".into(),
            temperature: Some(0.0),
            max_tokens: Some(1024),
            connect_timeout_s: 10.0,
            request_timeout_s: 60.0,
            api_key_env: None,
            api_key_file: None,
            max_retries: 3,
            retry_backoff_s: 1.0,
            max_backoff_s: 16.0,
            structured_output: StructuredOutput::Auto,
            max_repair_rounds: 2,
            send_image: true,
        }
    }
}

impl ChatConfig {
    /// OpenAI (`https://api.openai.com/v1`), key in `$OPENAI_API_KEY`.
    pub fn openai(model: impl Into<String>) -> Self {
        ChatConfig {
            model: model.into(),
            api_key_env: Some("OPENAI_API_KEY".into()),
            ..Self::default()
        }
    }
    /// Ollama on this machine (`http://localhost:11434/v1`), no key.
    pub fn ollama(model: impl Into<String>) -> Self {
        Self::openai_compatible("http://localhost:11434/v1", model)
    }
    /// Any OpenAI-compatible server, no key (set `api_key_env` or
    /// `api_key_file` for one).
    pub fn openai_compatible(base_url: impl Into<String>, model: impl Into<String>) -> Self {
        ChatConfig {
            base_url: base_url.into(),
            model: model.into(),
            ..Self::default()
        }
    }
    /// The chat-completions URL.
    pub fn endpoint(&self) -> String {
        format!("{}/chat/completions", self.base_url.trim_end_matches('/'))
    }

    fn check(&self) -> Result<(), LlmError> {
        let bad = |field: &str, reason: &str| {
            Err(LlmError::InvalidConfig {
                field: field.into(),
                reason: reason.into(),
            })
        };
        if !(self.base_url.starts_with("http://") || self.base_url.starts_with("https://")) {
            return bad("base_url", "must start with http:// or https://");
        }
        if self.model.trim().is_empty() {
            return bad("model", "must name a model");
        }
        for (name, v) in [
            ("connect_timeout_s", self.connect_timeout_s),
            ("request_timeout_s", self.request_timeout_s),
        ] {
            if !(v.is_finite() && v > 0.0 && v <= 3600.0) {
                return bad(name, "must be in (0, 3600] seconds");
            }
        }
        for (name, v) in [
            ("retry_backoff_s", self.retry_backoff_s),
            ("max_backoff_s", self.max_backoff_s),
        ] {
            if !(v.is_finite() && (0.0..=600.0).contains(&v)) {
                return bad(name, "must be in [0, 600] seconds");
            }
        }
        if self.max_retries > 20 {
            return bad("max_retries", "at most 20");
        }
        if self.max_repair_rounds > 10 {
            return bad("max_repair_rounds", "at most 10");
        }
        if let Some(t) = self.temperature
            && !(t.is_finite() && (0.0..=2.0).contains(&t))
        {
            return bad("temperature", "must be in [0, 2]");
        }
        if self.api_key_env.is_some() && self.api_key_file.is_some() {
            return bad(
                "api_key_env",
                "set either api_key_env or api_key_file, not both",
            );
        }
        if let Some(env) = &self.api_key_env
            && (env.is_empty() || env.contains('=') || env.contains('\0'))
        {
            return bad("api_key_env", "must be the name of an environment variable");
        }
        Ok(())
    }
}

/// An API key. `Debug` prints `<redacted>`; there is no `Display`.
#[derive(Clone)]
struct ApiKey(String);

impl fmt::Debug for ApiKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("ApiKey(<redacted>)")
    }
}

impl ApiKey {
    /// Reads the key from where the config says; `None` when it names no source.
    fn load(cfg: &ChatConfig) -> Result<Option<ApiKey>, LlmError> {
        let key = if let Some(var) = &cfg.api_key_env {
            match std::env::var(var) {
                Ok(k) => k,
                Err(std::env::VarError::NotPresent) => {
                    return Err(LlmError::MissingApiKey {
                        source_desc: format!("environment variable `{var}` is not set"),
                    });
                }
                Err(std::env::VarError::NotUnicode(_)) => {
                    return Err(LlmError::MissingApiKey {
                        source_desc: format!("environment variable `{var}` is not valid UTF-8"),
                    });
                }
            }
        } else if let Some(path) = &cfg.api_key_file {
            match std::fs::read_to_string(path) {
                Ok(k) => k,
                // The io error's text never holds the file's content.
                Err(e) => {
                    return Err(LlmError::MissingApiKey {
                        source_desc: format!("cannot read key file {}: {e}", path.display()),
                    });
                }
            }
        } else {
            return Ok(None);
        };
        let key = key.trim().to_string();
        let where_ = || match (&cfg.api_key_env, &cfg.api_key_file) {
            (Some(v), _) => format!("environment variable `{v}`"),
            (_, Some(p)) => format!("key file {}", p.display()),
            _ => String::new(),
        };
        if key.is_empty() {
            return Err(LlmError::MissingApiKey {
                source_desc: format!("{} is empty", where_()),
            });
        }
        if key.chars().any(|c| c.is_control() || c == ' ') {
            return Err(LlmError::MissingApiKey {
                source_desc: format!(
                    "{} holds whitespace or control characters inside the key",
                    where_()
                ),
            });
        }
        Ok(Some(ApiKey(key)))
    }
}

/// A sink for the parser's log lines (requests, statuses, retries, repair
/// rounds). Lines never contain the API key.
pub type LogSink = Arc<dyn Fn(&str) + Send + Sync>;

const MODE_SCHEMA: u8 = 0;
const MODE_OBJECT: u8 = 1;
const MODE_NONE: u8 = 2;

/// An [`IntentParser`] over an OpenAI-compatible chat-completions endpoint
/// (module docs).
pub struct ChatIntentParser {
    config: ChatConfig,
    name: String,
    url: String,
    api_key: Option<ApiKey>,
    agent: ureq::Agent,
    /// The `response_format` mode `Auto` has settled on (MODE_*).
    mode: AtomicU8,
    log: Option<LogSink>,
}

impl fmt::Debug for ChatIntentParser {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("ChatIntentParser")
            .field("config", &self.config)
            .field("url", &self.url)
            .field("api_key", &self.api_key)
            .field("mode", &self.mode.load(Ordering::Relaxed))
            .finish_non_exhaustive()
    }
}

/// What one HTTP exchange gave.
enum Exchange {
    /// The assistant message's text (or a model refusal).
    Reply(ModelAnswer),
    /// A 400 about `response_format`: try the next mode.
    FormatRejected(String),
}

enum ModelAnswer {
    Text { text: String, truncated: bool },
    Refusal(String),
}

impl ChatIntentParser {
    /// A parser for the config; reads the API key now (from the named
    /// environment variable or file).
    pub fn new(config: ChatConfig) -> Result<Self, LlmError> {
        config.check()?;
        let api_key = ApiKey::load(&config)?;
        let url = config.endpoint();
        let loopback = is_loopback(&config.base_url);
        let mut builder = ureq::Agent::config_builder()
            .http_status_as_error(false)
            .timeout_connect(Some(Duration::from_secs_f64(config.connect_timeout_s)))
            .timeout_global(Some(Duration::from_secs_f64(config.request_timeout_s)))
            .max_redirects(0)
            .user_agent(concat!("langgrasp-llm/", env!("CARGO_PKG_VERSION")));
        if loopback {
            builder = builder.proxy(None);
        }
        let agent: ureq::Agent = builder.build().into();
        let mode = match config.structured_output {
            StructuredOutput::Auto | StructuredOutput::JsonSchema => MODE_SCHEMA,
            StructuredOutput::JsonObject => MODE_OBJECT,
            StructuredOutput::None => MODE_NONE,
        };
        Ok(ChatIntentParser {
            name: format!("chat:{}", config.model),
            url,
            api_key,
            agent,
            mode: AtomicU8::new(mode),
            log: None,
            config,
        })
    }

    /// Sends log lines to `sink` (one line per request, status, retry and
    /// repair round; never the key, never the image).
    pub fn with_log(mut self, sink: impl Fn(&str) + Send + Sync + 'static) -> Self {
        self.log = Some(Arc::new(sink));
        self
    }

    /// The configuration.
    pub fn config(&self) -> &ChatConfig {
        &self.config
    }

    /// Whether an API key was loaded.
    pub fn has_api_key(&self) -> bool {
        self.api_key.is_some()
    }

    /// The chat-completions messages for a scene and dialogue (system
    /// prompt, first user turn with object list and image, the rest).
    pub fn build_messages(
        &self,
        scene: &SceneContext,
        dialogue: &Dialogue,
    ) -> Result<Vec<Value>, LlmError> {
        let mut messages = vec![json!({"role": "system", "content": prompt::system_prompt(scene)})];
        let image_url = match (&scene.image, self.config.send_image) {
            (Some(img), true) => Some(png_data_url(img)?),
            _ => None,
        };
        let mut first_user = true;
        for turn in &dialogue.turns {
            match turn.role {
                Role::User if first_user => {
                    first_user = false;
                    let mut parts = vec![
                        json!({"type": "text", "text": prompt::scene_objects_text(scene)}),
                        json!({"type": "text", "text": turn.text}),
                    ];
                    if let Some(url) = &image_url {
                        parts.push(json!({"type": "image_url", "image_url": {"url": url}}));
                    }
                    messages.push(json!({"role": "user", "content": parts}));
                }
                Role::User => messages.push(json!({"role": "user", "content": turn.text})),
                Role::Assistant => messages.push(json!({
                    "role": "assistant",
                    "content": prompt::assistant_turn_to_json(&turn.text),
                })),
            }
        }
        Ok(messages)
    }

    fn log(&self, line: &str) {
        if let Some(sink) = &self.log {
            sink(&self.redact(line));
        }
    }

    /// Replaces the key (if any) in server-supplied text and shortens it.
    fn redact(&self, text: &str) -> String {
        match &self.api_key {
            Some(k) if text.contains(k.0.as_str()) => text.replace(k.0.as_str(), "[REDACTED]"),
            _ => text.to_string(),
        }
    }

    fn server_message(&self, body: &str) -> String {
        let msg = serde_json::from_str::<Value>(body)
            .ok()
            .and_then(|v| {
                v.pointer("/error/message")
                    .or_else(|| v.get("error"))
                    .or_else(|| v.get("message"))
                    .or_else(|| v.get("detail"))
                    .map(|m| match m {
                        Value::String(s) => s.clone(),
                        other => other.to_string(),
                    })
            })
            .unwrap_or_else(|| body.to_string());
        let msg = self.redact(&msg);
        let mut out: String = msg
            .chars()
            .map(|c| if c.is_control() { ' ' } else { c })
            .take(MAX_SERVER_MESSAGE_CHARS)
            .collect();
        if msg.chars().count() > MAX_SERVER_MESSAGE_CHARS {
            out.push('…');
        }
        out.trim().to_string()
    }

    fn backoff(&self, attempt: u32, retry_after: Option<f64>) -> Duration {
        let exp = self.config.retry_backoff_s * 2f64.powi(attempt.min(30) as i32);
        let s = retry_after
            .unwrap_or(exp)
            .max(exp.min(self.config.max_backoff_s))
            .min(self.config.max_backoff_s);
        Duration::from_secs_f64(s.max(0.0))
    }

    /// One request with retries.
    fn exchange(&self, messages: &[Value], mode: u8) -> Result<Exchange, LlmError> {
        let mut body = json!({"model": self.config.model, "messages": messages});
        if let Some(t) = self.config.temperature {
            body["temperature"] = json!(t);
        }
        if let Some(m) = self.config.max_tokens {
            body["max_tokens"] = json!(m);
        }
        match mode {
            MODE_SCHEMA => body["response_format"] = prompt::response_format_json_schema(),
            MODE_OBJECT => body["response_format"] = json!({"type": "json_object"}),
            _ => {}
        }
        let body = body.to_string();
        let attempts_max = self.config.max_retries + 1;
        let url = &self.url;
        let mut attempt = 0u32;
        loop {
            attempt += 1;
            self.log(&format!(
                "POST {url} model={} response_format={} attempt {attempt}/{attempts_max}",
                self.config.model,
                ["json_schema", "json_object", "none"][mode.min(2) as usize]
            ));
            let mut req = self
                .agent
                .post(url.as_str())
                .header("Content-Type", "application/json")
                .header("Accept", "application/json");
            if let Some(k) = &self.api_key {
                req = req.header("Authorization", format!("Bearer {}", k.0));
            }
            let last = attempt >= attempts_max;
            let outcome = req.send(body.as_str());
            let mut resp = match outcome {
                Ok(r) => r,
                Err(e) => {
                    let err = self.transport_error(e, attempt);
                    if err.is_transient() && !last {
                        let wait = self.backoff(attempt - 1, None);
                        self.log(&format!("{err}; retrying in {:.2} s", wait.as_secs_f64()));
                        std::thread::sleep(wait);
                        continue;
                    }
                    self.log(&format!("{err}"));
                    return Err(err);
                }
            };
            let status = resp.status().as_u16();
            let retry_after = resp
                .headers()
                .get("retry-after")
                .and_then(|v| v.to_str().ok())
                .and_then(|s| s.trim().parse::<f64>().ok())
                .filter(|s| s.is_finite() && *s >= 0.0);
            let text = resp
                .body_mut()
                .with_config()
                .limit(MAX_RESPONSE_BYTES)
                .read_to_string();
            let text = match text {
                Ok(t) => t,
                Err(e) => {
                    let err = self.transport_error(e, attempt);
                    if err.is_transient() && !last {
                        let wait = self.backoff(attempt - 1, None);
                        self.log(&format!("{err}; retrying in {:.2} s", wait.as_secs_f64()));
                        std::thread::sleep(wait);
                        continue;
                    }
                    return Err(err);
                }
            };
            self.log(&format!("HTTP {status} ({} bytes)", text.len()));
            if (200..300).contains(&status) {
                return self.read_completion(&text).map(Exchange::Reply);
            }
            let message = self.server_message(&text);
            let retryable = status == 429 || status == 408 || status >= 500;
            if retryable && !last {
                let wait = self.backoff(attempt - 1, retry_after);
                self.log(&format!(
                    "HTTP {status}: {message}; retrying in {:.2} s",
                    wait.as_secs_f64()
                ));
                std::thread::sleep(wait);
                continue;
            }
            let url = url.clone();
            return Err(match status {
                401 | 403 => LlmError::Unauthorized {
                    status,
                    url,
                    message,
                },
                404 => LlmError::NotFound {
                    url,
                    model: self.config.model.clone(),
                    message,
                },
                429 => LlmError::RateLimited {
                    url,
                    attempts: attempt,
                    message,
                },
                400 if self.config.structured_output == StructuredOutput::Auto
                    && mode != MODE_NONE
                    && mentions_response_format(&message) =>
                {
                    return Ok(Exchange::FormatRejected(message));
                }
                _ => LlmError::Http {
                    status,
                    url,
                    attempts: attempt,
                    message,
                },
            });
        }
    }

    fn transport_error(&self, e: ureq::Error, attempts: u32) -> LlmError {
        let url = self.url.clone();
        let io_kind = match &e {
            ureq::Error::Io(io) => Some(io.kind()),
            _ => None,
        };
        use std::io::ErrorKind as K;
        match e {
            ureq::Error::Timeout(_) => LlmError::Timeout {
                url,
                attempts,
                timeout_s: self.config.request_timeout_s,
            },
            _ if matches!(io_kind, Some(K::TimedOut | K::WouldBlock)) => LlmError::Timeout {
                url,
                attempts,
                timeout_s: self.config.request_timeout_s,
            },
            ureq::Error::Io(io) => LlmError::Connect {
                url,
                attempts,
                reason: self.redact(&io.to_string()),
            },
            ureq::Error::ConnectionFailed | ureq::Error::HostNotFound => LlmError::Connect {
                url,
                attempts,
                reason: e.to_string(),
            },
            ureq::Error::Protocol(p) => LlmError::Connect {
                url,
                attempts,
                reason: format!("protocol error: {p}"),
            },
            ureq::Error::BadUri(u) => LlmError::InvalidConfig {
                field: "base_url".into(),
                reason: format!("not a valid URL: {u}"),
            },
            ureq::Error::BodyExceedsLimit(n) => LlmError::MalformedResponse {
                reason: format!("response larger than {n} bytes"),
            },
            other => LlmError::Transport {
                url,
                reason: self.redact(&other.to_string()),
            },
        }
    }

    /// Reads `choices[0].message` of a chat-completions response.
    fn read_completion(&self, body: &str) -> Result<ModelAnswer, LlmError> {
        let malformed = |reason: String| LlmError::MalformedResponse { reason };
        let v: Value = serde_json::from_str(body)
            .map_err(|e| malformed(format!("response body is not JSON ({e})")))?;
        let choice = v
            .get("choices")
            .and_then(|c| c.as_array())
            .and_then(|c| c.first())
            .ok_or_else(|| malformed("no `choices[0]` in the response".into()))?;
        let message = choice
            .get("message")
            .ok_or_else(|| malformed("no `choices[0].message`".into()))?;
        if let Some(Value::String(r)) = message.get("refusal")
            && !r.trim().is_empty()
        {
            return Ok(ModelAnswer::Refusal(r.trim().to_string()));
        }
        let text = match message.get("content") {
            Some(Value::String(s)) => s.clone(),
            Some(Value::Array(parts)) => parts
                .iter()
                .filter_map(|p| p.get("text").and_then(|t| t.as_str()))
                .collect::<Vec<_>>()
                .join(""),
            _ => return Err(malformed("`choices[0].message.content` is not text".into())),
        };
        let truncated = choice.get("finish_reason").and_then(|f| f.as_str()) == Some("length");
        Ok(ModelAnswer::Text { text, truncated })
    }

    /// Sends the messages, stepping down the `response_format` modes in
    /// `Auto` when the server rejects one.
    fn complete(&self, messages: &[Value]) -> Result<ModelAnswer, LlmError> {
        loop {
            let mode = self.mode.load(Ordering::Relaxed);
            match self.exchange(messages, mode)? {
                Exchange::Reply(a) => return Ok(a),
                Exchange::FormatRejected(msg) => {
                    let next = if mode == MODE_SCHEMA {
                        MODE_OBJECT
                    } else {
                        MODE_NONE
                    };
                    self.log(&format!(
                        "server rejected the response_format ({msg}); falling back to {}",
                        if next == MODE_OBJECT {
                            "json_object"
                        } else {
                            "no response_format"
                        }
                    ));
                    self.mode.store(next, Ordering::Relaxed);
                }
            }
        }
    }

    /// Asks the model, reads and validates its reply, and repairs up to
    /// `max_repair_rounds` times. This is [`IntentParser::parse`] with the
    /// crate's own error type.
    pub fn parse_reply(
        &self,
        scene: &SceneContext,
        dialogue: &Dialogue,
    ) -> Result<ParserReply, LlmError> {
        if dialogue.turns.last().map(|t| t.role) != Some(Role::User) {
            return Err(LlmError::InvalidDialogue {
                reason: "the last turn must be the user's".into(),
            });
        }
        let mut messages = self.build_messages(scene, dialogue)?;
        let mut round = 0u32;
        loop {
            let problem = match self.complete(&messages)? {
                ModelAnswer::Refusal(r) => return Ok(ParserReply::Decline(r)),
                ModelAnswer::Text { text, truncated } => {
                    let outcome = check_reply(&text, scene);
                    match outcome {
                        Ok(reply) => return Ok(reply),
                        Err(p) => {
                            let p = if truncated {
                                Problem::Format(format!(
                                    "the reply was cut off at the token limit ({p}); answer with a shorter plan"
                                ))
                            } else {
                                p
                            };
                            (text, p)
                        }
                    }
                }
            };
            let (text, problem) = problem;
            if round >= self.config.max_repair_rounds {
                return Err(match problem {
                    Problem::Format(reason) => LlmError::MalformedReply {
                        rounds: round,
                        reason,
                    },
                    Problem::Plan(errors) => LlmError::InvalidPlan {
                        rounds: round,
                        errors,
                    },
                });
            }
            round += 1;
            self.log(&format!("repair round {round}: {problem}"));
            let echoed: String = text.chars().take(MAX_ECHO_CHARS).collect();
            messages.push(json!({"role": "assistant", "content": echoed}));
            messages.push(json!({"role": "user", "content": format!(
                "Your reply was rejected: {problem}. Answer the previous user turn again with exactly one JSON object \
                 in the required format ({{\"reply\": \"plan\" | \"question\" | \"decline\", \"plan\": ..., \"text\": ...}}), \
                 naming only objects of the scene and their catalogue parts."
            )}));
        }
    }
}

/// Why a reply was not accepted.
enum Problem {
    Format(String),
    Plan(langgrasp_core::PlanErrors),
}

impl fmt::Display for Problem {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Problem::Format(s) => f.write_str(s),
            Problem::Plan(e) => write!(f, "invalid plan: {e}"),
        }
    }
}

/// Parses and validates one reply text.
fn check_reply(text: &str, scene: &SceneContext) -> Result<ParserReply, Problem> {
    let reply = prompt::parse_reply(text).map_err(|e| Problem::Format(e.to_string()))?;
    if let ParserReply::Plan(plan) = &reply {
        validate(plan, scene).map_err(Problem::Plan)?;
    }
    Ok(reply)
}

fn validate(plan: &Plan, scene: &SceneContext) -> Result<(), langgrasp_core::PlanErrors> {
    plan.validate(&scene.objects, scene.kind)
}

fn mentions_response_format(message: &str) -> bool {
    let m = message.to_ascii_lowercase();
    m.contains("response_format") || m.contains("json_schema") || m.contains("schema")
}

fn is_loopback(base_url: &str) -> bool {
    let rest = base_url
        .split_once("://")
        .map(|(_, r)| r)
        .unwrap_or(base_url);
    let host = rest.split(['/', '?']).next().unwrap_or("");
    let host = if let Some(h) = host.strip_prefix('[') {
        h.split(']').next().unwrap_or("")
    } else {
        host.rsplit_once(':').map(|(h, _)| h).unwrap_or(host)
    };
    host.eq_ignore_ascii_case("localhost")
        || host
            .parse::<std::net::IpAddr>()
            .is_ok_and(|ip| ip.is_loopback())
}

/// The image as a `data:image/png;base64,...` URL.
pub fn png_data_url(img: &langgrasp_core::RgbImage) -> Result<String, LlmError> {
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .map_err(|e| LlmError::Image {
            reason: e.to_string(),
        })?;
    Ok(format!(
        "data:image/png;base64,{}",
        base64::engine::general_purpose::STANDARD.encode(&png)
    ))
}

impl IntentParser for ChatIntentParser {
    fn name(&self) -> &str {
        &self.name
    }

    fn parse(
        &self,
        scene: &SceneContext,
        dialogue: &Dialogue,
    ) -> langgrasp_core::Result<ParserReply> {
        if dialogue.turns.last().map(|t| t.role) != Some(Role::User) {
            return Err(langgrasp_core::Error::invalid(
                "dialogue",
                "the last turn must be the user's",
            ));
        }
        self.parse_reply(scene, dialogue).map_err(Into::into)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn loopback_hosts() {
        assert!(is_loopback("http://127.0.0.1:8080/v1"));
        assert!(is_loopback("http://localhost:11434/v1"));
        assert!(is_loopback("http://[::1]:8000/v1"));
        assert!(!is_loopback("https://api.openai.com/v1"));
        assert!(!is_loopback("http://127.example.com/v1"));
        assert!(is_loopback("http://127.0.0.1"));
    }

    #[test]
    fn config_checks() {
        let mut c = ChatConfig::ollama("m");
        assert!(ChatIntentParser::new(c.clone()).is_ok());
        c.base_url = "ftp://x".into();
        assert!(matches!(
            ChatIntentParser::new(c.clone()),
            Err(LlmError::InvalidConfig { field, .. }) if field == "base_url"
        ));
        let mut c = ChatConfig::ollama("m");
        c.request_timeout_s = f64::NAN;
        assert!(ChatIntentParser::new(c).is_err());
        let e = serde_json::from_str::<ChatConfig>(r#"{"model":"m","api_key":"sk-inline"}"#)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("unknown field `api_key`") && !e.contains("sk-inline"),
            "{e}"
        );
        let c: ChatConfig =
            serde_json::from_str(r#"{"model":"ft:gpt-4o:x","structured_output":"json_object"}"#)
                .unwrap();
        assert_eq!(c.structured_output, StructuredOutput::JsonObject);
        assert_eq!(c.max_repair_rounds, 2);
    }

    #[test]
    fn backoff_doubles_and_is_capped() {
        let mut c = ChatConfig::ollama("m");
        c.retry_backoff_s = 0.5;
        c.max_backoff_s = 3.0;
        let p = ChatIntentParser::new(c).unwrap();
        assert_eq!(p.backoff(0, None), Duration::from_secs_f64(0.5));
        assert_eq!(p.backoff(1, None), Duration::from_secs_f64(1.0));
        assert_eq!(p.backoff(5, None), Duration::from_secs_f64(3.0));
        assert_eq!(p.backoff(0, Some(2.0)), Duration::from_secs_f64(2.0));
        assert_eq!(p.backoff(0, Some(100.0)), Duration::from_secs_f64(3.0));
    }
}
