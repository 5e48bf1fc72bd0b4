//! Reference implementations that are useful as they are.
//!
//! - [`ReplayParser`] answers from recorded replies: replay a dialogue
//!   recorded from an LLM, or drive the pipeline from a hand-written plan.
//! - [`RecordingArm`] enforces its workspace, records every command it is
//!   sent and reports success: a dry run before a real arm, and the probe
//!   that tests use to prove nothing unsafe was sent.

use crate::arm::{ArmBackend, ArmCommand, ArmFailure, ArmReport, Workspace};
use crate::dialogue::{Dialogue, ParserReply, Role, SceneContext};
use crate::error::{Error, Result};
use crate::intent::IntentParser;
use crate::plan::Plan;
use std::sync::Mutex;

/// Replays recorded replies, one per user turn: the reply to the `n`-th
/// user turn is `replies[n - 1]`. Plans are validated against the scene.
#[derive(Debug, Clone)]
pub struct ReplayParser {
    replies: Vec<ParserReply>,
}

impl ReplayParser {
    /// Replays `replies` in order.
    pub fn new(replies: Vec<ParserReply>) -> Self {
        ReplayParser { replies }
    }
    /// Always answers with one plan.
    pub fn plan(plan: Plan) -> Self {
        ReplayParser {
            replies: vec![ParserReply::Plan(plan)],
        }
    }
    /// Parses plans from JSON texts (one per user turn).
    pub fn from_json_plans<S: AsRef<str>>(plans: &[S]) -> Result<Self> {
        let replies = plans
            .iter()
            .map(|p| {
                Plan::from_json(p.as_ref())
                    .map(ParserReply::Plan)
                    .map_err(Error::Plan)
            })
            .collect::<Result<_>>()?;
        Ok(ReplayParser { replies })
    }
}

impl IntentParser for ReplayParser {
    fn name(&self) -> &str {
        "replay"
    }
    fn parse(&self, scene: &SceneContext, dialogue: &Dialogue) -> Result<ParserReply> {
        let n = dialogue
            .turns
            .iter()
            .filter(|t| t.role == Role::User)
            .count();
        if n == 0 {
            return Err(Error::invalid("dialogue", "no user turn to answer"));
        }
        // After the recording runs out, the last reply stands.
        let reply = self
            .replies
            .get(n - 1)
            .or(self.replies.last())
            .cloned()
            .ok_or_else(|| Error::invalid("replay", "no recorded replies"))?;
        if let ParserReply::Plan(p) = &reply {
            p.validate(&scene.objects, scene.kind)?;
        }
        Ok(reply)
    }
}

/// An arm that moves nothing: it checks every command against its
/// workspace, records it, and reports success (or a scripted failure).
#[derive(Debug, Default)]
pub struct RecordingArm {
    workspace: Workspace,
    log: Mutex<Vec<ArmCommand>>,
    holding: Mutex<Option<String>>,
    fail_next: Mutex<Vec<ArmFailure>>,
}

impl RecordingArm {
    /// A recording arm with this workspace.
    pub fn new(workspace: Workspace) -> Self {
        RecordingArm {
            workspace,
            ..Default::default()
        }
    }
    /// The commands executed so far (refused ones are not recorded).
    pub fn commands(&self) -> Vec<ArmCommand> {
        self.log.lock().map(|l| l.clone()).unwrap_or_default()
    }
    /// Makes the next `execute` of a motion fail with `failure` (queued).
    pub fn fail_next(&self, failure: ArmFailure) {
        if let Ok(mut f) = self.fail_next.lock() {
            f.push(failure);
        }
    }
}

impl ArmBackend for RecordingArm {
    fn name(&self) -> &str {
        "recording"
    }
    fn workspace(&self) -> Workspace {
        self.workspace
    }
    fn execute(&self, command: &ArmCommand) -> Result<ArmReport> {
        self.workspace.check_command(command)?;
        fn poisoned<T>(_: T) -> Error {
            Error::ArmFailed {
                action: "record".into(),
                failure: ArmFailure::Driver {
                    reason: "recorder lock poisoned".into(),
                },
            }
        }
        let mut holding = self.holding.lock().map_err(poisoned)?;
        if matches!(
            command,
            ArmCommand::Place { .. } | ArmCommand::Handover { .. }
        ) && holding.is_none()
        {
            return Err(Error::ArmFailed {
                action: command.name().into(),
                failure: ArmFailure::NothingHeld,
            });
        }
        self.log.lock().map_err(poisoned)?.push(command.clone());
        if !matches!(command, ArmCommand::Stop)
            && let Some(f) = self.fail_next.lock().map_err(poisoned)?.pop()
        {
            return Err(Error::ArmFailed {
                action: command.name().into(),
                failure: f,
            });
        }
        match command {
            ArmCommand::Grasp { grasp, .. } => {
                *holding = Some(
                    grasp
                        .target
                        .as_ref()
                        .map(|t| t.object.clone())
                        .unwrap_or_default(),
                );
            }
            ArmCommand::Place { .. } | ArmCommand::Handover { .. } | ArmCommand::Open => {
                *holding = None
            }
            ArmCommand::Stop => {}
        }
        Ok(ArmReport {
            holding: holding.clone(),
            gripper_width_m: None,
            message: format!("recorded {}", command.name()),
        })
    }
    fn stop(&self) -> Result<()> {
        if let Ok(mut l) = self.log.lock() {
            l.push(ArmCommand::Stop);
        }
        Ok(())
    }
}
