//! The one error type of `langgrasp-pcl`.

use langgrasp_core::Error as CoreError;

/// Errors of the localization kernels and the point-cloud tools.
///
/// Converts into [`langgrasp_core::Error`]: size mismatches and bad
/// intrinsics become core's typed variants, everything else is kept as the
/// source of [`langgrasp_core::Error::Backend`] (component `langgrasp-pcl`)
/// so a caller can downcast it.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum PclError {
    /// A structuring element of size 0, even size, or larger than
    /// [`crate::morph::MAX_KERNEL_SIZE`].
    #[error("invalid structuring element size {size}: {reason}")]
    InvalidKernel {
        /// The requested size (width = height) in pixels.
        size: u32,
        /// Why it is refused.
        reason: &'static str,
    },
    /// A numeric parameter outside its domain (NaN, negative, zero ...).
    #[error("invalid parameter {name}: {reason}")]
    InvalidParameter {
        /// The parameter's name.
        name: &'static str,
        /// Why it is invalid.
        reason: String,
    },
    /// Two inputs that must have the same size do not.
    #[error(
        "size mismatch: {what} is {got_width}x{got_height}, expected {expected_width}x{expected_height}"
    )]
    SizeMismatch {
        /// Which input.
        what: &'static str,
        /// Expected width in pixels.
        expected_width: u32,
        /// Expected height in pixels.
        expected_height: u32,
        /// Actual width in pixels.
        got_width: u32,
        /// Actual height in pixels.
        got_height: u32,
    },
    /// Camera intrinsics that cannot be used for deprojection.
    #[error("invalid camera intrinsics: {reason}")]
    InvalidIntrinsics {
        /// What is wrong.
        reason: String,
    },
    /// A point cloud whose channels disagree in length or whose points are
    /// not finite.
    #[error("invalid point cloud: {reason}")]
    InvalidCloud {
        /// What is wrong.
        reason: String,
    },
    /// An operation that needs points was given an empty cloud (or too few
    /// points, e.g. a plane fit with fewer than 3).
    #[error("{what} needs at least {needed} points, got {got}")]
    TooFewPoints {
        /// The operation.
        what: &'static str,
        /// How many it needs.
        needed: usize,
        /// How many it got.
        got: usize,
    },
    /// A PLY file that is malformed, truncated, lies about its counts or
    /// uses properties this reader does not support.
    #[error("PLY {path}: {reason}")]
    Ply {
        /// The file (or `<memory>`).
        path: String,
        /// What is wrong, with the line or byte offset where known.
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
}

impl PclError {
    pub(crate) fn param(name: &'static str, reason: impl Into<String>) -> Self {
        PclError::InvalidParameter {
            name,
            reason: reason.into(),
        }
    }
}

impl From<PclError> for CoreError {
    fn from(e: PclError) -> Self {
        match e {
            PclError::SizeMismatch {
                what,
                expected_width,
                expected_height,
                got_width,
                got_height,
            } => CoreError::SizeMismatch {
                what: what.into(),
                expected_width,
                expected_height,
                got_width,
                got_height,
            },
            PclError::InvalidIntrinsics { reason } => CoreError::InvalidIntrinsics { reason },
            other => CoreError::backend("langgrasp-pcl", other),
        }
    }
}

/// Checks that a cloud's channels have one entry per point and its points
/// are finite.
pub(crate) fn check_cloud(cloud: &langgrasp_core::PointCloud) -> Result<(), PclError> {
    cloud.validate().map_err(|e| PclError::InvalidCloud {
        reason: match e {
            CoreError::InvalidInput { reason, .. } => reason,
            other => other.to_string(),
        },
    })
}
