//! Grasp pose detection: region (+ context) and the step's intent in,
//! ranked 6-DoF grasps out.

use crate::error::Result;
use crate::grasp::Grasp;
use crate::localize::Localization;
use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

/// Why the item is being grasped (the plan step that follows the grasp).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum GraspPurpose {
    /// Pick up and hold.
    #[default]
    Pick,
    /// Pick up to place somewhere.
    Place,
    /// Pick up to hand to the user: the free part should face them.
    Handover,
}

/// The step's intent, in the frame of the clouds (the camera frame).
#[derive(Debug, Clone, PartialEq)]
pub struct GraspIntent {
    /// Object to grasp.
    pub object: String,
    /// Part to grasp, `None` for anywhere on the object.
    pub part: Option<String>,
    /// What follows the grasp.
    pub purpose: GraspPurpose,
    /// Unit vector against gravity.
    pub up: Vector3<f32>,
    /// Where the camera is (grasps are reachable from the camera side).
    pub camera_position: Point3<f32>,
    /// Where the user is, for handovers.
    pub user_position: Option<Point3<f32>>,
}

impl GraspIntent {
    /// An intent in a camera frame whose `-y` is up (a camera looking
    /// horizontally), for any part of `object`.
    pub fn pick(object: impl Into<String>) -> Self {
        GraspIntent {
            object: object.into(),
            part: None,
            purpose: GraspPurpose::Pick,
            up: -Vector3::y(),
            camera_position: Point3::origin(),
            user_position: None,
        }
    }
}

/// A 6-DoF parallel-jaw grasp detector.
///
/// Returns collision-free grasps on the target, best first, in the clouds'
/// frame; an empty vector means no grasp was found (an explicit result the
/// caller must handle, not an error).
pub trait GraspDetector: Send + Sync {
    /// A short name for logs.
    fn name(&self) -> &str;
    /// Detects grasps on `localization`'s target for `intent`.
    fn detect(&self, localization: &Localization, intent: &GraspIntent) -> Result<Vec<Grasp>>;
    /// Why [`GraspDetector::detect`] finds nothing for these inputs, in a
    /// sentence for the user (what was tried, what stopped it), when the
    /// detector can tell; called only after an empty detection, so it may
    /// run the detection again. The default says nothing.
    fn explain_empty(&self, localization: &Localization, intent: &GraspIntent) -> Option<String> {
        let _ = (localization, intent);
        None
    }
}

crate::forward_impls!(GraspDetector {
    fn name(&self) -> &str;
    fn detect(&self, localization: &Localization, intent: &GraspIntent) -> Result<Vec<Grasp>>;
    fn explain_empty(&self, localization: &Localization, intent: &GraspIntent) -> Option<String>;
});
