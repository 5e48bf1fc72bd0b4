//! # langgrasp-core
//!
//! The vocabulary every langgrasp crate speaks: cameras and RGB-D frames,
//! masks and point clouds, grasps (and their GraspNet-1Billion form), the
//! gripper model, the object catalogue, the task plan of `spec/plan.md`, the
//! five capability traits and the [`pipeline::LangGrasp`] pipeline that
//! composes them:
//!
//! | trait | the paper's module |
//! |---|---|
//! | [`IntentParser`] | perception & inference: scene + dialogue → plan |
//! | [`PartSegmenter`] | 2-D (part) segmentation (VLPart in the paper) |
//! | [`Localizer`] | point cloud localization (mask → dilation → deprojection) |
//! | [`GraspDetector`] | grasp pose detection (GSNet in the paper) |
//! | [`ArmBackend`] | execution on a robot arm |
//!
//! Every trait is object-safe, `Send + Sync`, and implemented for `Box<T>`
//! and `Arc<T>`. Reference implementations that are useful as they are live
//! in [`reference`](mod@reference): a parser that replays recorded replies and an arm that
//! records the commands it is sent.

pub mod arm;
pub mod calibration;
pub mod camera;
pub mod capture;
pub mod catalog;
pub mod cloud;
pub mod detect;
pub mod dialogue;
pub mod error;
pub mod grasp;
pub mod gripper;
pub mod intent;
pub mod jsonlines_arm;
pub mod labels;
pub mod localize;
pub mod mask;
pub mod pipeline;
pub(crate) mod placing;
pub mod plan;
pub mod reference;
pub mod segment;

pub use arm::{ArmBackend, ArmCommand, ArmFailure, ArmReport, Motion, SafetyViolation, Workspace};
pub use camera::{CameraInfo, CameraIntrinsics, DepthImage, RgbImage, RgbdFrame};
pub use capture::FrameSource;
pub use catalog::{Category, ObjectInfo, Place, SceneKind};
pub use cloud::PointCloud;
pub use detect::{GraspDetector, GraspIntent, GraspPurpose};
pub use dialogue::{Dialogue, ParserReply, Role, SceneContext, Turn};
pub use error::{BoxError, Error, Result, Stage};
pub use grasp::{Grasp, GraspTarget};
pub use gripper::{Gripper, GripperBox, GripperBoxes};
pub use intent::IntentParser;
pub use labels::{GroundTruth, InstanceLabel, PartLabel};
pub use localize::{Localization, Localizer};
pub use mask::{Mask, PixelBox};
pub use pipeline::{LangGrasp, LangGraspBuilder, PipelineConfig, PipelineEvent, TurnReason};
pub use plan::{Action, Destination, Plan, PlanErrors, PlanViolation, Step, Target};
pub use segment::{PartSegmenter, Segment, SegmentQuery};

/// Re-export of nalgebra, the math types of the public API.
pub use nalgebra;

/// Implements a `&self` trait for `Box<T>` and `Arc<T>` by forwarding.
#[doc(hidden)]
#[macro_export]
macro_rules! forward_impls {
    ($tr:ident { $(fn $m:ident(&self $(, $a:ident : $t:ty)*) -> $r:ty;)* }) => {
        impl<T: $tr + ?Sized> $tr for Box<T> {
            $(fn $m(&self $(, $a: $t)*) -> $r { (**self).$m($($a),*) })*
        }
        impl<T: $tr + ?Sized> $tr for std::sync::Arc<T> {
            $(fn $m(&self $(, $a: $t)*) -> $r { (**self).$m($($a),*) })*
        }
    };
}
