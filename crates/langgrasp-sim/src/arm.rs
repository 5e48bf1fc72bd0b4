//! An [`ArmBackend`] that acts on the simulated world and judges each action.
//!
//! - **Grasp**: the grasp is judged ([`crate::judge`]); on success the item
//!   is attached to the gripper and lifted straight up by `lift_m` (the lift
//!   is checked in four steps: item and gripper must not hit anything, e.g.
//!   the shelf above). A container lifted so carries what lies in it
//!   ([`ObjectStatus::Carried`]: centred over its footprint, lowest point
//!   between its bottom and its rim, like a spoon lying across a bowl with
//!   its handle on the rim): it moves with it, settles with it when it is
//!   put down, and goes to the user with it.
//! - **Place**: the item moves with the gripper to the release pose (it must
//!   not be inside anything there), is released, levelled onto its nearest
//!   resting orientation and dropped straight down onto whatever is below:
//!   the table, a shelf, or a container (recorded in a [`PlaceRecord`]).
//! - **Handover**: the item moves to the handover pose; the part pointing
//!   toward the user is recorded ([`HandoverRecord`]) and the item leaves
//!   the scene.
//! - **Open** drops a held item where it is; **Stop** does nothing.
//!
//! Every command is first checked with [`Workspace::check_command`].
//! Failures are [`Error::ArmFailed`] with core's [`ArmFailure`].

use crate::convert;
use crate::judge::{self, GraspOutcome};
use crate::world::{
    BodyKind, Geometry, HandoverRecord, HeldObject, ObjectStatus, PlaceRecord, SimWorld,
    WorldEvent, WorldState, first_box_intersection, first_intersection, inside, over_footprint,
    rests_in, settle,
};
use langgrasp_core::{
    ArmBackend, ArmCommand, ArmFailure, ArmReport, Error, Gripper, Result, Workspace,
};
use nalgebra::{Isometry3, Point3, Translation3, Vector3};
use std::sync::Arc;

/// The simulated arm. Shares its [`SimWorld`] with the camera.
#[derive(Debug, Clone)]
pub struct SimArm {
    world: Arc<SimWorld>,
    workspace: Workspace,
    mu: f32,
}

fn failed(action: &str, failure: ArmFailure) -> Error {
    Error::ArmFailed {
        action: action.into(),
        failure,
    }
}

/// First body touched by the gripper boxes at `pose` (opening `width_m`,
/// depth `depth_m`), skipping the held item.
fn gripper_hits(
    geo: &Geometry,
    gripper: &Gripper,
    pose: &Isometry3<f32>,
    width_m: f32,
    depth_m: f32,
    skip: usize,
) -> Option<String> {
    let b = gripper.boxes(width_m.min(gripper.max_opening_m), depth_m);
    for bx in [b.left_finger, b.right_finger, b.palm] {
        let p = convert::pose(&(pose * Translation3::from(bx.center.coords)));
        if let Some(i) = first_box_intersection(geo, &p, convert::vec(&bx.half_extents), Some(skip))
        {
            return Some(geo.bodies[i].name.clone());
        }
    }
    None
}

impl SimArm {
    /// An arm on `world` with the default workspace and μ = 0.5.
    pub fn new(world: Arc<SimWorld>) -> Self {
        SimArm {
            world,
            workspace: Workspace::default(),
            mu: judge::DEFAULT_MU,
        }
    }
    /// Uses another workspace.
    pub fn with_workspace(mut self, workspace: Workspace) -> Self {
        self.workspace = workspace;
        self
    }
    /// Uses another friction coefficient.
    pub fn with_mu(mut self, mu: f32) -> Self {
        self.mu = mu;
        self
    }
    /// The friction coefficient.
    pub fn mu(&self) -> f32 {
        self.mu
    }
    /// The world.
    pub fn world(&self) -> &Arc<SimWorld> {
        &self.world
    }

    fn grasp(
        &self,
        s: &mut WorldState,
        grasp: &langgrasp_core::Grasp,
        lift_m: f32,
        force_n: f32,
    ) -> Result<ArmReport> {
        if let Some(h) = &s.held {
            return Err(failed(
                "grasp",
                ArmFailure::Unreachable {
                    reason: format!("the gripper already holds the {}", h.name),
                },
            ));
        }
        let gripper = self.world.gripper();
        let geo = s.geometry();
        let j = judge::judge(
            &geo,
            &gripper,
            grasp,
            grasp.target.as_ref(),
            self.mu,
            force_n,
        );
        let GraspOutcome::Success = j.outcome else {
            return Err(failed(
                "grasp",
                j.failure().cloned().unwrap_or(ArmFailure::MissedTarget),
            ));
        };
        let Some(k) = j.instance.filter(|&k| k < s.models.len()) else {
            return Err(failed("grasp", ArmFailure::MissedTarget));
        };
        let model = s.models[k].clone();
        let oig = grasp.pose.inverse() * s.scene.objects[k].pose;
        let shape: &dyn parry3d::shape::Shape = &*model.compound;
        // what lies in a container lifted with it rises with it
        let contents: Vec<(usize, Isometry3<f32>)> = if model.info().accepts_items {
            let host = geo
                .bodies
                .iter()
                .find(|b| matches!(b.kind, BodyKind::Object(h) if h == k));
            (0..s.models.len())
                .filter(|&j| j != k && s.status[j] == ObjectStatus::InScene)
                .filter(|&j| {
                    let (lo, hi) = s.models[j].aabb_m(&s.scene.objects[j].pose);
                    host.is_some_and(|b| rests_in(b, &lo, &hi))
                })
                .map(|j| (j, grasp.pose.inverse() * s.scene.objects[j].pose))
                .collect()
        } else {
            Vec::new()
        };
        let geo = if contents.is_empty() {
            geo
        } else {
            for (j, _) in &contents {
                s.status[*j] = ObjectStatus::Carried;
            }
            s.touch();
            s.geometry()
        };
        let restore = |s: &mut WorldState| {
            for (j, _) in &contents {
                s.status[*j] = ObjectStatus::InScene;
            }
            s.touch();
        };
        for step in 1..=4 {
            let g = Isometry3::from_parts(
                Translation3::from(
                    grasp.pose.translation.vector + Vector3::z() * (lift_m * step as f32 / 4.0),
                ),
                grasp.pose.rotation,
            );
            let obj = convert::pose(&(g * oig));
            if let Some(i) = first_intersection(&geo, &obj, shape, Some(k)) {
                restore(s);
                return Err(failed(
                    "grasp",
                    ArmFailure::Collision {
                        with: geo.bodies[i].name.clone(),
                    },
                ));
            }
            if let Some(with) = gripper_hits(&geo, &gripper, &g, grasp.width_m, grasp.depth_m, k) {
                restore(s);
                return Err(failed("grasp", ArmFailure::Collision { with }));
            }
        }
        let lifted = Isometry3::from_parts(
            Translation3::from(grasp.pose.translation.vector + Vector3::z() * lift_m),
            grasp.pose.rotation,
        );
        let part = j.part.clone().unwrap_or_default();
        s.scene.objects[k].pose = lifted * oig;
        for (j, rel) in &contents {
            s.scene.objects[*j].pose = lifted * rel;
        }
        s.status[k] = ObjectStatus::Held;
        s.held = Some(HeldObject {
            instance: k,
            name: model.name().to_string(),
            part: part.clone(),
            gripper_pose: lifted,
            object_in_gripper: oig,
            depth_m: grasp.depth_m,
            contents: contents.clone(),
        });
        s.events.push(WorldEvent::Grasped {
            instance: k,
            object: model.name().to_string(),
            part: part.clone(),
        });
        s.touch();
        Ok(ArmReport {
            holding: Some(model.name().to_string()),
            gripper_width_m: j.contact_width_m,
            message: format!(
                "grasped the {} by its {part} and lifted it {:.2} m",
                model.name(),
                lift_m
            ),
        })
    }

    /// Moves the held item with the gripper to `pose`, checking it is free there.
    fn carry(
        &self,
        s: &mut WorldState,
        action: &str,
        pose: &Isometry3<f32>,
    ) -> Result<(HeldObject, Isometry3<f32>)> {
        let Some(held) = s.held.clone() else {
            return Err(failed(action, ArmFailure::NothingHeld));
        };
        let k = held.instance;
        let obj = pose * held.object_in_gripper;
        let geo = s.geometry();
        let model = s.models[k].clone();
        let shape: &dyn parry3d::shape::Shape = &*model.compound;
        if let Some(i) = first_intersection(&geo, &convert::pose(&obj), shape, Some(k)) {
            return Err(failed(
                action,
                ArmFailure::Collision {
                    with: geo.bodies[i].name.clone(),
                },
            ));
        }
        s.scene.objects[k].pose = obj;
        for (j, rel) in &held.contents {
            s.scene.objects[*j].pose = pose * rel;
        }
        if let Some(h) = &mut s.held {
            h.gripper_pose = *pose;
        }
        s.touch();
        Ok((held, obj))
    }

    /// Releases the held item at its current pose and lets it settle.
    fn release(&self, s: &mut WorldState, action: &str) -> Result<ArmReport> {
        let Some(held) = s.held.clone() else {
            return Err(failed(action, ArmFailure::NothingHeld));
        };
        let k = held.instance;
        let geo = s.geometry();
        let model = s.models[k].clone();
        let (pose, support) = settle(&geo, &model, k, &s.scene.objects[k].pose)
            .map_err(|reason| failed(action, ArmFailure::Unreachable { reason }))?;
        let body = &geo.bodies[support];
        let (lo, hi) = model.aabb_m(&pose);
        let mid = nalgebra::center(&lo, &hi);
        let container = match body.kind {
            BodyKind::Object(c) if s.models[c].info().accepts_items && inside(body, &mid) => {
                Some(body.name.clone())
            }
            // Resting on an item that is itself in a container (a marker on
            // the pen already in the mug): in that container too, when its
            // centre is over the container's footprint.
            BodyKind::Object(c) => s
                .events
                .iter()
                .rev()
                .find_map(|e| match e {
                    WorldEvent::Placed(p) if p.instance == c => {
                        Some(p.inside.clone().unwrap_or_else(|| p.support.clone()))
                    }
                    _ => None,
                })
                .filter(|host| {
                    geo.bodies.iter().any(|b| {
                        matches!(b.kind, BodyKind::Object(h) if s.models[h].info().accepts_items)
                            && b.name == *host
                            && over_footprint(b, &mid)
                    })
                }),
            _ => None,
        };
        let record = PlaceRecord {
            instance: k,
            object: model.name().to_string(),
            support: body.name.clone(),
            inside: container.clone(),
            pose,
        };
        // the contents settle with their container
        let moved = pose * s.scene.objects[k].pose.inverse();
        for (j, _) in &held.contents {
            s.scene.objects[*j].pose = moved * s.scene.objects[*j].pose;
            s.status[*j] = ObjectStatus::InScene;
        }
        s.scene.objects[k].pose = pose;
        s.status[k] = ObjectStatus::InScene;
        s.held = None;
        s.events.push(WorldEvent::Placed(record));
        s.touch();
        let wher = match &container {
            Some(c) => format!("in the {c}"),
            None => format!("on the {}", body.name),
        };
        Ok(ArmReport {
            holding: None,
            gripper_width_m: None,
            message: format!("placed the {} {wher}", model.name()),
        })
    }

    fn handover(
        &self,
        s: &mut WorldState,
        pose: &Isometry3<f32>,
        user: &Point3<f32>,
    ) -> Result<ArmReport> {
        let (held, obj) = self.carry(s, "handover", pose)?;
        let k = held.instance;
        let model = s.models[k].clone();
        let toward = (user - Point3::from(pose.translation.vector))
            .try_normalize(1e-6)
            .unwrap_or_else(Vector3::x);
        let grip = Point3::from(pose.translation.vector);
        let mut best = (f32::NEG_INFINITY, model.parts()[0]);
        for (c, name) in model.part_centroids().iter().zip(model.parts()) {
            let d = (obj * c - grip).dot(&toward);
            if d > best.0 {
                best = (d, name);
            }
        }
        let record = HandoverRecord {
            instance: k,
            object: model.name().to_string(),
            grasped_part: held.part.clone(),
            part_toward_user: best.1.to_string(),
            user_position: *user,
            pose: obj,
        };
        s.status[k] = ObjectStatus::WithUser;
        for (j, _) in &held.contents {
            s.status[*j] = ObjectStatus::WithUser;
        }
        s.held = None;
        s.events.push(WorldEvent::HandedOver(record));
        s.touch();
        Ok(ArmReport {
            holding: None,
            gripper_width_m: None,
            message: format!(
                "handed over the {} held by its {}: the {} points to the user",
                model.name(),
                held.part,
                best.1
            ),
        })
    }
}

impl ArmBackend for SimArm {
    fn name(&self) -> &str {
        "sim"
    }
    fn workspace(&self) -> Workspace {
        self.workspace
    }
    fn execute(&self, command: &ArmCommand) -> Result<ArmReport> {
        self.workspace.check_command(command)?;
        let mut s = self.world.lock();
        match command {
            ArmCommand::Grasp {
                grasp,
                lift_m,
                motion,
            } => self.grasp(&mut s, grasp, *lift_m, motion.force_n),
            ArmCommand::Place { pose, .. } => {
                self.carry(&mut s, "place", pose)?;
                self.release(&mut s, "place")
            }
            ArmCommand::Handover {
                pose,
                user_position,
                ..
            } => self.handover(&mut s, pose, user_position),
            ArmCommand::Open => {
                if s.held.is_some() {
                    self.release(&mut s, "open")
                } else {
                    Ok(ArmReport {
                        holding: None,
                        gripper_width_m: None,
                        message: "opened (nothing held)".into(),
                    })
                }
            }
            ArmCommand::Stop => Ok(ArmReport {
                holding: s.held.as_ref().map(|h| h.name.clone()),
                gripper_width_m: None,
                message: "stopped".into(),
            }),
            _ => Err(failed(
                command.name(),
                ArmFailure::Driver {
                    reason: "command not supported by the simulator".into(),
                },
            )),
        }
    }
    fn stop(&self) -> Result<()> {
        Ok(())
    }
}
