//! # langgrasp-seg
//!
//! 2-D (part) segmenters for langgrasp: a text query (object, optional part,
//! attributes) and an RGB-D frame in, instance masks out — the step the
//! LangGrasp paper fills with VLPart. Every segmenter implements
//! [`langgrasp_core::PartSegmenter`]: it returns every instance it finds,
//! best score first, and an empty vector when there is none.
//!
//! | segmenter | masks from |
//! |---|---|
//! | [`SimSegmenter`] | the frame's ground-truth label maps (simulated frames), with an optional seeded [`ErrorModel`] of a real segmenter |
//! | `OnnxTextSegmenter` (feature `onnx`) | a text-prompted network exported to ONNX (CLIPSeg-style), run by ONNX Runtime |
//! | [`MaskFileSegmenter`] | PNG masks made elsewhere (SAM, VLPart in Python, hand labelling): a folder named by label, or a label map + JSON legend |
//! | [`ColorSegmenter`] | HSV colour ranges and connected components, for real frames without a model |
//!
//! and combinators that wrap any segmenter:
//!
//! | combinator | does |
//! |---|---|
//! | [`AttributeSelect`] | ranks the instances by the plan's attributes (left/right, top/bottom shelf, nearest, largest, colour words) |
//! | [`PartByExclusion`] | when the part is not found, answers with the object less its other parts (from the catalogue), when those are found |
//! | [`PartFallback`] | when the part is not found, answers with the whole object, marked `part_fallback = true` |
//! | [`FirstNonEmpty`] | asks several segmenters in turn, the first that finds something answers |
//!
//! The building blocks are public too: [`morph`] (exact Euclidean distance
//! transform, disc erosion/dilation, hole filling, connected components) and
//! [`postprocess`] (network input tensors; logits to instances).
//!
//! Errors are [`SegError`], wrapped into [`langgrasp_core::Error::Backend`];
//! sizes, files and PNG decoding use core's typed variants.
//!
//! The `onnx` feature needs the ONNX Runtime library at run time only:
//! `export LANGGRASP_ORT_DYLIB="$(scripts/fetch-onnxruntime.sh)"`.

pub mod color;
pub mod error;
pub mod exclusion;
pub mod mask_file;
pub mod morph;
#[cfg(feature = "onnx")]
pub mod onnx;
pub mod postprocess;
pub mod select;
pub mod sim;

pub use color::{ColorSegmenter, HsvRange, NamedColor, Palette};
pub use error::SegError;
pub use exclusion::{ExclusionConfig, PartByExclusion};
pub use mask_file::{LegendEntry, MaskFileSegmenter, MissingLabel};
pub use morph::Connectivity;
#[cfg(feature = "onnx")]
pub use onnx::{OnnxTextConfig, OnnxTextSegmenter};
pub use select::{AttributeSelect, FirstNonEmpty, PartFallback};
pub use sim::{ErrorModel, SimSegmenter};
