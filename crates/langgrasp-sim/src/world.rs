//! The simulated world: a scene's current state (poses, what the gripper
//! holds, what was placed or handed over), shared by the camera and the arm.

use crate::convert;
use crate::error::SimError;
use crate::models::ObjectModel;
use crate::scene::{self, FixtureKind, Scene, SceneSpec};
use langgrasp_core::labels::{InstanceLabel, PartLabel};
use langgrasp_core::{Gripper, SceneContext, SceneKind};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use parry3d::bounding_volume::{Aabb, BoundingVolume};
use parry3d::math::{Pose, Vector};
use parry3d::shape::{Compound, Cuboid, SharedShape};
use serde::{Deserialize, Serialize};
use std::sync::{Arc, Mutex, MutexGuard};

/// Where an item of the scene is now.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ObjectStatus {
    /// Resting in the scene.
    InScene,
    /// In the gripper.
    Held,
    /// Handed over: with the user, out of the scene.
    WithUser,
    /// Inside the held item (an apple in a basket lifted by its handle):
    /// it moves with it, and is out of the collision geometry meanwhile.
    Carried,
}

/// One item and its current state.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ObjectState {
    /// Index into the scene's objects (0-based; the label-map instance id is `instance + 1`).
    pub instance: usize,
    /// Canonical name.
    pub name: String,
    /// Model frame to world frame, now.
    pub pose: Isometry3<f32>,
    /// Where it is.
    pub status: ObjectStatus,
}

/// What the gripper holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HeldObject {
    /// Instance index.
    pub instance: usize,
    /// Canonical name.
    pub name: String,
    /// The part the fingers hold.
    pub part: String,
    /// The gripper pose now (world, grasp-frame convention of `langgrasp_core::grasp`).
    pub gripper_pose: Isometry3<f32>,
    /// Object model frame in the gripper frame (constant while held).
    pub object_in_gripper: Isometry3<f32>,
    /// Finger depth of the grasp.
    pub depth_m: f32,
    /// Items inside the held one that move with it ([`ObjectStatus::Carried`]):
    /// instance and model frame in the gripper frame.
    #[serde(default)]
    pub contents: Vec<(usize, Isometry3<f32>)>,
}

/// Where a placed (or dropped) item came to rest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlaceRecord {
    /// Instance index.
    pub instance: usize,
    /// Canonical name.
    pub object: String,
    /// What it rests on: `table`, `shelf`, or an object name.
    pub support: String,
    /// The container it is in, when it came to rest inside one (its
    /// centre inside the container's footprint and below its rim).
    pub inside: Option<String>,
    /// Its pose after settling.
    pub pose: Isometry3<f32>,
}

/// A finished handover.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HandoverRecord {
    /// Instance index.
    pub instance: usize,
    /// Canonical name.
    pub object: String,
    /// The part held by the gripper.
    pub grasped_part: String,
    /// The part that points toward the user: the one whose centroid lies
    /// farthest along the direction from the grasp centre to the user.
    pub part_toward_user: String,
    /// Where the user was.
    pub user_position: Point3<f32>,
    /// The item's pose at the handover.
    pub pose: Isometry3<f32>,
}

/// What happened in the world, in order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "event")]
#[non_exhaustive]
pub enum WorldEvent {
    /// An item was grasped and lifted.
    Grasped {
        /// Instance index.
        instance: usize,
        /// Canonical name.
        object: String,
        /// Part held.
        part: String,
    },
    /// An item was placed (or dropped) and settled.
    Placed(PlaceRecord),
    /// An item was handed to the user.
    HandedOver(HandoverRecord),
}

/// World points for the places a `place` / `handover` step may name.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PlaceTargets {
    /// A free spot on the table top (`z` = table height): the point of the
    /// table region farthest from every item.
    pub table: Point3<f32>,
    /// The centre of the cabinet's free middle shelf (`z` = its top), in a cabinet scene.
    pub cabinet: Option<Point3<f32>>,
    /// Where the user stands (hand height).
    pub user: Point3<f32>,
    /// Containers in the scene: `(instance, name, centre of the opening at rim height)`.
    pub containers: Vec<(usize, String, Point3<f32>)>,
}

impl PlaceTargets {
    /// The point for a destination name: `table`, `cabinet`, `user`, or a
    /// container's canonical name (the first instance).
    pub fn get(&self, destination: &str) -> Option<Point3<f32>> {
        match destination {
            "table" => Some(self.table),
            "cabinet" => self.cabinet,
            "user" => Some(self.user),
            name => self.containers.iter().find(|c| c.1 == name).map(|c| c.2),
        }
    }
}

/// The user's position (hand height) beside the table, world frame.
pub const USER_POSITION_M: [f32; 3] = [0.30, -0.70, 0.35];

// ------------------------------------------------------------ geometry

/// What a body of the geometry snapshot is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum BodyKind {
    Fixture(FixtureKind),
    Object(usize),
}

pub(crate) struct Body {
    pub kind: BodyKind,
    pub name: String,
    /// Shape frame to world.
    pub pose: Pose,
    pub shape: SharedShape,
    /// For objects: the model (its compound is `shape`).
    pub model: Option<Arc<ObjectModel>>,
    /// World bounds.
    pub aabb: Aabb,
}

/// Label and colour of one piece of the flattened scene.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PieceInfo {
    pub instance_id: u16,
    pub part_id: u16,
    pub color: [u8; 3],
}

/// An immutable snapshot of the world's geometry.
pub(crate) struct Geometry {
    pub bodies: Vec<Body>,
    /// Every piece of every visible body, world frame (one BVH for ray casting).
    pub all: Compound,
    pub pieces: Vec<PieceInfo>,
    pub instances: Vec<InstanceLabel>,
    pub parts: Vec<PartLabel>,
}

pub(crate) struct WorldState {
    pub scene: Scene,
    pub models: Vec<Arc<ObjectModel>>,
    pub status: Vec<ObjectStatus>,
    pub held: Option<HeldObject>,
    pub events: Vec<WorldEvent>,
    cache: Option<Arc<Geometry>>,
}

impl WorldState {
    /// Marks the geometry as changed.
    pub fn touch(&mut self) {
        self.cache = None;
    }

    pub fn geometry(&mut self) -> Arc<Geometry> {
        if let Some(g) = &self.cache {
            return g.clone();
        }
        let g = Arc::new(self.build_geometry());
        self.cache = Some(g.clone());
        g
    }

    fn build_geometry(&self) -> Geometry {
        let mut bodies = Vec::new();
        let mut flat: Vec<(Pose, SharedShape)> = Vec::new();
        let mut pieces = Vec::new();
        for f in scene::fixtures(self.scene.kind) {
            let shape = SharedShape::new(Cuboid::new(convert::vec(&f.half_extents)));
            let pose = Pose::from_translation(convert::pt(&f.center));
            let aabb = shape.compute_aabb(&pose);
            flat.push((pose, shape.clone()));
            pieces.push(PieceInfo {
                instance_id: 0,
                part_id: 0,
                color: f.color,
            });
            bodies.push(Body {
                kind: BodyKind::Fixture(f.kind),
                name: f.kind.as_str().to_string(),
                pose,
                shape,
                model: None,
                aabb,
            });
        }
        let mut instances = Vec::new();
        let mut parts = Vec::new();
        for (k, (o, m)) in self.scene.objects.iter().zip(&self.models).enumerate() {
            instances.push(InstanceLabel {
                object: o.name.clone(),
            });
            let base = parts.len() as u16;
            for p in m.parts() {
                parts.push(PartLabel {
                    instance: (k + 1) as u16,
                    part: (*p).to_string(),
                });
            }
            if matches!(
                self.status[k],
                ObjectStatus::WithUser | ObjectStatus::Carried
            ) {
                continue;
            }
            let pose = convert::pose(&o.pose);
            for piece in &m.pieces {
                flat.push((pose * piece.pose, piece.shape.clone()));
                pieces.push(PieceInfo {
                    instance_id: (k + 1) as u16,
                    part_id: base + piece.part as u16 + 1,
                    color: piece.color,
                });
            }
            let shape = SharedShape(m.compound.clone());
            let aabb = shape.compute_aabb(&pose);
            bodies.push(Body {
                kind: BodyKind::Object(k),
                name: o.name.clone(),
                pose,
                shape,
                model: Some(m.clone()),
                aabb,
            });
        }
        Geometry {
            bodies,
            all: Compound::new(flat),
            pieces,
            instances,
            parts,
        }
    }
}

/// The simulated world. `Send + Sync`; share it as `Arc<SimWorld>` between
/// a [`crate::SimCamera`] and a [`crate::SimArm`]: the camera renders the
/// current state, the arm changes it.
pub struct SimWorld {
    state: Mutex<WorldState>,
    gripper: Gripper,
}

impl std::fmt::Debug for SimWorld {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let s = self.lock();
        f.debug_struct("SimWorld")
            .field("kind", &s.scene.kind)
            .field("objects", &s.scene.object_names())
            .field("held", &s.held.as_ref().map(|h| h.name.clone()))
            .finish()
    }
}

impl SimWorld {
    /// A world holding `scene` (validated first), with the default gripper.
    pub fn new(scene: Scene) -> Result<Self, SimError> {
        scene.validate()?;
        let models = scene
            .objects
            .iter()
            .map(|o| ObjectModel::new(&o.name).map(Arc::new))
            .collect::<Result<Vec<_>, _>>()?;
        let n = models.len();
        Ok(SimWorld {
            state: Mutex::new(WorldState {
                scene,
                models,
                status: vec![ObjectStatus::InScene; n],
                held: None,
                events: Vec::new(),
                cache: None,
            }),
            gripper: Gripper::default(),
        })
    }

    /// Generates the scene of `spec` and wraps it.
    pub fn from_spec(spec: &SceneSpec) -> Result<Self, SimError> {
        Self::new(Scene::generate(spec)?)
    }

    /// Uses another gripper model (checked with [`Gripper::validate`]).
    pub fn with_gripper(mut self, gripper: Gripper) -> Result<Self, SimError> {
        gripper.validate()?;
        self.gripper = gripper;
        Ok(self)
    }

    /// The gripper model.
    pub fn gripper(&self) -> Gripper {
        self.gripper
    }

    pub(crate) fn lock(&self) -> MutexGuard<'_, WorldState> {
        // The state is only changed in whole steps, so a poisoned lock still holds a consistent world.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    pub(crate) fn geometry(&self) -> Arc<Geometry> {
        self.lock().geometry()
    }

    /// The platform.
    pub fn kind(&self) -> SceneKind {
        self.lock().scene.kind
    }

    /// The scene with every item's current pose (items with the user keep
    /// the pose of the handover).
    pub fn scene(&self) -> Scene {
        self.lock().scene.clone()
    }

    /// Every item and its state, in instance order.
    pub fn objects(&self) -> Vec<ObjectState> {
        let s = self.lock();
        s.scene
            .objects
            .iter()
            .enumerate()
            .map(|(k, o)| ObjectState {
                instance: k,
                name: o.name.clone(),
                pose: o.pose,
                status: s.status[k],
            })
            .collect()
    }

    /// One item by instance index.
    pub fn object(&self, instance: usize) -> Result<ObjectState, SimError> {
        self.objects()
            .into_iter()
            .nth(instance)
            .ok_or(SimError::NoSuchInstance { index: instance })
    }

    /// The items with this canonical name.
    pub fn find(&self, name: &str) -> Vec<ObjectState> {
        self.objects()
            .into_iter()
            .filter(|o| o.name == name)
            .collect()
    }

    /// The model of an item.
    pub fn model(&self, instance: usize) -> Result<Arc<ObjectModel>, SimError> {
        self.lock()
            .models
            .get(instance)
            .cloned()
            .ok_or(SimError::NoSuchInstance { index: instance })
    }

    /// What the gripper holds.
    pub fn held(&self) -> Option<HeldObject> {
        self.lock().held.clone()
    }

    /// Grasps, places and handovers so far.
    pub fn events(&self) -> Vec<WorldEvent> {
        self.lock().events.clone()
    }

    /// The scene as an intent parser sees it (names of the items in the scene).
    pub fn scene_context(&self) -> SceneContext {
        let s = self.lock();
        let mut names: Vec<String> = Vec::new();
        for (k, o) in s.scene.objects.iter().enumerate() {
            if s.status[k] != ObjectStatus::WithUser && !names.contains(&o.name) {
                names.push(o.name.clone());
            }
        }
        SceneContext::from_objects(names, Some(s.scene.kind))
    }

    /// Distance from a world point to an item's surface (0 inside), metres.
    pub fn distance_to_object_m(&self, instance: usize, p: &Point3<f32>) -> Result<f32, SimError> {
        let o = self.object(instance)?;
        let m = self.model(instance)?;
        Ok(m.distance_to_point_m(&(o.pose.inverse() * p)))
    }

    /// World points of the places (see [`PlaceTargets`]).
    pub fn place_targets(&self) -> PlaceTargets {
        let s = self.lock();
        let boxes: Vec<(Point3<f32>, Point3<f32>)> = s
            .scene
            .objects
            .iter()
            .zip(&s.models)
            .zip(&s.status)
            .filter(|(_, st)| **st == ObjectStatus::InScene)
            .map(|((o, m), _)| m.aabb_m(&o.pose))
            .filter(|(lo, _)| lo.z < 0.05)
            .collect();
        let mut best = (f32::NEG_INFINITY, Point3::new(0.25, 0.0, 0.0));
        let ([x0, x1], ymax) = scene::TABLE_REGION_M;
        let (margin, step) = (0.06f32, 0.01f32);
        let (mut x, mut n) = (x0 + margin, 0);
        while x <= x1 - margin && n < 1000 {
            let mut y = -ymax + margin;
            while y <= ymax - margin {
                // the table, not the cabinet standing on it
                if in_cabinet(s.scene.kind, x, y, margin) {
                    y += step;
                    continue;
                }
                let clear = boxes
                    .iter()
                    .map(|(lo, hi)| {
                        let dx = (lo.x - x).max(x - hi.x).max(0.0);
                        let dy = (lo.y - y).max(y - hi.y).max(0.0);
                        (dx * dx + dy * dy).sqrt()
                    })
                    .fold(f32::INFINITY, f32::min);
                // prefer the middle of the reach on ties
                let score = clear.min(0.3) - 0.01 * ((x - 0.25).abs() + y.abs());
                if score > best.0 {
                    best = (score, Point3::new(x, y, 0.0));
                }
                y += step;
            }
            x += step;
            n += 1;
        }
        let cabinet = (s.scene.kind == SceneKind::Cabinet).then(|| {
            Point3::new(
                0.5 * (scene::CABINET_X_M.0 + scene::CABINET_X_M.1),
                0.0,
                scene::CABINET_UPPER_SHELF_Z_M,
            )
        });
        let containers = s
            .scene
            .objects
            .iter()
            .zip(&s.models)
            .enumerate()
            .filter(|(k, (_, m))| m.info().accepts_items && s.status[*k] == ObjectStatus::InScene)
            .map(|(k, (o, m))| {
                let (_, hi) = m.aabb_m(&o.pose);
                let c = o.pose.translation.vector;
                (k, o.name.clone(), Point3::new(c.x, c.y, hi.z))
            })
            .collect();
        PlaceTargets {
            table: best.1,
            cabinet,
            user: Point3::from(USER_POSITION_M),
            containers,
        }
    }
}

/// Whether `(x, y)` lies on the cabinet's footprint (grown by `margin_m`)
/// in a cabinet scene.
fn in_cabinet(kind: SceneKind, x: f32, y: f32, margin_m: f32) -> bool {
    let ((xf, xb), half) = scene::cabinet_footprint_m();
    kind == SceneKind::Cabinet
        && x >= xf - margin_m
        && x <= xb + margin_m
        && y.abs() <= half + margin_m
}

// ---------------------------------------------------------- settling

/// Finds the first body below (or touching) the posed shape, excluding `skip`.
pub(crate) fn first_intersection(
    geo: &Geometry,
    pose: &Pose,
    shape: &dyn parry3d::shape::Shape,
    skip: Option<usize>,
) -> Option<usize> {
    let aabb = shape.compute_aabb(pose);
    geo.bodies.iter().position(|b| {
        if matches!(b.kind, BodyKind::Object(k) if Some(k) == skip) || !b.aabb.intersects(&aabb) {
            return false;
        }
        // (exact: parry's GJK calls pieces millimetres apart intersecting,
        // see `overlap`)
        crate::overlap::shapes_overlap(pose, shape, &b.pose, &*b.shape.0)
    })
}

/// Finds the first body the box of half extents `half` at `pose` overlaps
/// (exactly, see `overlap`), excluding object `skip`.
pub(crate) fn first_box_intersection(
    geo: &Geometry,
    pose: &Pose,
    half: parry3d::math::Vector,
    skip: Option<usize>,
) -> Option<usize> {
    geo.bodies.iter().position(|b| {
        !matches!(b.kind, BodyKind::Object(k) if Some(k) == skip)
            && crate::overlap::box_overlaps(pose, half, &b.pose, &*b.shape.0)
    })
}

/// Rotation that levels a posed model onto its nearest resting orientation,
/// keeping its heading: rotates the model's rest "up" axis (the one closest
/// to world up) onto world `z`.
pub(crate) fn level(model: &ObjectModel, rot: &UnitQuaternion<f32>) -> UnitQuaternion<f32> {
    let up_world = Vector3::z();
    let mut best = (f32::NEG_INFINITY, Vector3::z());
    for r in model.rest_orientations() {
        // the model axis that this rest orientation points up
        let axis = r.inverse() * up_world;
        let now = rot * axis;
        let d = now.dot(&up_world);
        if d > best.0 {
            best = (d, now);
        }
    }
    let fix = UnitQuaternion::rotation_between(&best.1, &up_world)
        .unwrap_or_else(UnitQuaternion::identity);
    fix * rot
}

/// Drops an item released at `pose` straight down until it rests on
/// something: levels it, lifts it clear if levelling made it touch, then
/// casts it down. Returns the settled pose and the index of the support body.
pub(crate) fn settle(
    geo: &Geometry,
    model: &ObjectModel,
    instance: usize,
    pose: &Isometry3<f32>,
) -> Result<(Isometry3<f32>, usize), String> {
    let (lo, hi) = model.aabb_m(pose);
    let centre = nalgebra::center(&lo, &hi);
    let rot = level(model, &pose.rotation);
    // rotate about the bounding-box centre
    let delta = rot * pose.rotation.inverse();
    let t = centre.coords + delta * (pose.translation.vector - centre.coords);
    let mut p = Isometry3::from_parts(Translation3::from(t), rot);
    let shape: &dyn parry3d::shape::Shape = &*model.compound;
    for _ in 0..50 {
        if first_intersection(geo, &convert::pose(&p), shape, Some(instance)).is_none() {
            break;
        }
        p.translation.vector.z += 0.002;
    }
    let q = convert::pose(&p);
    let opts = parry3d::query::ShapeCastOptions {
        max_time_of_impact: 3.0,
        target_distance: 0.0,
        stop_at_penetration: true,
        compute_impact_geometry_on_penetration: false,
    };
    let vel = Vector::new(0.0, 0.0, -1.0);
    let mut best: Option<(f32, usize)> = None;
    for (i, b) in geo.bodies.iter().enumerate() {
        if matches!(b.kind, BodyKind::Object(k) if k == instance) {
            continue;
        }
        let hit =
            parry3d::query::cast_shapes(&q, vel, shape, &b.pose, Vector::ZERO, &*b.shape.0, opts);
        if let Ok(Some(h)) = hit
            && best.is_none_or(|(t, _)| h.time_of_impact < t)
        {
            best = Some((h.time_of_impact, i));
        }
    }
    let (toi, support) = best.ok_or_else(|| "nothing below the release point".to_string())?;
    p.translation.vector.z -= toi;
    Ok((p, support))
}

/// Whether point `p` is over the horizontal footprint of `geo_body`.
pub(crate) fn over_footprint(geo_body: &Body, p: &Point3<f32>) -> bool {
    let a = &geo_body.aabb;
    p.x > a.mins.x && p.x < a.maxs.x && p.y > a.mins.y && p.y < a.maxs.y
}

/// Whether an item with axis-aligned bounds `lo`–`hi` rests in container
/// body `geo_body`, and so rises with it: its centre over the container's
/// footprint, its lowest point above the container's bottom and no higher
/// than its rim (2 mm of slack: a spoon lying across a bowl, its handle on
/// the rim, its centre above it).
pub(crate) fn rests_in(geo_body: &Body, lo: &Point3<f32>, hi: &Point3<f32>) -> bool {
    let a = &geo_body.aabb;
    over_footprint(geo_body, &nalgebra::center(lo, hi))
        && lo.z > a.mins.z + 1e-3
        && lo.z < a.maxs.z + 0.002
}

/// Whether an item with centre `p` rests inside container body `geo_body`:
/// its centre within the container's footprint and below the container's rim.
pub(crate) fn inside(geo_body: &Body, p: &Point3<f32>) -> bool {
    let a = &geo_body.aabb;
    p.x > a.mins.x && p.x < a.maxs.x && p.y > a.mins.y && p.y < a.maxs.y && p.z < a.maxs.z
}
