//! The error type of `langgrasp-seg`.

use langgrasp_core::Error;

/// What can go wrong in a segmenter of this crate.
///
/// Converted into [`langgrasp_core::Error::Backend`] (component
/// `"langgrasp-seg"`) by `From`; recover it with
/// [`Error::downcast_backend::<SegError>()`](langgrasp_core::Error::downcast_backend).
/// Size mismatches, unreadable files and undecodable PNGs use core's typed
/// variants ([`Error::SizeMismatch`], [`Error::Io`], [`Error::Image`]) instead.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SegError {
    /// A ground-truth segmenter was given a frame without label maps.
    #[error(
        "the frame carries no ground truth (SimSegmenter needs frames rendered by a simulator or a labelled recording)"
    )]
    NoGroundTruth,
    /// A mask source holds no mask at all for the requested object.
    #[error("no mask for '{label}' in {source_name}")]
    MissingLabel {
        /// The object (or `object.part`) asked for.
        label: String,
        /// Where the masks were looked up (a folder or a legend file).
        source_name: String,
    },
    /// A mask file whose name does not follow the naming scheme.
    #[error("mask file name '{name}': {reason}")]
    BadMaskName {
        /// The file name.
        name: String,
        /// What is wrong with it.
        reason: String,
    },
    /// A label map and its legend that do not agree.
    #[error("label map legend {path}: {reason}")]
    BadLegend {
        /// The legend file (or label map).
        path: String,
        /// What is wrong.
        reason: String,
    },
    /// The colour segmenter knows no colour for the object and the query
    /// names none.
    #[error(
        "no colour known for '{object}' (add it to the object colours or name a colour attribute)"
    )]
    NoColour {
        /// The object asked for.
        object: String,
    },
    /// A colour definition that cannot select anything sensible.
    #[error("colour '{name}': {reason}")]
    BadColour {
        /// The colour name.
        name: String,
        /// What is wrong.
        reason: String,
    },
    /// An error model with out-of-range parameters.
    #[error("error model: {0}")]
    BadErrorModel(String),
    /// A model configuration file that is malformed or inconsistent.
    #[error("model config {path}: {reason}")]
    BadConfig {
        /// The config file.
        path: String,
        /// What is wrong.
        reason: String,
    },
    /// No ONNX Runtime library was named (neither in code nor in
    /// `LANGGRASP_ORT_DYLIB`).
    #[error(
        "no ONNX Runtime library configured: set LANGGRASP_ORT_DYLIB (scripts/fetch-onnxruntime.sh prints a path) or pass one explicitly"
    )]
    RuntimeNotConfigured,
    /// The ONNX Runtime library could not be loaded.
    #[error("cannot load the ONNX Runtime library {path}: {reason}")]
    RuntimeLoad {
        /// The library path.
        path: String,
        /// The loader's message.
        reason: String,
    },
    /// The model's inputs or outputs differ from what its config declares.
    #[error("model {model}: {reason}")]
    ModelInterface {
        /// The model file.
        model: String,
        /// What differs.
        reason: String,
    },
    /// The runtime failed to load or run the model.
    #[error("ONNX Runtime: {0}")]
    Runtime(String),
    /// The tokenizer could not be loaded or could not encode the prompt.
    #[error("tokenizer {path}: {reason}")]
    Tokenizer {
        /// The tokenizer file.
        path: String,
        /// What went wrong.
        reason: String,
    },
}

/// The component name used when wrapping a [`SegError`] into a core error.
pub const COMPONENT: &str = "langgrasp-seg";

impl From<SegError> for Error {
    fn from(e: SegError) -> Self {
        Error::backend(COMPONENT, e)
    }
}
