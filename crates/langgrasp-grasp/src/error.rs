//! The one error type of `langgrasp-grasp`.

use langgrasp_core::Error as CoreError;

/// Errors of the grasp detectors and the GraspNet interop.
///
/// Converts into [`langgrasp_core::Error`]: invalid inputs become
/// [`CoreError::InvalidInput`], everything else is kept as the source of
/// [`CoreError::Backend`] (component `langgrasp-grasp`) so a caller can
/// downcast it.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum GraspError {
    /// A configuration value outside its domain.
    #[error("invalid configuration {name}: {reason}")]
    InvalidConfig {
        /// The field.
        name: &'static str,
        /// Why it is refused.
        reason: String,
    },
    /// An input (cloud, intent, target indices) that cannot be used.
    #[error("invalid {what}: {reason}")]
    InvalidInput {
        /// Which input.
        what: &'static str,
        /// Why.
        reason: String,
    },
    /// A point-cloud kernel failed.
    #[error("point cloud processing: {0}")]
    Pcl(#[from] langgrasp_pcl::PclError),
    /// A `.npy` file or buffer that is not a GraspNet grasp array.
    #[error("npy: {reason}")]
    Npy {
        /// What is wrong with the data.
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
    /// A GraspNet row that does not decode into a grasp.
    #[error("graspnet row {row}: {reason}")]
    BadRow {
        /// Row index in the array.
        row: usize,
        /// Why it was refused.
        reason: String,
    },
    /// The ONNX Runtime shared library could not be loaded or initialised.
    #[error("onnx runtime: {reason}")]
    Runtime {
        /// The loader's message.
        reason: String,
    },
    /// The ONNX model could not be loaded or run.
    #[error("onnx model: {reason}")]
    Model {
        /// What went wrong.
        reason: String,
    },
    /// A model input or output whose shape or element type is not the
    /// documented interface.
    #[error("onnx model {tensor}: shape {got:?}, expected {expected}")]
    Shape {
        /// The tensor name.
        tensor: String,
        /// The shape found (`-1` for a dynamic dimension).
        got: Vec<i64>,
        /// The shape (and type) expected, in words.
        expected: String,
    },
}

impl GraspError {
    pub(crate) fn config(name: &'static str, reason: impl Into<String>) -> Self {
        GraspError::InvalidConfig {
            name,
            reason: reason.into(),
        }
    }
    pub(crate) fn input(what: &'static str, reason: impl Into<String>) -> Self {
        GraspError::InvalidInput {
            what,
            reason: reason.into(),
        }
    }
    pub(crate) fn npy(reason: impl Into<String>) -> Self {
        GraspError::Npy {
            reason: reason.into(),
        }
    }
}

impl From<GraspError> for CoreError {
    fn from(e: GraspError) -> Self {
        match e {
            GraspError::InvalidInput { what, reason } => CoreError::invalid(what, reason),
            GraspError::Io { path, source } => CoreError::Io { path, source },
            other => CoreError::backend("langgrasp-grasp", other),
        }
    }
}
