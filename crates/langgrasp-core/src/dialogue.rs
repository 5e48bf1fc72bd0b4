//! Dialogue turns, the scene an intent parser sees, and its replies.

use crate::camera::RgbImage;
use crate::catalog::SceneKind;
use crate::plan::Plan;
use serde::{Deserialize, Serialize};

/// Who spoke a turn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// The person.
    User,
    /// The robot (the parser's questions and plans).
    Assistant,
}

/// One turn of a dialogue.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Turn {
    /// Speaker.
    pub role: Role,
    /// What was said; for an assistant plan, the plan's JSON.
    pub text: String,
}

/// A multi-turn dialogue between the user and the robot.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Dialogue {
    /// The turns, oldest first.
    pub turns: Vec<Turn>,
}

impl Dialogue {
    /// An empty dialogue.
    pub fn new() -> Self {
        Self::default()
    }
    /// A dialogue that starts with one user turn.
    pub fn from_user(text: impl Into<String>) -> Self {
        let mut d = Self::new();
        d.push_user(text);
        d
    }
    /// Appends a user turn.
    pub fn push_user(&mut self, text: impl Into<String>) {
        self.turns.push(Turn {
            role: Role::User,
            text: text.into(),
        });
    }
    /// Appends an assistant turn.
    pub fn push_assistant(&mut self, text: impl Into<String>) {
        self.turns.push(Turn {
            role: Role::Assistant,
            text: text.into(),
        });
    }
    /// Appends the assistant turn that records a reply.
    pub fn push_reply(&mut self, reply: &ParserReply) {
        self.push_assistant(reply.to_text());
    }
    /// The user's turns, oldest first.
    pub fn user_turns(&self) -> impl Iterator<Item = &str> {
        self.turns
            .iter()
            .filter(|t| t.role == Role::User)
            .map(|t| t.text.as_str())
    }
    /// The latest user turn.
    pub fn last_user(&self) -> Option<&str> {
        self.turns
            .iter()
            .rev()
            .find(|t| t.role == Role::User)
            .map(|t| t.text.as_str())
    }
    /// Number of turns.
    pub fn len(&self) -> usize {
        self.turns.len()
    }
    /// Whether there are no turns.
    pub fn is_empty(&self) -> bool {
        self.turns.is_empty()
    }
}

/// What an intent parser answers after a user turn.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum ParserReply {
    /// A clarifying question; the dialogue goes on.
    Question(String),
    /// A plan (validated by the parser against the scene).
    Plan(Plan),
    /// The request cannot be served (outside the four actions, unsafe, no
    /// such object): a message for the user, never a plan.
    Decline(String),
}

impl ParserReply {
    /// The text of the assistant turn that records this reply.
    pub fn to_text(&self) -> String {
        match self {
            ParserReply::Question(q) => q.clone(),
            ParserReply::Plan(p) => p.to_json(),
            ParserReply::Decline(m) => m.clone(),
        }
    }
    /// The plan, if this is one.
    pub fn plan(&self) -> Option<&Plan> {
        match self {
            ParserReply::Plan(p) => Some(p),
            _ => None,
        }
    }
    /// Whether this is a question.
    pub fn is_question(&self) -> bool {
        matches!(self, ParserReply::Question(_))
    }
}

/// What an intent parser knows of the scene.
#[derive(Debug, Clone, Default)]
pub struct SceneContext {
    /// Canonical names of the objects in view (one entry per instance kind).
    pub objects: Vec<String>,
    /// Which platform, when known.
    pub kind: Option<SceneKind>,
    /// The scene image (an LLM sees it on the first turn).
    pub image: Option<RgbImage>,
    /// A free-text description, when one is available.
    pub description: Option<String>,
}

impl SceneContext {
    /// A scene known by its object names.
    pub fn from_objects<S: Into<String>>(
        objects: impl IntoIterator<Item = S>,
        kind: Option<SceneKind>,
    ) -> Self {
        SceneContext {
            objects: objects.into_iter().map(Into::into).collect(),
            kind,
            image: None,
            description: None,
        }
    }
}
