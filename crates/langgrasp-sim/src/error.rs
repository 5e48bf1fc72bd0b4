//! The crate's error type.

/// Errors of the simulator. Converted into [`langgrasp_core::Error::Backend`]
/// (component `langgrasp-sim`) where a core trait returns them; downcast with
/// [`langgrasp_core::Error::downcast_backend`].
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum SimError {
    /// An object name that is not in the catalogue (`spec/objects.md`).
    #[error("unknown object '{name}' (not in the catalogue)")]
    UnknownObject {
        /// The name asked for.
        name: String,
    },
    /// More items than a scene may hold.
    #[error("{requested} items requested, a scene holds at most {max}")]
    TooManyItems {
        /// Items asked for.
        requested: usize,
        /// The limit.
        max: usize,
    },
    /// The items could not be placed without overlapping (the scene is impossible).
    #[error("only {placed} of {requested} items fit in the {kind} scene")]
    SceneDoesNotFit {
        /// Items asked for.
        requested: usize,
        /// Items that were placed before giving up.
        placed: usize,
        /// The scene kind.
        kind: &'static str,
    },
    /// A scene specification that contradicts itself.
    #[error("invalid scene spec: {reason}")]
    InvalidSpec {
        /// Why.
        reason: String,
    },
    /// A scene (loaded or built by hand) that is not physically valid.
    #[error("invalid scene: {reason}")]
    InvalidScene {
        /// Why.
        reason: String,
    },
    /// The camera sees no geometry at all (looking away from the scene).
    #[error("the camera sees nothing: no pixel hits the table, the cabinet or an object")]
    NothingInView,
    /// A camera pose or intrinsics the renderer cannot use.
    #[error("invalid camera: {reason}")]
    InvalidCamera {
        /// Why.
        reason: String,
    },
    /// An instance index that does not exist.
    #[error("no object instance {index} in the scene")]
    NoSuchInstance {
        /// The index asked for.
        index: usize,
    },
    /// JSON that could not be read or written.
    #[error("scene JSON: {reason}")]
    Json {
        /// The parser's message.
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
    /// The world's lock was poisoned by a panicking thread.
    #[error("the simulated world's lock is poisoned")]
    Poisoned,
    /// An error of a core type (intrinsics, images ...).
    #[error(transparent)]
    Core(#[from] langgrasp_core::Error),
}

impl From<SimError> for langgrasp_core::Error {
    fn from(e: SimError) -> Self {
        match e {
            SimError::Core(inner) => inner,
            other => langgrasp_core::Error::backend("langgrasp-sim", other),
        }
    }
}

pub(crate) fn io_err(path: &std::path::Path, source: std::io::Error) -> SimError {
    SimError::Io {
        path: path.display().to_string(),
        source,
    }
}
