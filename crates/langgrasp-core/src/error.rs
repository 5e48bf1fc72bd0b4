//! The one error type of `langgrasp-core`, shared by every trait.
//!
//! Sibling crates define their own `#[non_exhaustive]` error enums and convert
//! them into [`Error::Backend`], which keeps the original error as its
//! `source` so a caller can downcast it.

use std::fmt;

/// Which stage of the pipeline (or which capability) an error came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
#[non_exhaustive]
pub enum Stage {
    /// Camera capture or frame loading.
    Capture,
    /// Perception and inference: dialogue to plan.
    Intent,
    /// Plan validation.
    Validate,
    /// 2-D (part) segmentation.
    Segment,
    /// Point cloud localization.
    Localize,
    /// Grasp pose detection.
    Detect,
    /// The arm safety layer (workspace box, limits).
    Safety,
    /// Arm execution.
    Arm,
}

impl fmt::Display for Stage {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = match self {
            Stage::Capture => "capture",
            Stage::Intent => "intent",
            Stage::Validate => "validate",
            Stage::Segment => "segment",
            Stage::Localize => "localize",
            Stage::Detect => "detect",
            Stage::Safety => "safety",
            Stage::Arm => "arm",
        };
        f.write_str(s)
    }
}

/// A boxed error from an implementation crate.
pub type BoxError = Box<dyn std::error::Error + Send + Sync + 'static>;

/// Errors of the core types, the traits and the pipeline.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// Camera intrinsics that cannot describe a real pinhole camera.
    #[error("invalid camera intrinsics: {reason}")]
    InvalidIntrinsics {
        /// What is wrong.
        reason: String,
    },
    /// Two images (or an image and the intrinsics) that must have the same size do not.
    #[error(
        "size mismatch: {what} is {got_width}x{got_height}, expected {expected_width}x{expected_height}"
    )]
    SizeMismatch {
        /// Which input.
        what: String,
        /// Expected width in pixels.
        expected_width: u32,
        /// Expected height in pixels.
        expected_height: u32,
        /// Actual width in pixels.
        got_width: u32,
        /// Actual height in pixels.
        got_height: u32,
    },
    /// An argument outside its domain (NaN, negative, empty, wrong length ...).
    #[error("invalid {what}: {reason}")]
    InvalidInput {
        /// Which argument.
        what: String,
        /// Why it is invalid.
        reason: String,
    },
    /// A file that could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// An image that could not be decoded or encoded.
    #[error("image {what}: {reason}")]
    Image {
        /// Which image (file name or role).
        what: String,
        /// The decoder's message.
        reason: String,
    },
    /// JSON that could not be parsed into the expected type.
    #[error("{what}: {reason}")]
    Json {
        /// What was being parsed.
        what: String,
        /// The parser's message, with the path of the offending field.
        reason: String,
    },
    /// A plan that breaks the rules of `spec/plan.md`.
    #[error("invalid plan: {0}")]
    Plan(#[from] crate::plan::PlanErrors),
    /// The parser declined the instruction (outside the four actions, unsafe, ...).
    #[error("declined: {reason}")]
    Declined {
        /// The message for the user.
        reason: String,
    },
    /// The dialogue went on for more clarifying rounds than allowed.
    #[error("no plan after {rounds} clarifying questions")]
    TooManyQuestions {
        /// How many questions were asked.
        rounds: usize,
    },
    /// The parser asked a question but nobody answered it.
    #[error("the parser asked \"{question}\" and no answer was given")]
    Unanswered {
        /// The question.
        question: String,
    },
    /// The segmenter found no instance of the requested object (or part).
    #[error("no '{object}'{} in view", part.as_ref().map(|p| format!(" {p}")).unwrap_or_default())]
    NotInView {
        /// The object asked for.
        object: String,
        /// The part asked for.
        part: Option<String>,
    },
    /// Localization produced no valid 3-D point.
    #[error("empty region for '{object}': {reason}")]
    EmptyRegion {
        /// The object.
        object: String,
        /// Why (no depth, all masked out ...).
        reason: String,
    },
    /// The detector found no collision-free grasp.
    #[error("no grasp found: {reason}")]
    NoGrasp {
        /// Why.
        reason: String,
    },
    /// A pose the safety layer refused before anything moved.
    #[error("refused by the safety layer: {0}")]
    Safety(#[from] crate::arm::SafetyViolation),
    /// The arm reported a failed action.
    #[error("arm {action} failed: {failure}")]
    ArmFailed {
        /// The command.
        action: String,
        /// Why.
        failure: crate::arm::ArmFailure,
    },
    /// A step needs an item in the gripper (or an empty gripper) and the state is otherwise.
    #[error("step {step}: {reason}")]
    InvalidState {
        /// The plan step.
        step: u32,
        /// What is wrong.
        reason: String,
    },
    /// A builder that lacks a required component.
    #[error("pipeline is missing its {0}")]
    MissingComponent(&'static str),
    /// An error from an implementation crate, kept as its source.
    #[error("{component}: {source}")]
    Backend {
        /// The component (crate or implementation name).
        component: String,
        /// The original error; downcast it to the implementation's error type.
        #[source]
        source: BoxError,
    },
}

impl Error {
    /// Wraps an implementation error.
    pub fn backend(component: impl Into<String>, source: impl Into<BoxError>) -> Self {
        Error::Backend {
            component: component.into(),
            source: source.into(),
        }
    }

    /// Shorthand for [`Error::InvalidInput`].
    pub fn invalid(what: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::InvalidInput {
            what: what.into(),
            reason: reason.into(),
        }
    }

    /// The implementation error inside a [`Error::Backend`], if it is a `T`.
    pub fn downcast_backend<T: std::error::Error + 'static>(&self) -> Option<&T> {
        match self {
            Error::Backend { source, .. } => source.downcast_ref::<T>(),
            _ => None,
        }
    }
}

/// `Result` with the core [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
