//! Perception and inference: scene + dialogue in, a question or a plan out.

use crate::dialogue::{Dialogue, ParserReply, SceneContext};
use crate::error::Result;

/// An intent parser (an LLM endpoint, the offline parser, a replay).
///
/// A returned [`ParserReply::Plan`] must already be valid for the scene
/// (`Plan::validate`); the pipeline checks again.
pub trait IntentParser: Send + Sync {
    /// A short name for logs.
    fn name(&self) -> &str;
    /// Answers the dialogue's latest user turn.
    fn parse(&self, scene: &SceneContext, dialogue: &Dialogue) -> Result<ParserReply>;
}

crate::forward_impls!(IntentParser {
    fn name(&self) -> &str;
    fn parse(&self, scene: &SceneContext, dialogue: &Dialogue) -> Result<ParserReply>;
});
