//! 2-D (part) segmentation: a text query and an RGB-D frame in, instance masks out.

use crate::camera::RgbdFrame;
use crate::error::Result;
use crate::mask::Mask;
use serde::{Deserialize, Serialize};

/// What to segment: an object, optionally one of its parts, and words that
/// tell instances apart.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SegmentQuery {
    /// Canonical object name.
    pub object: String,
    /// The part, or `None` for the whole object.
    pub part: Option<String>,
    /// Plan attributes ("red", "left", "on the top shelf").
    #[serde(default)]
    pub attributes: Vec<String>,
}

impl SegmentQuery {
    /// A whole-object query.
    pub fn object(name: impl Into<String>) -> Self {
        SegmentQuery {
            object: name.into(),
            part: None,
            attributes: Vec::new(),
        }
    }
    /// A part query.
    pub fn part(name: impl Into<String>, part: impl Into<String>) -> Self {
        SegmentQuery {
            object: name.into(),
            part: Some(part.into()),
            attributes: Vec::new(),
        }
    }
    /// The same query for the whole object.
    pub fn whole_object(&self) -> Self {
        SegmentQuery {
            part: None,
            ..self.clone()
        }
    }
}

/// One instance mask.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    /// The object label.
    pub object: String,
    /// The part this mask covers, `None` for the whole object.
    pub part: Option<String>,
    /// The mask, image-sized.
    pub mask: Mask,
    /// Confidence in 0..1.
    pub score: f32,
    /// True when a part was asked for but this is the whole object's mask
    /// because the part was not found.
    pub part_fallback: bool,
}

/// A 2-D (part) segmenter (the paper uses VLPart).
///
/// Returns every instance found, best score first; an empty vector when
/// there is none (not an error).
pub trait PartSegmenter: Send + Sync {
    /// A short name for logs.
    fn name(&self) -> &str;
    /// Segments `query` in `frame`.
    fn segment(&self, frame: &RgbdFrame, query: &SegmentQuery) -> Result<Vec<Segment>>;
}

crate::forward_impls!(PartSegmenter {
    fn name(&self) -> &str;
    fn segment(&self, frame: &RgbdFrame, query: &SegmentQuery) -> Result<Vec<Segment>>;
});
