//! Judging a grasp the way a real trial would succeed or fail.
//!
//! [`SimWorld::judge_grasp`] runs, in order (the first failing check decides):
//!
//! 1. **Sanity**: a finite pose and sizes, else
//!    [`ArmFailure::Unreachable`]. The opening is the grasp's width, capped
//!    at the gripper's [`Gripper::max_opening_m`].
//! 2. **Approach and grasp pose**: the gripper boxes of [`Gripper::boxes`]
//!    (both fingers and the palm) swept from [`APPROACH_DISTANCE_M`] back
//!    along `−approach` to the grasp pose. The sweep of a box translated
//!    along its own `z` axis is exactly a longer box, so each sweep is one
//!    cuboid test, decided exactly piece by piece (separating axes in
//!    `f64`; parry's GJK called a palm 3.5 mm above a cup's rim touching
//!    it). Anything it touches is a [`ArmFailure::Collision`] named
//!    `table`, `shelf`, `wall` or the object's name (fixtures are reported
//!    before objects, other objects before the target).
//! 3. **Closing**: each finger pad is sampled with a grid of rays cast
//!    along the closing axis toward the other finger, up to the full opening:
//!    5 across the pad's width and one every [`PAD_ROW_SPACING_M`] along its
//!    length (a coarser grid misses the 2 mm edge of a knife blade lying
//!    between two rows, which a real pad touches).
//!    Each hit's normal is the exact one of the piece it meets (the face
//!    of a polyhedron, analytic on a capsule or cylinder): parry's ray cast
//!    on those shapes runs GJK, whose normal can be 30° off near an edge.
//!    No hit: [`ArmFailure::MissedTarget`] (closing on air). The first
//!    surfaces met by the two pads (the hits within 2 mm of each pad's
//!    nearest) are the contacts; they must lie on one item with the target's
//!    name, else [`ArmFailure::MissedTarget`]; with a requested part, both
//!    contacts must be on it, else [`ArmFailure::WrongPart`].
//! 4. **Friction** (antipodal test of Nguyen's two-finger force closure,
//!    on regions of contact): each pad squeezes anywhere in its patch, so
//!    the grasp holds iff some pair of hits `p₁, p₂`, one in each patch,
//!    with their outward normals `n₁, n₂`, has its line in both friction
//!    cones, `−n₁ · (p₂ − p₁)/‖p₂ − p₁‖ ≥ cos(atan μ)` and likewise for
//!    `n₂` (between the patches' centroids instead, a pinch across a cup's
//!    5 mm wall, its two patches a few millimetres apart in height, would
//!    be called a slip); and the friction the force can give carries the
//!    weight, `2 μ F ≥ m g`.
//!    Otherwise [`ArmFailure::Slipped`]. Soft pads are assumed to resist the
//!    torque about the contact line.

use crate::convert;
use crate::world::{BodyKind, Geometry, SimWorld};
use langgrasp_core::arm::ArmFailure;
use langgrasp_core::gripper::GripperBox;
use langgrasp_core::{Grasp, GraspTarget, Gripper};
use nalgebra::{Isometry3, Point3, Translation3, Vector3};
use parry3d::bounding_volume::BoundingVolume;
use parry3d::query::{Ray, RayCast};
use parry3d::shape::Cuboid;
use serde::{Deserialize, Serialize};

/// How far back along `−approach` the approach starts, metres.
pub const APPROACH_DISTANCE_M: f32 = 0.10;
/// Greatest spacing of the closing rays along a finger pad's length, metres:
/// less than the thinnest part of the catalogue (a 2 mm knife blade).
pub const PAD_ROW_SPACING_M: f32 = 0.0015;
/// Default friction coefficient between pads and items.
pub const DEFAULT_MU: f32 = 0.5;
/// Default gripping force of a judged grasp, newtons (core's `Motion::default`).
pub const DEFAULT_FORCE_N: f32 = 20.0;
/// Standard gravity, m/s².
pub const GRAVITY_M_S2: f32 = 9.81;

/// The outcome of a judged grasp.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum GraspOutcome {
    /// The item would be held and lifted.
    Success,
    /// The trial fails, for this reason.
    Failed(ArmFailure),
}

/// One finger contact.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Contact {
    /// Mean contact point of the pad's patch, world frame.
    pub point: Point3<f32>,
    /// Mean outward surface normal there, world frame (unit).
    pub normal: Vector3<f32>,
    /// The part touched.
    pub part: String,
}

/// A judged grasp: outcome, why, and what the fingers met.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GraspJudgement {
    /// Success, or the typed failure.
    pub outcome: GraspOutcome,
    /// A sentence explaining the outcome.
    pub reason: String,
    /// Whether the two contacts pass the antipodal friction-cone test.
    pub force_closure: bool,
    /// The item the fingers closed on (instance index), if any.
    pub instance: Option<usize>,
    /// Its canonical name.
    pub object: Option<String>,
    /// The part at the contacts (the first finger's), if any.
    pub part: Option<String>,
    /// The two contacts (finger at `−x`, finger at `+x`), when both fingers touched.
    pub contacts: Option<[Contact; 2]>,
    /// Distance between the contacts along the closing axis, metres.
    pub contact_width_m: Option<f32>,
}

impl GraspJudgement {
    /// Whether the grasp succeeds.
    pub fn is_success(&self) -> bool {
        self.outcome == GraspOutcome::Success
    }
    /// The failure, if it fails.
    pub fn failure(&self) -> Option<&ArmFailure> {
        match &self.outcome {
            GraspOutcome::Failed(f) => Some(f),
            GraspOutcome::Success => None,
        }
    }
    fn fail(failure: ArmFailure, reason: impl Into<String>) -> Self {
        GraspJudgement {
            outcome: GraspOutcome::Failed(failure),
            reason: reason.into(),
            force_closure: false,
            instance: None,
            object: None,
            part: None,
            contacts: None,
            contact_width_m: None,
        }
    }
}

fn box_world(grasp_pose: &Isometry3<f32>, b: &GripperBox) -> (parry3d::math::Pose, Cuboid) {
    let pose = grasp_pose * Translation3::from(b.center.coords);
    (
        convert::pose(&pose),
        Cuboid::new(convert::vec(&b.half_extents)),
    )
}

/// The box swept by `b` moving `dist` along the grasp frame's `+z` to its place.
fn swept(b: &GripperBox, dist: f32) -> GripperBox {
    GripperBox {
        center: b.center - Vector3::z() * (dist * 0.5),
        half_extents: b.half_extents + Vector3::z() * (dist * 0.5),
    }
}

struct Hit {
    t: f32,
    body: usize,
    point: Point3<f32>,
    normal: Vector3<f32>,
    part: &'static str,
}

fn cast(geo: &Geometry, origin: &Point3<f32>, dir: &Vector3<f32>, max_t: f32) -> Option<Hit> {
    let ray = Ray::new(convert::pt(origin), convert::vec(dir));
    // the nearest hit: time, body, piece and GJK's normal
    let mut best: Option<(f32, usize, usize, parry3d::math::Vector)> = None;
    for (i, b) in geo.bodies.iter().enumerate() {
        let Some(model) = &b.model else { continue };
        let limit = best.map_or(max_t, |h| h.0);
        if b.aabb.cast_local_ray(&ray, limit, true).is_none() {
            continue;
        }
        if let Some(hit) = model
            .compound
            .cast_ray_and_get_normal(&b.pose, &ray, limit, true)
        {
            let piece = hit.subshape as usize % model.pieces.len().max(1);
            best = Some((hit.time_of_impact, i, piece, hit.normal));
        }
    }
    let (t, i, piece, gjk_normal) = best?;
    let b = &geo.bodies[i];
    let model = b.model.as_ref()?;
    let piece = &model.pieces[piece];
    let point = origin + dir * t;
    // GJK's normal on a polyhedron, cylinder or capsule is only near the
    // surface's; the exact one from the piece's geometry
    let to_world = b.pose * piece.pose;
    let local = to_world.inverse_transform_point(convert::pt(&point));
    let local_dir = to_world.inverse_transform_vector(convert::vec(dir));
    let normal = exact_normal(&piece.shape, local, local_dir)
        .map(|n| to_world.transform_vector(n))
        .unwrap_or(gjk_normal);
    Some(Hit {
        t,
        body: i,
        point,
        normal: convert::na_vec(normal),
        part: model.parts()[piece.part],
    })
}

/// Nguyen's test on contact regions: each pad squeezes anywhere in its
/// patch, so the grasp holds when some pair of hits `p₁, p₂` (one per
/// patch, with their own normals) has its line within both friction
/// cones. Returns the cosines `(−n₁·ℓ, n₂·ℓ)`, `ℓ = (p₂ − p₁)/‖p₂ − p₁‖`,
/// of the first pair inside cones of cosine `cos_cone`, else of the pair
/// whose worse cosine is best.
fn best_pair(left: &[&Hit], right: &[&Hit], x: &Vector3<f32>, cos_cone: f32) -> (f32, f32) {
    let mut best = (-1.0f32, -1.0f32);
    for l in left {
        for r in right {
            let line = (r.point - l.point).try_normalize(1e-6).unwrap_or(*x);
            let c = (-l.normal.dot(&line), r.normal.dot(&line));
            if c.0.min(c.1) > best.0.min(best.1) {
                best = c;
                if c.0 >= cos_cone && c.1 >= cos_cone {
                    return best;
                }
            }
        }
    }
    best
}

/// The outward normal of `shape` at `p`, a point on its surface (both in
/// the shape's frame), met by a ray along `dir`: for a polyhedron the face
/// through `p` that the ray meets head-on (`n · dir < 0`, least `|n·(p − v)|`),
/// for a capsule `(p − q)/‖p − q‖` with `q` the nearest point of its
/// segment, for a cylinder (axis `y`) the cap's or the side's normal,
/// whichever surface `p` is nearer to; `None` for other shapes (their ray
/// casts are exact already).
fn exact_normal(
    shape: &parry3d::shape::SharedShape,
    p: parry3d::math::Vector,
    dir: parry3d::math::Vector,
) -> Option<parry3d::math::Vector> {
    use parry3d::math::Vector as V;
    if let Some(poly) = shape.as_convex_polyhedron() {
        let pts = poly.points();
        let adj = poly.vertices_adj_to_face();
        let mut best: Option<(f32, V)> = None;
        for f in poly.faces() {
            let v = pts[*adj.get(f.first_vertex_or_edge as usize)? as usize];
            let d = f.normal.dot(p - v).abs();
            // a face seen edge-on or from behind is not the one hit
            let key = if f.normal.dot(dir) < -1e-4 {
                d
            } else {
                d + 1.0
            };
            if best.is_none_or(|(k, _)| key < k) {
                best = Some((key, f.normal));
            }
        }
        return best.map(|(_, n)| n);
    }
    if let Some(c) = shape.as_capsule() {
        let ab = c.segment.b - c.segment.a;
        let t = if ab.length_squared() > 0.0 {
            ((p - c.segment.a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0)
        } else {
            0.0
        };
        return (p - (c.segment.a + ab * t)).try_normalize();
    }
    if let Some(c) = shape.as_cylinder() {
        let radial = V::new(p.x, 0.0, p.z);
        let to_side = (radial.length() - c.radius).abs();
        let to_cap = (p.y.abs() - c.half_height).abs();
        return if to_cap < to_side {
            Some(V::new(0.0, p.y.signum(), 0.0))
        } else {
            radial.try_normalize()
        };
    }
    None
}

/// The contact patch of one pad: the hits within 2 mm of the nearest.
fn patch(hits: &[Hit]) -> Option<(&Hit, Contact, Vec<&Hit>)> {
    let first = hits.iter().min_by(|a, b| a.t.total_cmp(&b.t))?;
    let near: Vec<&Hit> = hits
        .iter()
        .filter(|h| h.body == first.body && h.t <= first.t + 0.002)
        .collect();
    let n = near.len() as f32;
    let point = Point3::from(near.iter().map(|h| h.point.coords).sum::<Vector3<f32>>() / n);
    let normal = near
        .iter()
        .map(|h| h.normal)
        .sum::<Vector3<f32>>()
        .try_normalize(1e-9)
        .unwrap_or(first.normal);
    // majority part of the patch
    let mut parts: Vec<(&str, usize)> = Vec::new();
    for h in &near {
        match parts.iter_mut().find(|p| p.0 == h.part) {
            Some(p) => p.1 += 1,
            None => parts.push((h.part, 1)),
        }
    }
    let part = parts.iter().max_by_key(|p| p.1).map_or(first.part, |p| p.0);
    Some((
        first,
        Contact {
            point,
            normal,
            part: part.to_string(),
        },
        near,
    ))
}

pub(crate) fn judge(
    geo: &Geometry,
    gripper: &Gripper,
    grasp: &Grasp,
    target: Option<&GraspTarget>,
    mu: f32,
    force_n: f32,
) -> GraspJudgement {
    if grasp.validate().is_err() || !convert::iso_is_finite(&grasp.pose) {
        return GraspJudgement::fail(
            ArmFailure::Unreachable {
                reason: "the grasp pose or size is not finite".into(),
            },
            "the grasp has NaN or infinite numbers",
        );
    }
    if !(mu.is_finite() && mu >= 0.0 && force_n.is_finite() && force_n >= 0.0) {
        return GraspJudgement::fail(
            ArmFailure::Unreachable {
                reason: format!("friction {mu} / force {force_n} N is invalid"),
            },
            "invalid friction coefficient or force",
        );
    }
    let opening = grasp.width_m.min(gripper.max_opening_m);
    let boxes = gripper.boxes(opening, grasp.depth_m);

    // 2. approach sweep
    let mut hits: Vec<(u8, usize, &'static str)> = Vec::new();
    for (what, b) in [
        ("left finger", &boxes.left_finger),
        ("right finger", &boxes.right_finger),
        ("palm", &boxes.palm),
    ] {
        let (pose, cub) = box_world(&grasp.pose, &swept(b, APPROACH_DISTANCE_M));
        let aabb = parry3d::shape::Shape::compute_aabb(&cub, &pose);
        for (i, body) in geo.bodies.iter().enumerate() {
            if !body.aabb.intersects(&aabb) {
                continue;
            }
            // (exact: parry's GJK calls a box within millimetres of a thin
            // piece intersecting, see `overlap`)
            let touching =
                crate::overlap::box_overlaps(&pose, cub.half_extents, &body.pose, &*body.shape.0);
            if touching {
                let is_target = matches!(body.kind, BodyKind::Object(_))
                    && target.is_some_and(|t| t.object == body.name);
                let rank = match body.kind {
                    BodyKind::Fixture(_) => 0,
                    BodyKind::Object(_) if !is_target => 1,
                    BodyKind::Object(_) => 2,
                };
                hits.push((rank, i, what));
            }
        }
    }
    if let Some(&(_, i, what)) = hits.iter().min_by_key(|h| (h.0, h.1)) {
        let name = geo.bodies[i].name.clone();
        return GraspJudgement::fail(
            ArmFailure::Collision { with: name.clone() },
            format!("the {what} hits the {name} on the approach or at the grasp"),
        );
    }

    // 3. closing
    let x = grasp.closing_axis();
    let ny = 5usize;
    let nz =
        ((0.94 * gripper.finger_length_m / PAD_ROW_SPACING_M).ceil() as usize + 1).clamp(7, 200);
    let fw = gripper.finger_width_m * 0.5;
    let z0 = grasp.depth_m - gripper.finger_length_m;
    let mut left = Vec::new();
    let mut right = Vec::new();
    for iy in 0..ny {
        for iz in 0..nz {
            let y = -fw * 0.9 + 1.8 * fw * iy as f32 / (ny - 1) as f32;
            let z = z0 + gripper.finger_length_m * (0.03 + 0.94 * iz as f32 / (nz - 1) as f32);
            let l = grasp.pose * Point3::new(-opening * 0.5, y, z);
            let r = grasp.pose * Point3::new(opening * 0.5, y, z);
            if let Some(h) = cast(geo, &l, &x, opening) {
                left.push(h);
            }
            if let Some(h) = cast(geo, &r, &(-x), opening) {
                right.push(h);
            }
        }
    }
    let (Some((lh, lc, lnear)), Some((rh, rc, rnear))) = (patch(&left), patch(&right)) else {
        return GraspJudgement::fail(ArmFailure::MissedTarget, "the fingers closed on air");
    };
    let (lb, rb) = (&geo.bodies[lh.body], &geo.bodies[rh.body]);
    let instance = match lb.kind {
        BodyKind::Object(k) => Some(k),
        BodyKind::Fixture(_) => None,
    };
    let mut j = GraspJudgement {
        outcome: GraspOutcome::Success,
        reason: String::new(),
        force_closure: false,
        instance,
        object: Some(lb.name.clone()),
        part: Some(lc.part.clone()),
        contact_width_m: Some((opening - lh.t - rh.t).max(0.0)),
        contacts: Some([lc.clone(), rc.clone()]),
    };
    if lh.body != rh.body {
        j.outcome = GraspOutcome::Failed(ArmFailure::MissedTarget);
        j.reason = format!(
            "the fingers closed on two items ({} and {})",
            lb.name, rb.name
        );
        return j;
    }
    if let Some(t) = target {
        if t.object != lb.name {
            j.outcome = GraspOutcome::Failed(ArmFailure::MissedTarget);
            j.reason = format!(
                "the fingers closed on the {}, not the {}",
                lb.name, t.object
            );
            return j;
        }
        if let Some(want) = &t.part {
            let wrong = [&lc.part, &rc.part].into_iter().find(|p| *p != want);
            if let Some(got) = wrong {
                j.outcome = GraspOutcome::Failed(ArmFailure::WrongPart { got: got.clone() });
                j.reason = format!("the fingers hold the {} {got}, not its {want}", lb.name);
                return j;
            }
        }
    }

    // 4. friction
    let cos_cone = 1.0 / (1.0 + mu * mu).sqrt();
    let (c1, c2) = best_pair(&lnear, &rnear, &x, cos_cone);
    j.force_closure = c1 >= cos_cone && c2 >= cos_cone;
    if !j.force_closure {
        let deg = |c: f32| c.clamp(-1.0, 1.0).acos().to_degrees();
        j.outcome = GraspOutcome::Failed(ArmFailure::Slipped);
        j.reason = format!(
            "not antipodal: the best line between the contact patches is {:.0}° and {:.0}° off their normals, the friction cone is {:.0}° (μ = {mu})",
            deg(c1),
            deg(c2),
            mu.atan().to_degrees()
        );
        return j;
    }
    let mass = lb.model.as_ref().map_or(0.0, |m| m.mass_kg());
    if 2.0 * mu * force_n < mass * GRAVITY_M_S2 {
        j.outcome = GraspOutcome::Failed(ArmFailure::Slipped);
        j.reason = format!(
            "friction 2μF = {:.2} N cannot carry the weight {:.2} N",
            2.0 * mu * force_n,
            mass * GRAVITY_M_S2
        );
        return j;
    }
    j.reason = format!("holds the {} by its {}", lb.name, lc.part);
    j
}

impl SimWorld {
    /// Judges a world-frame grasp on `target` with friction coefficient `mu`
    /// and the default force [`DEFAULT_FORCE_N`], without changing the world
    /// (see the [module docs](crate::judge) for the checks). `grasp.target` is
    /// ignored in favour of `target`.
    pub fn judge_grasp(
        &self,
        grasp_world: &Grasp,
        target: &GraspTarget,
        mu: f32,
    ) -> GraspJudgement {
        let geo = self.geometry();
        judge(
            &geo,
            &self.gripper(),
            grasp_world,
            Some(target),
            mu,
            DEFAULT_FORCE_N,
        )
    }

    /// [`SimWorld::judge_grasp`] with any target (`None`: whatever the
    /// fingers close on) and an explicit gripping force.
    pub fn judge_grasp_with(
        &self,
        grasp_world: &Grasp,
        target: Option<&GraspTarget>,
        mu: f32,
        force_n: f32,
    ) -> GraspJudgement {
        let geo = self.geometry();
        judge(&geo, &self.gripper(), grasp_world, target, mu, force_n)
    }
}
