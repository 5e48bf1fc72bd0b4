//! # langgrasp-grasp
//!
//! 6-DoF parallel-jaw grasp detection for langgrasp (the paper's grasp pose
//! detection module), CPU first:
//!
//! - [`AntipodalGraspDetector`] (the default [`langgrasp_core::GraspDetector`]):
//!   geometric antipodal sampling on the region cloud, full swept-gripper
//!   collision checks against the context with uniform grids, scoring, NMS and
//!   task-aware selection ([`select`]); [`AntipodalGraspDetector::detect_with_report`]
//!   also says what it tried and why it gave up what it did ([`report`]);
//! - `OnnxGraspDetector` (cargo feature `onnx`): a generic adapter for an
//!   exported grasp network with GraspNet-format outputs, post-processed by
//!   the same collision filter and NMS;
//! - [`npy`]: graspnetAPI `.npy` interop (17-column grasp arrays).
//!
//! All grasps follow the frame convention of [`langgrasp_core::grasp`].

pub mod antipodal;
pub mod collision;
pub mod error;
mod freespace;
mod near;
pub mod nms;
pub mod npy;
#[cfg(feature = "onnx")]
pub mod onnx;
mod post;
pub mod report;
pub mod select;
mod support;
mod walls;

pub use antipodal::{AntipodalConfig, AntipodalGraspDetector, ScoreWeights};
pub use collision::{CollisionChecker, collides_linear, collision_boxes};
pub use error::GraspError;
pub use nms::{grasp_angle, is_duplicate, nms};
pub use npy::{
    GraspNetRow, decode_graspnet_npy, encode_graspnet_npy, load_graspnet_npy, save_graspnet_npy,
};
#[cfg(feature = "onnx")]
pub use onnx::{OnnxConfig, OnnxGraspDetector};
pub use report::{DetectionReport, Rejection};
pub use select::{TaskConfig, task_term};

/// A deterministic draw uniform in `[0, 1)` for tests (a 32-bit LCG seeded
/// with `seed`).
#[cfg(test)]
pub(crate) fn test_uniform(seed: u32) -> impl FnMut() -> f32 {
    let mut k = seed;
    move || {
        k = k.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        (k >> 8) as f32 / (1u32 << 24) as f32
    }
}
