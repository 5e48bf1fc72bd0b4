//! # langgrasp-sim
//!
//! The simulated world that lets every part of langgrasp run and be measured
//! with no robot, camera or GPU: the paper's two platforms (a desktop scene
//! and a cabinet scene, its Fig. 4) holding the 22 catalogue objects, seen by
//! a simulated RealSense D455 and acted on by an arm that judges grasps.
//!
//! - [`models`]: part-labelled models of every catalogue object from parry shapes.
//! - [`scene`]: reproducible table and cabinet scenes ([`SceneSpec`] →
//!   [`Scene::generate`]), saved to and loaded from JSON.
//! - [`world`]: [`SimWorld`], the scene's current state shared (as
//!   `Arc<SimWorld>`) by the camera and the arm; place targets and accessors.
//! - [`camera`]: [`SimCamera`], a ray-cast RGB-D camera ([`langgrasp_core::FrameSource`])
//!   with ground-truth instance and part labels and a stereo noise model.
//! - [`judge`]: [`SimWorld::judge_grasp`], the collision / contact / part /
//!   friction-cone judgement of a grasp, without changing the world.
//! - [`arm`]: [`SimArm`], a [`langgrasp_core::ArmBackend`] that grasps,
//!   places and hands over in the world, failing with core's typed
//!   [`langgrasp_core::ArmFailure`].
//! - [`mesh`]: PLY / OBJ export of the items, in the world or a camera frame.
//!
//! ```no_run
//! use langgrasp_core::{FrameSource, SceneKind};
//! use langgrasp_sim::{SceneSpec, SimArm, SimCamera, SimWorld};
//! use std::sync::Arc;
//!
//! let world = Arc::new(SimWorld::from_spec(&SceneSpec::new(SceneKind::Table, 7))?);
//! let camera = SimCamera::new(world.clone());
//! let arm = SimArm::new(world.clone());
//! let frame = camera.capture()?; // RGB, depth (mm), labels, camera_to_world
//! # let _ = (frame, arm);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

pub mod arm;
pub mod camera;
mod convert;
pub mod error;
pub mod judge;
pub mod mesh;
pub mod models;
mod overlap;
mod raycast;
pub mod scene;
pub mod world;

pub use arm::SimArm;
pub use camera::{NoiseModel, Render, SimCamera, default_camera_pose, look_at, save_frame};
pub use error::SimError;
pub use judge::{Contact, GraspJudgement, GraspOutcome};
pub use mesh::{Mesh, MeshFormat, MeshFrame};
pub use models::ObjectModel;
pub use scene::{Fixture, FixtureKind, Scene, SceneObject, SceneSpec};
pub use world::{
    HandoverRecord, HeldObject, ObjectState, ObjectStatus, PlaceRecord, PlaceTargets, SimWorld,
    WorldEvent,
};
