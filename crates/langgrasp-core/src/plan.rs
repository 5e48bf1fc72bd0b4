//! The operation sequence (task plan) of `spec/plan.md`, version 1, and its
//! validator.
//!
//! The paper's perception-and-inference module turns scene and dialogue into
//! `T = {U, S1, ..., Sn}`: a task requirement `U` (`task`) and ordered steps
//! `S = (Action, Target)`.
//!
//! ```
//! use langgrasp_core::plan::Plan;
//! let plan = Plan::from_json(r#"{"version": 1, "task": "Hand over the hammer.",
//!   "steps": [{"step": 1, "action": "grasp", "target": {"object": "hammer", "part": "head"}},
//!             {"step": 2, "action": "handover", "target": {"object": "hammer"},
//!              "destination": {"place": "user"}}]}"#).unwrap();
//! let scene = ["hammer".to_string(), "mug".to_string()];
//! plan.validate(&scene, None).unwrap();
//! let bad = Plan::from_json(r#"{"version": 1, "task": "x",
//!   "steps": [{"step": 1, "action": "grasp", "target": {"object": "mug", "part": "blade"}}]}"#).unwrap();
//! let err = bad.validate(&scene, None).unwrap_err();
//! assert_eq!(err.to_string(), "`steps[0].target.part`: 'blade' is not a part of 'mug' (its parts: handle, body)");
//! ```

use crate::catalog::{self, Place, SceneKind};
use schemars::JsonSchema;
use serde::{Deserialize, Serialize};
use std::fmt;

/// The plan format version this crate reads and writes.
pub const PLAN_VERSION: u32 = 1;

/// Longest accepted `task` sentence, in characters.
pub const MAX_TASK_CHARS: usize = 500;
/// Most steps a plan may have.
pub const MAX_STEPS: usize = 64;
/// Most attributes a target may carry, and the longest one in characters.
pub const MAX_ATTRIBUTES: usize = 8;
/// Longest attribute, in characters.
pub const MAX_ATTRIBUTE_CHARS: usize = 40;

/// A task plan.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Plan {
    /// Always 1.
    pub version: u32,
    /// What the user needs and why, one sentence.
    pub task: String,
    /// The steps in execution order, numbered from 1.
    pub steps: Vec<Step>,
}

/// The paper's four basic actions.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, JsonSchema)]
#[serde(rename_all = "lowercase")]
pub enum Action {
    /// Localize without touching.
    Detect,
    /// Pick the target up by the named part.
    Grasp,
    /// Put the held item at the destination.
    Place,
    /// Give the held item to the user.
    Handover,
}

impl Action {
    /// The lower-case name.
    pub fn as_str(&self) -> &'static str {
        match self {
            Action::Detect => "detect",
            Action::Grasp => "grasp",
            Action::Place => "place",
            Action::Handover => "handover",
        }
    }
}

impl fmt::Display for Action {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// One step `S = (Action, Target)`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Step {
    /// 1, 2, 3 ... in execution order.
    pub step: u32,
    /// What to do.
    pub action: Action,
    /// What to do it to.
    pub target: Target,
    /// Where the item goes (`place`, `handover` only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub destination: Option<Destination>,
}

/// The object (and part) a step acts on.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(deny_unknown_fields)]
pub struct Target {
    /// Canonical object name present in the scene.
    pub object: String,
    /// A part of that object, or `None` when any grasp will do.
    #[serde(default)]
    pub part: Option<String>,
    /// Short words that tell instances apart ("red", "left", "on the top shelf").
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub attributes: Option<Vec<String>>,
}

impl Target {
    /// A target with no part and no attributes.
    pub fn object(name: impl Into<String>) -> Self {
        Target {
            object: name.into(),
            part: None,
            attributes: None,
        }
    }
    /// A target on one part.
    pub fn part(name: impl Into<String>, part: impl Into<String>) -> Self {
        Target {
            object: name.into(),
            part: Some(part.into()),
            attributes: None,
        }
    }
}

/// Where a `place` or `handover` puts the item.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize, JsonSchema)]
#[serde(untagged, deny_unknown_fields)]
pub enum Destination {
    /// A container object of the scene.
    Object {
        /// Canonical name of the container.
        object: String,
        /// Optionally, its part.
        #[serde(default, skip_serializing_if = "Option::is_none")]
        part: Option<String>,
    },
    /// A named place.
    Place {
        /// `table`, `cabinet` or `user`.
        place: Place,
    },
}

impl Destination {
    /// The user's hand, the only destination of a `handover`.
    pub fn user() -> Self {
        Destination::Place { place: Place::User }
    }
    /// A container object.
    pub fn object(name: impl Into<String>) -> Self {
        Destination::Object {
            object: name.into(),
            part: None,
        }
    }
    /// The name the benchmark uses: the object name or the place name.
    pub fn name(&self) -> &str {
        match self {
            Destination::Object { object, .. } => object,
            Destination::Place { place } => place.as_str(),
        }
    }
}

/// One broken rule: the field (a path like `steps[2].target.part`, array
/// indices from 0) and why.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PlanViolation {
    /// Path of the offending field.
    pub path: String,
    /// What is wrong with it.
    pub message: String,
}

impl fmt::Display for PlanViolation {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "`{}`: {}", self.path, self.message)
    }
}

/// Every rule a plan breaks (never empty).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct PlanErrors(pub Vec<PlanViolation>);

impl fmt::Display for PlanErrors {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        for (i, v) in self.0.iter().enumerate() {
            if i > 0 {
                f.write_str("; ")?;
            }
            write!(f, "{v}")?;
        }
        Ok(())
    }
}

impl std::error::Error for PlanErrors {}

impl PlanErrors {
    fn one(path: impl Into<String>, message: impl Into<String>) -> Self {
        PlanErrors(vec![PlanViolation {
            path: path.into(),
            message: message.into(),
        }])
    }
    /// The violations.
    pub fn violations(&self) -> &[PlanViolation] {
        &self.0
    }
}

impl Plan {
    /// Parses plan JSON. Syntax errors, unknown fields, unknown actions and
    /// wrong types are reported with the path of the field.
    pub fn from_json(text: &str) -> Result<Plan, PlanErrors> {
        let mut de = serde_json::Deserializer::from_str(text);
        let plan: Plan = serde_path_to_error::deserialize(&mut de).map_err(|e| {
            let path = e.path().to_string();
            let inner = e.into_inner();
            let path = if path == "." || path.is_empty() {
                "$".to_string()
            } else {
                path
            };
            let msg = if path.ends_with("destination") && inner.to_string().contains("untagged") {
                "must be {\"object\": NAME} or {\"place\": \"table\" | \"cabinet\" | \"user\"}"
                    .to_string()
            } else {
                inner.to_string()
            };
            PlanErrors::one(path, msg)
        })?;
        de.end()
            .map_err(|e| PlanErrors::one("$", format!("trailing characters: {e}")))?;
        Ok(plan)
    }

    /// Pretty JSON.
    pub fn to_json_pretty(&self) -> String {
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// Compact JSON.
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }

    /// The steps other than `detect`.
    pub fn action_steps(&self) -> impl Iterator<Item = &Step> {
        self.steps.iter().filter(|s| s.action != Action::Detect)
    }

    /// Checks every rule of `spec/plan.md` against the scene's object list
    /// (and, when known, the scene kind: a `cabinet` place needs a cabinet
    /// scene). Returns all violations, not just the first.
    pub fn validate(
        &self,
        scene_objects: &[String],
        scene_kind: Option<SceneKind>,
    ) -> Result<(), PlanErrors> {
        let mut errs = Vec::new();
        let mut err = |path: String, message: String| errs.push(PlanViolation { path, message });
        if self.version != PLAN_VERSION {
            err(
                "version".into(),
                format!("must be {PLAN_VERSION}, found {}", self.version),
            );
        }
        if self.task.trim().is_empty() {
            err("task".into(), "must state the task in one sentence".into());
        } else if self.task.chars().count() > MAX_TASK_CHARS {
            err(
                "task".into(),
                format!("longer than {MAX_TASK_CHARS} characters"),
            );
        }
        if self.steps.is_empty() {
            err("steps".into(), "a plan needs at least one step".into());
        }
        if self.steps.len() > MAX_STEPS {
            err("steps".into(), format!("more than {MAX_STEPS} steps"));
        }
        let in_scene = |name: &str| scene_objects.iter().any(|o| o == name);
        let scene_list = scene_objects.join(", ");
        let mut held: Option<&str> = None;
        for (i, s) in self.steps.iter().enumerate() {
            let p = format!("steps[{i}]");
            if s.step as usize != i + 1 {
                err(
                    format!("{p}.step"),
                    format!(
                        "expected {} (steps are numbered from 1 without gaps), found {}",
                        i + 1,
                        s.step
                    ),
                );
            }
            // target object and part
            let obj = s.target.object.as_str();
            match catalog::object(obj) {
                None => err(
                    format!("{p}.target.object"),
                    format!("'{obj}' is not a catalogue object"),
                ),
                Some(info) => {
                    if !in_scene(obj) {
                        err(
                            format!("{p}.target.object"),
                            format!("'{obj}' is not in the scene (the scene has: {scene_list})"),
                        );
                    }
                    if let Some(part) = &s.target.part
                        && !info.has_part(part)
                    {
                        err(
                            format!("{p}.target.part"),
                            format!(
                                "'{part}' is not a part of '{obj}' (its parts: {})",
                                info.parts.join(", ")
                            ),
                        );
                    }
                }
            }
            if let Some(attrs) = &s.target.attributes {
                if attrs.len() > MAX_ATTRIBUTES {
                    err(
                        format!("{p}.target.attributes"),
                        format!("more than {MAX_ATTRIBUTES} attributes"),
                    );
                }
                for (j, a) in attrs.iter().enumerate() {
                    if a.trim().is_empty() || a.chars().count() > MAX_ATTRIBUTE_CHARS {
                        err(
                            format!("{p}.target.attributes[{j}]"),
                            format!(
                                "must be a short non-empty phrase (at most {MAX_ATTRIBUTE_CHARS} characters)"
                            ),
                        );
                    }
                }
            }
            // destination
            match (s.action, &s.destination) {
                (Action::Detect | Action::Grasp, Some(_)) => err(
                    format!("{p}.destination"),
                    format!("a {} step has no destination", s.action),
                ),
                (Action::Place | Action::Handover, None) => err(
                    format!("{p}.destination"),
                    format!("a {} step needs a destination", s.action),
                ),
                (Action::Handover, Some(d)) if *d != Destination::user() => err(
                    format!("{p}.destination"),
                    "a handover goes to {\"place\": \"user\"}".into(),
                ),
                (Action::Place, Some(Destination::Place { place: Place::User })) => err(
                    format!("{p}.destination.place"),
                    "'user' is only for handover steps".into(),
                ),
                (
                    Action::Place,
                    Some(Destination::Place {
                        place: Place::Cabinet,
                    }),
                ) if scene_kind == Some(SceneKind::Table) => err(
                    format!("{p}.destination.place"),
                    "there is no cabinet in a table scene".into(),
                ),
                (Action::Place, Some(Destination::Object { object, part })) => {
                    match catalog::object(object) {
                        None => err(
                            format!("{p}.destination.object"),
                            format!("'{object}' is not a catalogue object"),
                        ),
                        Some(info) => {
                            if !in_scene(object) {
                                err(
                                    format!("{p}.destination.object"),
                                    format!(
                                        "'{object}' is not in the scene (the scene has: {scene_list})"
                                    ),
                                );
                            }
                            if !info.accepts_items {
                                err(
                                    format!("{p}.destination.object"),
                                    format!("'{object}' is not a container items can be placed in"),
                                );
                            }
                            if object == obj {
                                err(
                                    format!("{p}.destination.object"),
                                    format!("cannot place '{obj}' into itself"),
                                );
                            }
                            if let Some(part) = part
                                && !info.has_part(part)
                            {
                                err(
                                    format!("{p}.destination.part"),
                                    format!(
                                        "'{part}' is not a part of '{object}' (its parts: {})",
                                        info.parts.join(", ")
                                    ),
                                );
                            }
                        }
                    }
                }
                _ => {}
            }
            // the gripper holds one item at a time
            match s.action {
                Action::Detect => {}
                Action::Grasp => {
                    if let Some(h) = held {
                        err(
                            format!("{p}.action"),
                            format!(
                                "grasp of '{obj}' while still holding '{h}' (the gripper holds one item at a time)"
                            ),
                        );
                    }
                    held = Some(obj);
                }
                Action::Place | Action::Handover => {
                    if held != Some(obj) {
                        err(
                            format!("{p}.action"),
                            match held {
                                Some(h) => format!(
                                    "{} of '{obj}' while holding '{h}': it must follow a grasp of '{obj}'",
                                    s.action
                                ),
                                None => format!(
                                    "{} of '{obj}' must follow a grasp of '{obj}'",
                                    s.action
                                ),
                            },
                        );
                    }
                    held = None;
                }
            }
        }
        if errs.is_empty() {
            Ok(())
        } else {
            Err(PlanErrors(errs))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene() -> Vec<String> {
        ["hammer", "mug", "apple", "basket", "pen"]
            .iter()
            .map(|s| s.to_string())
            .collect()
    }

    fn parse(s: &str) -> Plan {
        Plan::from_json(s).unwrap()
    }

    fn first_error(plan: &Plan) -> String {
        plan.validate(&scene(), Some(SceneKind::Table))
            .unwrap_err()
            .0[0]
            .to_string()
    }

    const GOOD: &str = r#"{"version": 1, "task": "The user wants to drive a nail; hand over the hammer handle first.",
      "steps": [
        {"step": 1, "action": "detect", "target": {"object": "hammer"}},
        {"step": 2, "action": "grasp", "target": {"object": "hammer", "part": "head"}},
        {"step": 3, "action": "handover", "target": {"object": "hammer", "part": "head"}, "destination": {"place": "user"}}]}"#;

    #[test]
    fn the_spec_example_is_valid_and_round_trips() {
        let p = parse(GOOD);
        p.validate(&scene(), Some(SceneKind::Table)).unwrap();
        assert_eq!(parse(&p.to_json()), p);
        assert_eq!(p.action_steps().count(), 2);
    }

    #[test]
    fn unknown_fields_are_rejected_with_their_path() {
        let e = Plan::from_json(r#"{"version":1,"task":"x","steps":[],"speed":3}"#).unwrap_err();
        assert!(e.to_string().contains("unknown field `speed`"), "{e}");
        let e = Plan::from_json(
            r#"{"version":1,"task":"x","steps":[{"step":1,"action":"grasp","target":{"object":"pen"},"pose":[0,0,0]}]}"#,
        )
        .unwrap_err();
        assert!(e.0[0].path.starts_with("steps[0]"), "{e}");
        assert!(e.to_string().contains("unknown field `pose`"), "{e}");
        let e = Plan::from_json(r#"{"version":1,"task":"x","steps":[{"step":1,"action":"throw","target":{"object":"pen"}}]}"#)
            .unwrap_err();
        assert_eq!(e.0[0].path, "steps[0].action");
        let e = Plan::from_json(
            r#"{"version":1,"task":"x","steps":[{"step":1,"action":"place","target":{"object":"pen"},"destination":{"place":"kitchen"}}]}"#,
        )
        .unwrap_err();
        assert_eq!(e.0[0].path, "steps[0].destination", "{e}");
        assert!(Plan::from_json("{\"version\":1,").is_err());
        assert!(Plan::from_json(r#"{"version":1,"task":"x","steps":[]} trailing"#).is_err());
    }

    #[test]
    fn objects_must_be_in_the_scene_and_in_the_catalogue() {
        let p = parse(
            r#"{"version":1,"task":"t","steps":[{"step":1,"action":"grasp","target":{"object":"wrench"}}]}"#,
        );
        assert_eq!(
            first_error(&p),
            "`steps[0].target.object`: 'wrench' is not a catalogue object"
        );
        let p = parse(
            r#"{"version":1,"task":"t","steps":[{"step":1,"action":"grasp","target":{"object":"banana"}}]}"#,
        );
        assert!(first_error(&p).contains("'banana' is not in the scene"));
    }

    #[test]
    fn parts_must_belong_to_their_object() {
        let p = parse(
            r#"{"version":1,"task":"t","steps":[{"step":1,"action":"grasp","target":{"object":"mug","part":"blade"}}]}"#,
        );
        assert_eq!(
            first_error(&p),
            "`steps[0].target.part`: 'blade' is not a part of 'mug' (its parts: handle, body)"
        );
        let p = parse(
            r#"{"version":1,"task":"t","steps":[{"step":1,"action":"grasp","target":{"object":"pen"}},
            {"step":2,"action":"place","target":{"object":"pen"},"destination":{"object":"basket","part":"lid"}}]}"#,
        );
        assert!(first_error(&p).starts_with("`steps[1].destination.part`"));
    }

    #[test]
    fn place_and_handover_must_follow_a_grasp_of_the_same_object() {
        let p = parse(
            r#"{"version":1,"task":"t","steps":[{"step":1,"action":"handover","target":{"object":"pen"},"destination":{"place":"user"}}]}"#,
        );
        assert_eq!(
            first_error(&p),
            "`steps[0].action`: handover of 'pen' must follow a grasp of 'pen'"
        );
        let p = parse(
            r#"{"version":1,"task":"t","steps":[{"step":1,"action":"grasp","target":{"object":"pen"}},
            {"step":2,"action":"grasp","target":{"object":"apple"}},
            {"step":3,"action":"place","target":{"object":"pen"},"destination":{"object":"basket"}}]}"#,
        );
        let e = p.validate(&scene(), None).unwrap_err();
        assert_eq!(e.0.len(), 2, "{e}");
        assert!(e.0[0].message.contains("while still holding 'pen'"));
        assert!(e.0[1].message.contains("while holding 'apple'"));
        // a detect in between is fine; grasp again after a place is fine
        let p = parse(
            r#"{"version":1,"task":"t","steps":[{"step":1,"action":"grasp","target":{"object":"pen"}},
            {"step":2,"action":"detect","target":{"object":"basket"}},
            {"step":3,"action":"place","target":{"object":"pen"},"destination":{"object":"basket"}},
            {"step":4,"action":"grasp","target":{"object":"apple"}},
            {"step":5,"action":"place","target":{"object":"apple"},"destination":{"place":"table"}}]}"#,
        );
        p.validate(&scene(), Some(SceneKind::Table)).unwrap();
    }

    #[test]
    fn destinations() {
        let mk = |action: &str, dest: &str| {
            parse(&format!(
                r#"{{"version":1,"task":"t","steps":[{{"step":1,"action":"grasp","target":{{"object":"apple"}}}},
                {{"step":2,"action":"{action}","target":{{"object":"apple"}}{dest}}}]}}"#
            ))
        };
        assert!(first_error(&mk("place", "")).contains("needs a destination"));
        assert!(
            first_error(&mk("handover", r#","destination":{"place":"table"}"#))
                .contains("a handover goes to")
        );
        assert!(
            first_error(&mk("place", r#","destination":{"place":"user"}"#))
                .contains("only for handover")
        );
        assert!(
            first_error(&mk("place", r#","destination":{"place":"cabinet"}"#))
                .contains("no cabinet")
        );
        assert!(
            first_error(&mk("place", r#","destination":{"object":"hammer"}"#))
                .contains("not a container")
        );
        let itself = parse(
            r#"{"version":1,"task":"t","steps":[{"step":1,"action":"grasp","target":{"object":"mug"}},
            {"step":2,"action":"place","target":{"object":"mug"},"destination":{"object":"mug"}}]}"#,
        );
        assert!(first_error(&itself).contains("into itself"));
        assert!(
            first_error(&mk("place", r#","destination":{"object":"bowl"}"#))
                .contains("not in the scene")
        );
        mk("place", r#","destination":{"object":"basket"}"#)
            .validate(&scene(), None)
            .unwrap();
        mk("place", r#","destination":{"place":"cabinet"}"#)
            .validate(&scene(), Some(SceneKind::Cabinet))
            .unwrap();
        let p = parse(
            r#"{"version":1,"task":"t","steps":[{"step":1,"action":"grasp","target":{"object":"apple"},"destination":{"place":"user"}}]}"#,
        );
        assert!(first_error(&p).contains("has no destination"));
    }

    #[test]
    fn numbering_version_task_and_sizes() {
        let p = parse(
            r#"{"version":2,"task":" ","steps":[{"step":2,"action":"grasp","target":{"object":"pen","attributes":[""]}}]}"#,
        );
        let e = p.validate(&scene(), None).unwrap_err();
        let paths: Vec<_> = e.0.iter().map(|v| v.path.as_str()).collect();
        assert_eq!(
            paths,
            [
                "version",
                "task",
                "steps[0].step",
                "steps[0].target.attributes[0]"
            ]
        );
        let p = parse(r#"{"version":1,"task":"t","steps":[]}"#);
        assert_eq!(first_error(&p), "`steps`: a plan needs at least one step");
    }
}
