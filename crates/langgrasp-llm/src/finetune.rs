//! The fine-tuning dataset builder (the paper's contribution 2): scenes and
//! dialogues in, an OpenAI chat fine-tuning JSONL out.
//!
//! Every example is one dialogue in the same form the chat parser
//! ([`crate::chat::ChatIntentParser`]) sends at inference time:
//! - a `system` message: [`crate::prompt::system_prompt`] for the scene;
//! - the first `user` message: the scene's object list
//!   ([`crate::prompt::scene_objects_text`]), the instruction and, when the
//!   scene has an image, the image as a base64 PNG data URL
//!   (`{"type": "image_url", "image_url": {"url": "data:image/png;base64,..."}}`);
//! - later `user` messages: plain text;
//! - `assistant` messages: the reply envelope of [`crate::prompt`]
//!   (`{"reply": "plan", "plan": {...}}`, a question or a decline).
//!
//! The answers come from a teacher: any [`IntentParser`] (for example the
//! offline [`crate::commonsense::CommonsenseParser`]) run over the user
//! turns, or recorded dialogues. Every assistant plan is validated against
//! its scene (`Plan::validate`); a dialogue with an invalid plan, a teacher
//! error or no plan at all is rejected and reported, never written.
//!
//! The train/validation split is stratified by level and seeded: within
//! each level the examples are ordered by a hash of `(seed, id)` and the
//! first `round(n · validation_fraction)` go to validation (at least one
//! when a level has two or more examples and the fraction is positive), so
//! the split of an example does not change when others are added.

use crate::harness::{BenchCase, Level};
use crate::prompt;
use langgrasp_core::dialogue::{Dialogue, ParserReply, Role, SceneContext};
use langgrasp_core::error::{Error, Result};
use langgrasp_core::intent::IntentParser;
use langgrasp_core::plan::Plan;
use serde::Serialize;
use serde_json::{Value, json};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

/// How the dataset is split and written.
#[derive(Debug, Clone, PartialEq)]
pub struct FinetuneConfig {
    /// Share of each level's examples that go to validation, in `[0, 1]`.
    pub validation_fraction: f64,
    /// Seed of the split.
    pub seed: u64,
    /// Whether to embed the scene image (when the scene has one).
    pub include_image: bool,
}

impl Default for FinetuneConfig {
    fn default() -> Self {
        FinetuneConfig {
            validation_fraction: 0.2,
            seed: 0,
            include_image: true,
        }
    }
}

/// One fine-tuning example: an id, its level and the chat messages.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ChatExample {
    /// The source id (not written to the JSONL).
    #[serde(skip)]
    pub id: String,
    /// The level, when known (not written).
    #[serde(skip)]
    pub level: Option<Level>,
    /// The OpenAI chat messages.
    pub messages: Vec<Value>,
}

impl ChatExample {
    /// The JSONL line: `{"messages": [...]}`.
    pub fn to_jsonl_line(&self) -> String {
        json!({"messages": self.messages}).to_string()
    }
    fn count(&self, role: &str) -> usize {
        self.messages.iter().filter(|m| m["role"] == role).count()
    }
}

/// A dialogue that was not written, and why.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Rejected {
    /// The source id.
    pub id: String,
    /// Why.
    pub reason: String,
}

/// Counts for one level (or `"unknown"`).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct LevelStats {
    /// Examples written.
    pub examples: usize,
    /// In the training file.
    pub train: usize,
    /// In the validation file.
    pub validation: usize,
    /// User turns.
    pub user_turns: usize,
    /// Assistant plans.
    pub plans: usize,
    /// Assistant questions.
    pub questions: usize,
    /// Assistant declines.
    pub declines: usize,
    /// Non-`detect` steps over all plans.
    pub plan_steps: usize,
    /// Examples with the scene image.
    pub with_image: usize,
}

/// Statistics of a built dataset.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct DatasetStats {
    /// Per level name (`simple`, `ordinary`, `complex`, `unknown`).
    pub levels: BTreeMap<String, LevelStats>,
    /// Dialogues that were not written.
    pub rejected: Vec<Rejected>,
}

impl DatasetStats {
    /// A plain-text table.
    pub fn table(&self) -> String {
        let mut s = String::from(
            "| level | examples | train | validation | user turns | plans | questions | declines | plan steps | with image |\n|---|---|---|---|---|---|---|---|---|---|\n",
        );
        for (l, x) in &self.levels {
            s.push_str(&format!(
                "| {l} | {} | {} | {} | {} | {} | {} | {} | {} | {} |\n",
                x.examples,
                x.train,
                x.validation,
                x.user_turns,
                x.plans,
                x.questions,
                x.declines,
                x.plan_steps,
                x.with_image
            ));
        }
        if !self.rejected.is_empty() {
            s.push_str(&format!("\nrejected: {}\n", self.rejected.len()));
            for r in &self.rejected {
                s.push_str(&format!("- {}: {}\n", r.id, r.reason));
            }
        }
        s
    }
}

/// A built dataset.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    /// Training examples.
    pub train: Vec<ChatExample>,
    /// Validation examples.
    pub validation: Vec<ChatExample>,
    /// Counts per level, and the rejected dialogues.
    pub stats: DatasetStats,
}

fn write_lines(path: &Path, examples: &[ChatExample]) -> Result<()> {
    let io = |source| Error::Io {
        path: path.display().to_string(),
        source,
    };
    let mut f = std::io::BufWriter::new(std::fs::File::create(path).map_err(io)?);
    for e in examples {
        writeln!(f, "{}", e.to_jsonl_line()).map_err(io)?;
    }
    f.flush().map_err(io)
}

impl Dataset {
    /// Writes the two JSONL files.
    pub fn write(
        &self,
        train_path: impl AsRef<Path>,
        validation_path: impl AsRef<Path>,
    ) -> Result<()> {
        write_lines(train_path.as_ref(), &self.train)?;
        write_lines(validation_path.as_ref(), &self.validation)
    }
}

/// Collects dialogues and builds the dataset.
#[derive(Debug, Clone, Default)]
pub struct DatasetBuilder {
    config: FinetuneConfig,
    examples: Vec<ChatExample>,
    rejected: Vec<Rejected>,
    images: Vec<bool>,
}

fn user_message(scene: &SceneContext, text: &str, first: bool, image: Option<&str>) -> Value {
    if !first {
        return json!({"role": "user", "content": text});
    }
    let mut parts = vec![
        json!({"type": "text", "text": prompt::scene_objects_text(scene)}),
        json!({"type": "text", "text": text}),
    ];
    if let Some(url) = image {
        parts.push(json!({"type": "image_url", "image_url": {"url": url}}));
    }
    json!({"role": "user", "content": parts})
}

impl DatasetBuilder {
    /// A builder with this configuration.
    pub fn new(config: FinetuneConfig) -> Self {
        DatasetBuilder {
            config,
            ..Self::default()
        }
    }

    /// Number of examples accepted so far.
    pub fn len(&self) -> usize {
        self.examples.len()
    }

    /// Whether no example was accepted yet.
    pub fn is_empty(&self) -> bool {
        self.examples.is_empty()
    }

    /// The dialogues rejected so far.
    pub fn rejected(&self) -> &[Rejected] {
        &self.rejected
    }

    fn reject(&mut self, id: &str, reason: String) -> bool {
        self.rejected.push(Rejected {
            id: id.to_string(),
            reason,
        });
        false
    }

    /// Builds an example from user turns and the replies to them. Returns
    /// whether it was accepted.
    fn push(
        &mut self,
        id: &str,
        level: Option<Level>,
        scene: &SceneContext,
        turns: &[(String, ParserReply)],
    ) -> bool {
        if turns.is_empty() {
            return self.reject(id, "no user turn".into());
        }
        if !turns
            .iter()
            .any(|(_, r)| matches!(r, ParserReply::Plan(_) | ParserReply::Decline(_)))
        {
            return self.reject(id, "the dialogue ends without a plan or a decline".into());
        }
        for (k, (_, r)) in turns.iter().enumerate() {
            if let ParserReply::Plan(p) = r
                && let Err(e) = p.validate(&scene.objects, scene.kind)
            {
                return self.reject(id, format!("assistant turn {}: invalid plan: {e}", k + 1));
            }
        }
        let image = match (&scene.image, self.config.include_image) {
            (Some(img), true) => match crate::chat::png_data_url(img) {
                Ok(u) => Some(u),
                Err(e) => return self.reject(id, format!("scene image: {e}")),
            },
            _ => None,
        };
        let mut messages = vec![json!({"role": "system", "content": prompt::system_prompt(scene)})];
        for (k, (u, r)) in turns.iter().enumerate() {
            messages.push(user_message(scene, u, k == 0, image.as_deref()));
            messages.push(json!({"role": "assistant", "content": prompt::reply_to_json(r)}));
        }
        self.examples.push(ChatExample {
            id: id.to_string(),
            level,
            messages,
        });
        self.images.push(image.is_some());
        true
    }

    /// Runs `teacher` over the user turns (each reply is appended to the
    /// dialogue before the next turn) and adds the result. A teacher error,
    /// an invalid plan or a dialogue without a plan rejects the example.
    /// Returns whether it was accepted.
    pub fn add_from_teacher<S: AsRef<str>>(
        &mut self,
        id: &str,
        level: Option<Level>,
        scene: &SceneContext,
        user_turns: &[S],
        teacher: &dyn IntentParser,
    ) -> bool {
        let mut d = Dialogue::new();
        let mut turns = Vec::new();
        for t in user_turns {
            d.push_user(t.as_ref());
            match teacher.parse(scene, &d) {
                Ok(r) => {
                    d.push_reply(&r);
                    turns.push((t.as_ref().to_string(), r));
                }
                Err(e) => {
                    return self.reject(id, format!("teacher '{}' failed: {e}", teacher.name()));
                }
            }
        }
        self.push(id, level, scene, &turns)
    }

    /// Adds every benchmark case, answered by `teacher`. Returns how many
    /// were accepted.
    pub fn add_cases(&mut self, cases: &[BenchCase], teacher: &dyn IntentParser) -> usize {
        cases
            .iter()
            .filter(|c| {
                self.add_from_teacher(
                    &c.id,
                    Some(c.level),
                    &c.scene.context(),
                    &c.dialogue,
                    teacher,
                )
            })
            .count()
    }

    /// Adds a recorded dialogue: user turns each followed by one assistant
    /// turn (plan JSON as `Dialogue::push_reply` writes it, an envelope of
    /// [`crate::prompt`], or a question's text). Returns whether it was
    /// accepted.
    pub fn add_recorded(
        &mut self,
        id: &str,
        level: Option<Level>,
        scene: &SceneContext,
        dialogue: &Dialogue,
    ) -> bool {
        let mut turns: Vec<(String, ParserReply)> = Vec::new();
        let mut user: Option<String> = None;
        for (k, t) in dialogue.turns.iter().enumerate() {
            match t.role {
                Role::User => {
                    if user.is_some() {
                        return self.reject(id, format!("turn {}: two user turns in a row", k + 1));
                    }
                    user = Some(t.text.clone());
                }
                Role::Assistant => {
                    let Some(u) = user.take() else {
                        return self.reject(
                            id,
                            format!("turn {}: an assistant turn without a user turn", k + 1),
                        );
                    };
                    let reply = if t.text.trim_start().starts_with('{') {
                        match Plan::from_json(&t.text) {
                            Ok(p) => ParserReply::Plan(p),
                            Err(plan_err) => match prompt::parse_reply(&t.text) {
                                Ok(r) => r,
                                Err(_) => {
                                    return self.reject(
                                        id,
                                        format!("turn {}: not a plan: {plan_err}", k + 1),
                                    );
                                }
                            },
                        }
                    } else {
                        ParserReply::Question(t.text.clone())
                    };
                    turns.push((u, reply));
                }
            }
        }
        if user.is_some() {
            return self.reject(id, "the last user turn has no answer".into());
        }
        self.push(id, level, scene, &turns)
    }

    /// Splits and counts.
    pub fn build(self) -> Dataset {
        let frac = self.config.validation_fraction.clamp(0.0, 1.0);
        let key = |l: Option<Level>| l.map_or("unknown", |l| l.as_str()).to_string();
        let mut by_level: BTreeMap<String, Vec<usize>> = BTreeMap::new();
        for (i, e) in self.examples.iter().enumerate() {
            by_level.entry(key(e.level)).or_default().push(i);
        }
        let mut is_val = vec![false; self.examples.len()];
        for idx in by_level.values_mut() {
            idx.sort_by_key(|&i| (split_hash(self.config.seed, &self.examples[i].id), i));
            let n = idx.len();
            let mut k = (n as f64 * frac).round() as usize;
            if frac > 0.0 && n >= 2 {
                k = k.max(1);
            }
            for &i in idx.iter().take(k.min(n)) {
                is_val[i] = true;
            }
        }
        let mut stats = DatasetStats {
            levels: BTreeMap::new(),
            rejected: self.rejected,
        };
        let (mut train, mut validation) = (Vec::new(), Vec::new());
        for (i, e) in self.examples.into_iter().enumerate() {
            let s = stats.levels.entry(key(e.level)).or_default();
            s.examples += 1;
            s.user_turns += e.count("user");
            s.with_image += usize::from(self.images[i]);
            for m in e.messages.iter().filter(|m| m["role"] == "assistant") {
                let v: Value = m["content"]
                    .as_str()
                    .and_then(|c| serde_json::from_str(c).ok())
                    .unwrap_or(Value::Null);
                match v["reply"].as_str() {
                    Some("plan") => {
                        s.plans += 1;
                        s.plan_steps += v["plan"]["steps"]
                            .as_array()
                            .map_or(0, |a| a.iter().filter(|x| x["action"] != "detect").count());
                    }
                    Some("question") => s.questions += 1,
                    _ => s.declines += 1,
                }
            }
            if is_val[i] {
                s.validation += 1;
                validation.push(e);
            } else {
                s.train += 1;
                train.push(e);
            }
        }
        Dataset {
            train,
            validation,
            stats,
        }
    }
}

/// SplitMix64 of the seed mixed with the FNV-1a hash of the id: a stable,
/// well-spread key for the split.
fn split_hash(seed: u64, id: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in id.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    let mut z = h ^ seed.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}
