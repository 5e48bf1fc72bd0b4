//! Part-labelled models of the 22 catalogue objects, built from parry shapes.
//!
//! # Model frame
//!
//! Every model is given in its canonical resting pose: `z` up, the object's
//! length along `x`, its width along `y`, its lowest point on `z = 0`, and
//! the origin at the centre of its footprint (for the mug, on the axis of its
//! body). The models follow the typical sizes of the catalogue
//! ([`langgrasp_core::catalog::OBJECTS`]) to within a few millimetres.
//!
//! Each model is a set of convex pieces (cuboids, cylinders, capsules, balls
//! and convex hulls); hollow things (mug, cup, bowl, tape, basket) are built
//! from wall segments, so they are really open and can hold items. Every
//! piece belongs to one catalogue part and carries a colour.

use crate::convert;
use crate::error::SimError;
use langgrasp_core::catalog::{self, ObjectInfo};
use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};
use parry3d::math::{Pose, Rot3, Vector};
use parry3d::shape::{Compound, SharedShape};
use std::f32::consts::{FRAC_PI_2, PI, TAU};
use std::sync::Arc;

/// One convex piece of a model.
#[derive(Clone)]
pub(crate) struct Piece {
    /// Index into the catalogue's part list of the object.
    pub part: usize,
    /// The shape, in its own frame.
    pub shape: SharedShape,
    /// Piece frame to model frame.
    pub pose: Pose,
    /// sRGB colour.
    pub color: [u8; 3],
}

/// A part-labelled model of one catalogue object.
#[derive(Clone)]
pub struct ObjectModel {
    info: &'static ObjectInfo,
    pub(crate) pieces: Vec<Piece>,
    mass_kg: f32,
    rest: Vec<UnitQuaternion<f32>>,
    pub(crate) compound: Arc<Compound>,
}

impl std::fmt::Debug for ObjectModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ObjectModel")
            .field("name", &self.info.name)
            .field("pieces", &self.pieces.len())
            .field("mass_kg", &self.mass_kg)
            .finish()
    }
}

impl ObjectModel {
    /// Builds the model of a catalogue object by its canonical name.
    pub fn new(name: &str) -> Result<Self, SimError> {
        let info =
            catalog::object(name).ok_or_else(|| SimError::UnknownObject { name: name.into() })?;
        let (mut pieces, mass_kg, rest) = build(info.name);
        // Put the lowest point on z = 0 exactly.
        let lowest = pieces
            .iter()
            .map(|p| p.shape.compute_aabb(&p.pose).mins.z)
            .fold(f32::INFINITY, f32::min);
        if lowest.is_finite() {
            for p in &mut pieces {
                p.pose.translation.z -= lowest;
            }
        }
        let compound = Arc::new(Compound::new(
            pieces.iter().map(|p| (p.pose, p.shape.clone())).collect(),
        ));
        Ok(ObjectModel {
            info,
            pieces,
            mass_kg,
            rest,
            compound,
        })
    }

    /// Canonical name.
    pub fn name(&self) -> &'static str {
        self.info.name
    }
    /// The catalogue entry.
    pub fn info(&self) -> &'static ObjectInfo {
        self.info
    }
    /// The part names (the catalogue's order; part index `i` is `parts()[i]`).
    pub fn parts(&self) -> &'static [&'static str] {
        self.info.parts
    }
    /// Plausible mass, kilograms.
    pub fn mass_kg(&self) -> f32 {
        self.mass_kg
    }
    /// Number of convex pieces.
    pub fn piece_count(&self) -> usize {
        self.pieces.len()
    }
    /// The stable resting orientations on a flat support (model frame to a
    /// frame with `z` up; the canonical pose, the identity, comes first).
    pub fn rest_orientations(&self) -> &[UnitQuaternion<f32>] {
        &self.rest
    }
    /// Axis-aligned bounds `(min, max)` of the model placed at `pose`, metres.
    pub fn aabb_m(&self, pose: &Isometry3<f32>) -> (Point3<f32>, Point3<f32>) {
        let a = self
            .compound
            .local_aabb()
            .transform_by(&convert::pose(pose));
        (convert::na_pt(a.mins), convert::na_pt(a.maxs))
    }
    /// Distance from a model-frame point to the model (0 inside), metres:
    /// the least over its pieces, exact for primitives and, for convex hulls,
    /// the largest face-plane distance (exact off face interiors, a lower
    /// bound near hull edges).
    pub fn distance_to_point_m(&self, p: &Point3<f32>) -> f32 {
        let q = convert::pt(p);
        self.pieces
            .iter()
            .map(|piece| crate::raycast::piece_distance(&piece.pose, &piece.shape, q))
            .fold(f32::INFINITY, f32::min)
    }
    /// The part (name) whose surface is nearest to a model-frame point.
    pub fn nearest_part(&self, p: &Point3<f32>) -> &'static str {
        let q = convert::pt(p);
        let mut best = (f32::INFINITY, 0usize);
        for piece in &self.pieces {
            let d = crate::raycast::piece_distance(&piece.pose, &piece.shape, q);
            if d < best.0 {
                best = (d, piece.part);
            }
        }
        self.info.parts[best.1]
    }
    /// Centroid (model frame) of each part's pieces, in part order: the mean
    /// of the piece-bounding-box centres weighted by their volumes.
    pub fn part_centroids(&self) -> Vec<Point3<f32>> {
        let mut acc = vec![(Vector3::zeros(), 0.0f32); self.info.parts.len()];
        for p in &self.pieces {
            let a = p.shape.compute_aabb(&p.pose);
            let v = a.volume().max(1e-12);
            let c = convert::na_vec(a.center());
            acc[p.part].0 += c * v;
            acc[p.part].1 += v;
        }
        acc.into_iter()
            .map(|(s, w)| Point3::from(s / w.max(1e-12)))
            .collect()
    }
}

// ---------------------------------------------------------------- builders

const BLACK: [u8; 3] = [30, 30, 32];
const STEEL: [u8; 3] = [150, 152, 158];
const WOOD: [u8; 3] = [150, 105, 62];
const WHITE: [u8; 3] = [232, 232, 228];

struct B {
    pieces: Vec<Piece>,
}

fn q_to_rot(q: &UnitQuaternion<f32>) -> Rot3 {
    let c = q.quaternion();
    Rot3::from_xyzw(c.i, c.j, c.k, c.w)
}

impl B {
    fn push(&mut self, part: usize, color: [u8; 3], shape: SharedShape, pose: Pose) {
        self.pieces.push(Piece {
            part,
            shape,
            pose,
            color,
        });
    }
    /// Axis-aligned box by centre and half-extents.
    fn cuboid(&mut self, part: usize, color: [u8; 3], c: [f32; 3], h: [f32; 3]) {
        self.cuboid_rot(part, color, c, h, UnitQuaternion::identity());
    }
    fn cuboid_rot(
        &mut self,
        part: usize,
        color: [u8; 3],
        c: [f32; 3],
        h: [f32; 3],
        rot: UnitQuaternion<f32>,
    ) {
        self.push(
            part,
            color,
            SharedShape::cuboid(h[0], h[1], h[2]),
            Pose::from_parts(Vector::from(c), q_to_rot(&rot)),
        );
    }
    /// Cylinder with its axis along model `z`.
    fn cyl_z(&mut self, part: usize, color: [u8; 3], c: [f32; 3], r: f32, half_h: f32) {
        // parry cylinders run along their local y: turn y onto z.
        let rot = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), FRAC_PI_2);
        self.push(
            part,
            color,
            SharedShape::cylinder(half_h, r),
            Pose::from_parts(Vector::from(c), q_to_rot(&rot)),
        );
    }
    /// Cylinder with its axis along model `x`.
    fn cyl_x(&mut self, part: usize, color: [u8; 3], c: [f32; 3], r: f32, half_h: f32) {
        let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), FRAC_PI_2);
        self.push(
            part,
            color,
            SharedShape::cylinder(half_h, r),
            Pose::from_parts(Vector::from(c), q_to_rot(&rot)),
        );
    }
    fn capsule(&mut self, part: usize, color: [u8; 3], a: [f32; 3], b: [f32; 3], r: f32) {
        self.push(
            part,
            color,
            SharedShape::capsule(Vector::from(a), Vector::from(b), r),
            Pose::IDENTITY,
        );
    }
    fn ball(&mut self, part: usize, color: [u8; 3], c: [f32; 3], r: f32) {
        self.push(
            part,
            color,
            SharedShape::ball(r),
            Pose::from_translation(Vector::from(c)),
        );
    }
    /// Convex hull of points (model frame). Degenerate sets are skipped.
    fn hull(&mut self, part: usize, color: [u8; 3], pts: &[[f32; 3]]) {
        let pts: Vec<Vector> = pts.iter().map(|p| Vector::from(*p)).collect();
        if let Some(s) = SharedShape::convex_hull(&pts) {
            self.push(part, color, s, Pose::IDENTITY);
        }
    }
    /// A ring (or conical wall) of `n` convex sectors around the `z` axis:
    /// inner and outer radii at the bottom `z0` and the top `z1`.
    #[allow(clippy::too_many_arguments)]
    fn ring(
        &mut self,
        part: usize,
        color: [u8; 3],
        z0: f32,
        z1: f32,
        r_in0: f32,
        r_out0: f32,
        r_in1: f32,
        r_out1: f32,
        n: usize,
    ) {
        for i in 0..n {
            let a0 = TAU * i as f32 / n as f32;
            let a1 = TAU * (i + 1) as f32 / n as f32;
            let mut pts = Vec::with_capacity(8);
            for a in [a0, a1] {
                let (s, c) = a.sin_cos();
                for (r, z) in [(r_in0, z0), (r_out0, z0), (r_in1, z1), (r_out1, z1)] {
                    pts.push([r * c, r * s, z]);
                }
            }
            self.hull(part, color, &pts);
        }
    }
    /// Points of an ellipsoid (semi-axes `a`) around `c`, keeping those with
    /// `z` between `zmin` and `zmax`, for convex hulls.
    fn ellipsoid_pts(c: [f32; 3], a: [f32; 3], zmin: f32, zmax: f32) -> Vec<[f32; 3]> {
        let mut pts = Vec::new();
        let (nt, np) = (20, 12);
        for i in 0..=np {
            let phi = PI * i as f32 / np as f32; // 0 = top
            for j in 0..nt {
                let th = TAU * j as f32 / nt as f32;
                let z = c[2] + a[2] * phi.cos();
                if z >= zmin && z <= zmax {
                    pts.push([
                        c[0] + a[0] * phi.sin() * th.cos(),
                        c[1] + a[1] * phi.sin() * th.sin(),
                        z,
                    ]);
                }
            }
        }
        // the exact cross-sections at the cuts
        for zc in [zmin, zmax] {
            let s = 1.0 - ((zc - c[2]) / a[2]).powi(2);
            if s > 0.0 {
                let k = s.sqrt();
                for j in 0..nt {
                    let th = TAU * j as f32 / nt as f32;
                    pts.push([c[0] + a[0] * k * th.cos(), c[1] + a[1] * k * th.sin(), zc]);
                }
            }
        }
        pts
    }
    /// Hull of a body of revolution about `z` from a `(z, radius)` profile.
    fn lathe(&mut self, part: usize, color: [u8; 3], profile: &[(f32, f32)]) {
        let mut pts = Vec::new();
        for &(z, r) in profile {
            for j in 0..20 {
                let th = TAU * j as f32 / 20.0;
                pts.push([r * th.cos(), r * th.sin(), z]);
            }
        }
        self.hull(part, color, &pts);
    }
    /// Hull of a tapered rod along `x` from `(x, radius)` stations, centred at height `zc`.
    fn rod_x(&mut self, part: usize, color: [u8; 3], zc: f32, stations: &[(f32, f32)]) {
        let mut pts = Vec::new();
        for &(x, r) in stations {
            for j in 0..16 {
                let th = TAU * j as f32 / 16.0;
                pts.push([x, r * th.cos(), zc + r * th.sin()]);
            }
        }
        self.hull(part, color, &pts);
    }
}

fn lying_along_x() -> UnitQuaternion<f32> {
    // model z (up) onto world x: the standing object lies on its side.
    UnitQuaternion::from_axis_angle(&Vector3::y_axis(), FRAC_PI_2)
}

/// Pieces, mass and rest orientations of each catalogue object.
fn build(name: &str) -> (Vec<Piece>, f32, Vec<UnitQuaternion<f32>>) {
    let mut b = B { pieces: Vec::new() };
    let id = UnitQuaternion::identity();
    let mut rest = vec![id];
    let mass = match name {
        "hammer" => {
            // handle (0) along x, steel head (1) across y at +x.
            b.cuboid(0, WOOD, [-0.025, 0.0, 0.0125], [0.125, 0.0125, 0.0125]);
            b.cuboid(0, BLACK, [-0.115, 0.0, 0.0125], [0.035, 0.0135, 0.0125]);
            b.cuboid(1, STEEL, [0.12, 0.0, 0.015], [0.02, 0.05, 0.015]);
            0.45
        }
        "screwdriver" => {
            b.rod_x(
                0,
                [200, 40, 40],
                0.015,
                &[(-0.10, 0.013), (-0.09, 0.015), (-0.01, 0.015), (0.0, 0.011)],
            );
            b.cyl_x(1, STEEL, [0.05, 0.0, 0.015], 0.003, 0.05);
            0.08
        }
        "spoon" => {
            b.cuboid(0, STEEL, [-0.03, 0.0, 0.008], [0.055, 0.006, 0.002]);
            let pts = B::ellipsoid_pts([0.055, 0.0, 0.012], [0.03, 0.02, 0.012], 0.0, 0.012);
            b.hull(1, STEEL, &pts);
            0.04
        }
        "fruit knife" => {
            // lying on its side: blade flat, 2 mm thick.
            b.cuboid(
                0,
                [40, 90, 160],
                [-0.06, 0.0, 0.0075],
                [0.05, 0.0125, 0.0075],
            );
            let (z0, z1) = (0.0055, 0.0075);
            let mut pts = Vec::new();
            for z in [z0, z1] {
                pts.extend([
                    [-0.01, -0.010, z],
                    [-0.01, 0.010, z],
                    [0.09, 0.009, z],
                    [0.11, 0.008, z],
                    [0.07, -0.006, z],
                ]);
            }
            b.hull(1, STEEL, &pts);
            0.05
        }
        "scissors" => {
            // two finger loops (handle, 0) and the closed blades (1).
            let col = [220, 60, 40];
            for yc in [-0.02f32, 0.02] {
                let (rx, ry, n) = (0.03f32, 0.017f32, 10usize);
                let xc = -0.055f32;
                for i in 0..n {
                    let a0 = TAU * i as f32 / n as f32;
                    let a1 = TAU * (i + 1) as f32 / n as f32;
                    let p0 = [xc + rx * a0.cos(), yc + ry * a0.sin(), 0.004];
                    let p1 = [xc + rx * a1.cos(), yc + ry * a1.sin(), 0.004];
                    b.capsule(0, col, p0, p1, 0.004);
                }
            }
            let mut pts = Vec::new();
            for z in [0.001f32, 0.007] {
                pts.extend([
                    [-0.025, -0.012, z],
                    [-0.025, 0.012, z],
                    [0.09, 0.002, z],
                    [0.09, -0.002, z],
                ]);
            }
            b.hull(1, STEEL, &pts);
            b.cyl_z(1, BLACK, [-0.02, 0.0, 0.005], 0.005, 0.005);
            0.07
        }
        "pen" => {
            b.cyl_x(0, [30, 60, 170], [-0.0175, 0.0, 0.006], 0.0055, 0.0525);
            b.cyl_x(1, [20, 40, 120], [0.0525, 0.0, 0.006], 0.006, 0.0175);
            0.01
        }
        "marker" => {
            b.cyl_x(0, WHITE, [-0.02, 0.0, 0.01], 0.0095, 0.045);
            b.cyl_x(1, [200, 30, 30], [0.045, 0.0, 0.01], 0.01, 0.02);
            0.015
        }
        "mouse" => {
            let pts = B::ellipsoid_pts([0.0, 0.0, 0.0], [0.055, 0.03, 0.04], 0.0, 0.04);
            b.hull(0, [60, 60, 66], &pts);
            0.09
        }
        "tape" => {
            b.ring(0, [205, 180, 120], 0.0, 0.05, 0.036, 0.05, 0.036, 0.05, 16);
            0.12
        }
        "cell phone" => {
            b.cuboid(0, BLACK, [0.0, 0.0, 0.004], [0.075, 0.035, 0.004]);
            0.19
        }
        "banana" => {
            // a curved chain of capsules in the xy plane, brown tips.
            let (r, n) = (0.018f32, 5usize);
            let (half_chord, sag) = (0.075f32, 0.016f32);
            let pt = |t: f32| [t * half_chord, sag * (1.0 - t * t) - sag * 0.5, r];
            for i in 0..n {
                let t0 = -1.0 + 2.0 * i as f32 / n as f32;
                let t1 = -1.0 + 2.0 * (i + 1) as f32 / n as f32;
                let rr = r * (1.0 - 0.3 * t0.abs().max(t1.abs()).powi(2));
                b.capsule(0, [235, 205, 45], pt(t0), pt(t1), rr);
            }
            let e = pt(1.0);
            b.capsule(
                0,
                [110, 80, 30],
                e,
                [e[0] + 0.012, e[1] - 0.004, e[2]],
                0.005,
            );
            let s = pt(-1.0);
            b.ball(0, [80, 60, 30], [s[0] - 0.004, s[1], s[2]], 0.008);
            0.12
        }
        "apple" => {
            b.ball(0, [190, 25, 30], [0.0, 0.0, 0.04], 0.04);
            b.cyl_z(0, [100, 70, 30], [0.0, 0.0, 0.079], 0.0025, 0.007);
            0.18
        }
        "orange" => {
            b.ball(0, [245, 140, 20], [0.0, 0.0, 0.04], 0.04);
            0.15
        }
        "carrot" => {
            b.rod_x(
                0,
                [235, 120, 30],
                0.015,
                &[(-0.07, 0.015), (0.0, 0.012), (0.11, 0.002)],
            );
            b.rod_x(0, [60, 150, 50], 0.015, &[(-0.09, 0.006), (-0.07, 0.008)]);
            0.07
        }
        "mug" => {
            let col = [245, 245, 240];
            b.cyl_z(1, col, [0.0, 0.0, 0.004], 0.04, 0.004);
            b.ring(1, col, 0.0, 0.10, 0.035, 0.04, 0.035, 0.04, 16);
            // the handle's arms start inside the wall (outer radius 0.04,
            // inner 0.035): an end sphere centred at x = 0.041 reaches the
            // inner surface and no further, so nothing shows inside the cup
            let hc = [30, 90, 170];
            b.capsule(0, hc, [0.041, 0.0, 0.08], [0.068, 0.0, 0.08], 0.006);
            b.capsule(0, hc, [0.068, 0.0, 0.08], [0.068, 0.0, 0.025], 0.006);
            b.capsule(0, hc, [0.068, 0.0, 0.025], [0.041, 0.0, 0.025], 0.006);
            0.32
        }
        "cup" => {
            let col = [90, 170, 220];
            b.cyl_z(0, col, [0.0, 0.0, 0.004], 0.036, 0.004);
            b.ring(0, col, 0.0, 0.10, 0.031, 0.036, 0.035, 0.04, 16);
            0.2
        }
        "water bottle" => {
            let col = [150, 200, 235];
            b.cyl_z(1, col, [0.0, 0.0, 0.085], 0.035, 0.085);
            b.lathe(1, col, &[(0.17, 0.035), (0.185, 0.03), (0.197, 0.016)]);
            b.cyl_z(0, [20, 60, 180], [0.0, 0.0, 0.2085], 0.016, 0.0115);
            rest.push(lying_along_x());
            0.55
        }
        "bowl" => {
            let col = [225, 215, 195];
            b.cyl_z(1, col, [0.0, 0.0, 0.004], 0.045, 0.004);
            b.ring(1, col, 0.0, 0.05, 0.04, 0.045, 0.064, 0.07, 16);
            b.ring(0, [180, 60, 50], 0.05, 0.06, 0.064, 0.075, 0.066, 0.075, 16);
            0.3
        }
        "plate" => {
            let col = WHITE;
            b.cyl_z(0, col, [0.0, 0.0, 0.003], 0.09, 0.003);
            b.ring(0, col, 0.0, 0.02, 0.085, 0.09, 0.105, 0.11, 20);
            0.4
        }
        "basket" => {
            let col = [170, 125, 70];
            let (hx, hy, t, h) = (0.15f32, 0.10f32, 0.006f32, 0.10f32);
            b.cuboid(1, col, [0.0, 0.0, t * 0.5], [hx, hy, t * 0.5]);
            b.cuboid(1, col, [hx - t * 0.5, 0.0, h * 0.5], [t * 0.5, hy, h * 0.5]);
            b.cuboid(
                1,
                col,
                [-hx + t * 0.5, 0.0, h * 0.5],
                [t * 0.5, hy, h * 0.5],
            );
            b.cuboid(
                1,
                col,
                [0.0, hy - t * 0.5, h * 0.5],
                [hx - t, t * 0.5, h * 0.5],
            );
            b.cuboid(
                1,
                col,
                [0.0, -hy + t * 0.5, h * 0.5],
                [hx - t, t * 0.5, h * 0.5],
            );
            // the handle arches over the short axis, from wall top to wall top.
            let hc = [110, 75, 40];
            let n = 6;
            let arc = |i: usize| {
                let a = PI * i as f32 / n as f32;
                [0.0, -(hy - t) * a.cos(), h + 0.044 * a.sin()]
            };
            for i in 0..n {
                b.capsule(0, hc, arc(i), arc(i + 1), 0.006);
            }
            0.5
        }
        "vase" => {
            let col = [70, 130, 120];
            b.lathe(
                1,
                col,
                &[
                    (0.0, 0.035),
                    (0.04, 0.048),
                    (0.09, 0.05),
                    (0.15, 0.038),
                    (0.18, 0.02),
                ],
            );
            b.cyl_z(0, col, [0.0, 0.0, 0.21], 0.018, 0.03);
            b.lathe(0, col, &[(0.238, 0.018), (0.245, 0.025), (0.25, 0.025)]);
            0.6
        }
        "sponge" => {
            b.cuboid(0, [40, 140, 60], [0.0, 0.0, 0.004], [0.05, 0.035, 0.004]);
            b.cuboid(0, [250, 215, 60], [0.0, 0.0, 0.019], [0.05, 0.035, 0.011]);
            0.02
        }
        _ => {
            // Unreachable for catalogue names: every one is listed above
            // (the test `every_catalogue_object_has_a_model` checks it).
            b.cuboid(0, WHITE, [0.0, 0.0, 0.02], [0.02, 0.02, 0.02]);
            0.1
        }
    };
    (b.pieces, mass, rest)
}

/// Rotation that makes a posed model rest with its lowest point on `z = 0`:
/// returns the translation along `z` to apply after `rot`.
pub(crate) fn rest_height(model: &ObjectModel, rot: &UnitQuaternion<f32>) -> f32 {
    let (lo, _) = model.aabb_m(&Isometry3::from_parts(Default::default(), *rot));
    -lo.z
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_catalogue_object_has_a_model_of_its_size_with_all_parts() {
        for info in catalog::OBJECTS.iter() {
            let m = ObjectModel::new(info.name).unwrap();
            assert!(m.piece_count() >= 1);
            // every part has at least one piece, and no piece refers to a missing part
            for (k, part) in info.parts.iter().enumerate() {
                assert!(
                    m.pieces.iter().any(|p| p.part == k),
                    "{} lacks part {part}",
                    info.name
                );
            }
            assert!(m.pieces.iter().all(|p| p.part < info.parts.len()));
            let (lo, hi) = m.aabb_m(&Isometry3::identity());
            let ext = hi - lo;
            // sizes within 25 % (or 12 mm) of the catalogue's typical size
            for (i, axis) in ["length", "width", "height"].iter().enumerate() {
                let want = info.size_m[i];
                let tol = (0.25 * want).max(0.012);
                assert!(
                    (ext[i] - want).abs() <= tol,
                    "{} {axis}: model {:.3} m vs catalogue {want:.3} m",
                    info.name,
                    ext[i]
                );
            }
            assert!(
                lo.z.abs() < 1e-4,
                "{} rests on z = 0 (lowest {})",
                info.name,
                lo.z
            );
        }
        assert!(matches!(
            ObjectModel::new("wrench"),
            Err(SimError::UnknownObject { .. })
        ));
    }

    #[test]
    fn mug_is_hollow_and_parts_are_where_expected() {
        let m = ObjectModel::new("mug").unwrap();
        // inside the cup volume there is nothing; the wall is solid
        assert!(m.distance_to_point_m(&Point3::new(0.0, 0.0, 0.05)) > 0.03);
        assert!(m.distance_to_point_m(&Point3::new(0.0375, 0.0, 0.05)) < 1e-6);
        // the handle's arms end in the wall: nothing of them inside the cup
        for z in [0.025f32, 0.08] {
            let d = m.distance_to_point_m(&Point3::new(0.0345, 0.0, z));
            assert!(d > 1e-4, "handle inside the cup at z = {z}: {d}");
        }
        assert_eq!(m.nearest_part(&Point3::new(0.07, 0.0, 0.05)), "handle");
        assert_eq!(m.nearest_part(&Point3::new(-0.04, 0.0, 0.05)), "body");
        let h = ObjectModel::new("hammer").unwrap();
        assert_eq!(h.nearest_part(&Point3::new(0.12, 0.04, 0.015)), "head");
        assert_eq!(h.nearest_part(&Point3::new(-0.1, 0.0, 0.012)), "handle");
        let c = h.part_centroids();
        assert!(c[1].x > c[0].x, "head is at +x");
    }
}
