//! Exact overlap of an oriented box (a gripper finger or palm, swept or not)
//! with the pieces of a posed shape, in `f64`.
//!
//! parry's support-map queries (GJK) lose millimetres on the thin pieces the
//! models are built from at metre scale: a palm 3.5 mm above a cup's rim
//! segment (a 5 mm × 100 mm hull) was reported intersecting, and its
//! distance as 0; the same pair scaled by 10 gave the right 3.5 mm. The
//! judge's collisions are ground truth, so they are decided here instead,
//! per piece, in the box's own frame (the box is `[−h, h]`):
//!
//! - **polytopes** (cuboids, convex hulls; cylinders as their circumscribed
//!   48-sided prism, at most `r·(1/cos(π/48) − 1) ≈ 0.002·r` larger, so a
//!   miss is never reported as a hit): the separating axis theorem over the
//!   box's face normals, the polytope's face normals and the cross products
//!   of their edge directions: the two overlap exactly when no axis `a`
//!   separates their projections, the box's being `[−r, r]` with
//!   `r = Σ hᵢ·|aᵢ|`;
//! - **balls**: the squared distance from the centre `c` to the box,
//!   `Σ max(|cᵢ| − hᵢ, 0)²`, against `r²`;
//! - **capsules**: the same distance along the axis segment `a + t·(b − a)`,
//!   convex in `t`, minimised by golden-section search, against `r²`.
//!
//! Two shapes (an item carried or set down, against the scene) overlap when
//! two of their pieces do: each pair of convex pieces is decided by GJK on
//! their support functions in `f64` ([`shapes_overlap`]; cylinders exact
//! there), the distance between them being the distance from the origin to
//! their Minkowski difference, found by refining a simplex of support
//! points toward it until the next support point brings it no nearer than
//! `1e-10` relative (`1e-9` m absolute): the pieces overlap when that
//! distance is at most `1e-9` m.
//!
//! Other shapes (none in the models) fall back to parry.

use nalgebra::{Isometry3, Vector3};
use parry3d::bounding_volume::{Aabb, BoundingVolume};
use parry3d::math::{Pose, Vector};
use parry3d::shape::Shape;

use crate::convert;

/// Sides of the prism standing in for a cylinder.
const CYLINDER_SIDES: usize = 48;

/// Whether the box of half extents `half` at `box_pose` overlaps (or
/// touches) `shape` at `pose`.
pub(crate) fn box_overlaps(box_pose: &Pose, half: Vector, pose: &Pose, shape: &dyn Shape) -> bool {
    let h = [f64::from(half.x), f64::from(half.y), f64::from(half.z)];
    let box_aabb = parry3d::shape::Cuboid::new(half).compute_aabb(box_pose);
    let inv = to_f64(&convert::iso(box_pose)).inverse();
    overlaps_in(&inv, &h, &box_aabb, pose, shape, box_pose)
}

fn overlaps_in(
    world_to_box: &Isometry3<f64>,
    h: &[f64; 3],
    box_aabb: &Aabb,
    pose: &Pose,
    shape: &dyn Shape,
    box_pose: &Pose,
) -> bool {
    if !shape.compute_aabb(pose).intersects(box_aabb) {
        return false;
    }
    if let Some(c) = shape.as_compound() {
        return c.shapes().iter().any(|(sub, s)| {
            overlaps_in(world_to_box, h, box_aabb, &(*pose * *sub), &**s, box_pose)
        });
    }
    // the piece's frame in the box's
    let t = world_to_box * to_f64(&convert::iso(pose));
    let v = |p: Vector| t * nalgebra::Point3::new(f64::from(p.x), f64::from(p.y), f64::from(p.z));
    let d = |p: Vector| t.rotation * Vector3::new(f64::from(p.x), f64::from(p.y), f64::from(p.z));
    if let Some(c) = shape.as_cuboid() {
        let e = c.half_extents;
        let verts: Vec<Vector3<f64>> = (0..8)
            .map(|i| {
                let s = |bit: usize, x: f32| if i & bit == 0 { -x } else { x };
                v(Vector::new(s(1, e.x), s(2, e.y), s(4, e.z))).coords
            })
            .collect();
        let axes = [Vector::X, Vector::Y, Vector::Z].map(d);
        return box_vs_polytope(h, &verts, &axes, &axes);
    }
    if let Some(c) = shape.as_convex_polyhedron() {
        let verts: Vec<Vector3<f64>> = c.points().iter().map(|p| v(*p).coords).collect();
        let normals: Vec<Vector3<f64>> = c.faces().iter().map(|f| d(f.normal)).collect();
        let edges: Vec<Vector3<f64>> = c.edges().iter().map(|e| d(e.dir)).collect();
        return box_vs_polytope(h, &verts, &normals, &edges);
    }
    if let Some(c) = shape.as_cylinder() {
        // the circumscribed prism about the local y axis
        let n = CYLINDER_SIDES;
        let step = std::f64::consts::TAU / n as f64;
        let r = f64::from(c.radius) / (0.5 * step).cos();
        let hh = f64::from(c.half_height);
        let mut verts = Vec::with_capacity(2 * n);
        let (mut normals, mut edges) = (Vec::with_capacity(n + 1), Vec::with_capacity(n + 1));
        for k in 0..n {
            let a = step * k as f64;
            for y in [-hh, hh] {
                verts.push(t * nalgebra::Point3::new(r * a.cos(), y, r * a.sin()));
            }
            let mid = a + 0.5 * step;
            normals.push(t.rotation * Vector3::new(mid.cos(), 0.0, mid.sin()));
            edges.push(t.rotation * Vector3::new(-mid.sin(), 0.0, mid.cos()));
        }
        normals.push(t.rotation * Vector3::y());
        edges.push(t.rotation * Vector3::y());
        let verts: Vec<Vector3<f64>> = verts.into_iter().map(|p| p.coords).collect();
        return box_vs_polytope(h, &verts, &normals, &edges);
    }
    if let Some(b) = shape.as_ball() {
        let c = v(Vector::ZERO).coords;
        let r = f64::from(b.radius);
        return dist2_to_box(h, &c) <= r * r;
    }
    if let Some(c) = shape.as_capsule() {
        let (a, b) = (v(c.segment.a).coords, v(c.segment.b).coords);
        let r = f64::from(c.radius);
        return segment_dist2_to_box(h, &a, &b) <= r * r;
    }
    let half = Vector::new(h[0] as f32, h[1] as f32, h[2] as f32);
    parry3d::query::intersection_test(box_pose, &parry3d::shape::Cuboid::new(half), pose, shape)
        .map(|r| r.intersecting)
        .unwrap_or(true)
}

/// Whether `a` at `pa` and `b` at `pb` overlap (or touch): some convex
/// piece of one overlaps some piece of the other (see the module docs).
pub(crate) fn shapes_overlap(pa: &Pose, a: &dyn Shape, pb: &Pose, b: &dyn Shape) -> bool {
    if !a.compute_aabb(pa).intersects(&b.compute_aabb(pb)) {
        return false;
    }
    let (mut ka, mut kb) = (Vec::new(), Vec::new());
    if !(pieces(pa, a, &mut ka) && pieces(pb, b, &mut kb)) {
        return parry3d::query::intersection_test(pa, a, pb, b)
            .map(|r| r.intersecting)
            .unwrap_or(true);
    }
    ka.iter().any(|(ba, ca)| {
        kb.iter()
            .any(|(bb, cb)| ba.intersects(bb) && gjk_distance(ca, cb) <= TOUCH_M)
    })
}

/// Distance at which two pieces count as touching, metres.
const TOUCH_M: f64 = 1e-9;

/// A convex piece posed in the world, in `f64`.
enum Convex {
    /// Half extents.
    Cuboid(Isometry3<f64>, Vector3<f64>),
    /// Vertices, world frame.
    Hull(Vec<Vector3<f64>>),
    /// About the local `y` axis: half height, radius.
    Cylinder(Isometry3<f64>, f64, f64),
    /// Centre, radius.
    Ball(Vector3<f64>, f64),
    /// Segment ends (world), radius.
    Capsule(Vector3<f64>, Vector3<f64>, f64),
}

impl Convex {
    /// The point of the piece furthest along `d` (non-zero).
    fn support(&self, d: &Vector3<f64>) -> Vector3<f64> {
        let unit = |d: &Vector3<f64>| d / d.norm().max(1e-300);
        match self {
            Convex::Cuboid(iso, h) => {
                let l = iso.rotation.inverse() * d;
                let s = |x: f64, h: f64| if x < 0.0 { -h } else { h };
                let p = Vector3::new(s(l.x, h.x), s(l.y, h.y), s(l.z, h.z));
                iso.rotation * p + iso.translation.vector
            }
            Convex::Hull(vs) => *vs
                .iter()
                .max_by(|a, b| a.dot(d).total_cmp(&b.dot(d)))
                .unwrap_or(&Vector3::zeros()),
            Convex::Cylinder(iso, hh, r) => {
                let l = iso.rotation.inverse() * d;
                let radial = Vector3::new(l.x, 0.0, l.z);
                let n = radial.norm();
                let rim = if n > 1e-300 {
                    radial * (r / n)
                } else {
                    Vector3::zeros()
                };
                let p = rim + Vector3::new(0.0, if l.y < 0.0 { -hh } else { *hh }, 0.0);
                iso.rotation * p + iso.translation.vector
            }
            Convex::Ball(c, r) => c + unit(d) * *r,
            Convex::Capsule(a, b, r) => {
                let end = if a.dot(d) >= b.dot(d) { a } else { b };
                end + unit(d) * *r
            }
        }
    }
}

/// The convex pieces of `shape` at `pose` with their world bounds into
/// `out`; `false` when a piece is of a kind not handled here.
fn pieces(pose: &Pose, shape: &dyn Shape, out: &mut Vec<(Aabb, Convex)>) -> bool {
    if let Some(c) = shape.as_compound() {
        return c
            .shapes()
            .iter()
            .all(|(sub, s)| pieces(&(*pose * *sub), &**s, out));
    }
    let iso = to_f64(&convert::iso(pose));
    let v = |p: Vector| {
        (iso * nalgebra::Point3::new(f64::from(p.x), f64::from(p.y), f64::from(p.z))).coords
    };
    let piece = if let Some(c) = shape.as_cuboid() {
        let e = c.half_extents;
        Convex::Cuboid(iso, Vector3::new(e.x, e.y, e.z).cast())
    } else if let Some(c) = shape.as_convex_polyhedron() {
        Convex::Hull(c.points().iter().map(|p| v(*p)).collect())
    } else if let Some(c) = shape.as_cylinder() {
        Convex::Cylinder(iso, f64::from(c.half_height), f64::from(c.radius))
    } else if let Some(b) = shape.as_ball() {
        Convex::Ball(v(Vector::ZERO), f64::from(b.radius))
    } else if let Some(c) = shape.as_capsule() {
        Convex::Capsule(v(c.segment.a), v(c.segment.b), f64::from(c.radius))
    } else {
        return false;
    };
    out.push((shape.compute_aabb(pose), piece));
    true
}

/// The distance between two convex pieces (0 when they overlap), by GJK
/// (see the module docs).
fn gjk_distance(a: &Convex, b: &Convex) -> f64 {
    let support = |d: &Vector3<f64>| a.support(d) - b.support(&-d);
    let mut simplex: Vec<Vector3<f64>> = vec![support(&Vector3::x())];
    let mut v = simplex[0];
    for _ in 0..128 {
        let vv = v.norm_squared();
        if vv <= TOUCH_M * TOUCH_M {
            return 0.0;
        }
        let w = support(&-v);
        // no support point gets nearer than this: converged
        if vv - v.dot(&w) <= 1e-10 * vv || simplex.iter().any(|s| (s - w).norm_squared() == 0.0) {
            return vv.sqrt();
        }
        simplex.push(w);
        let (closest, kept) = closest_on_simplex(&simplex);
        simplex = kept;
        v = closest;
        if simplex.len() == 4 {
            // the origin is inside the tetrahedron
            return 0.0;
        }
    }
    v.norm()
}

/// The point of the simplex `s` (1 to 4 points) nearest the origin, and the
/// smallest face of it that holds that point: every face's affine
/// projection of the origin with non-negative barycentric coordinates is a
/// candidate, the nearest wins.
fn closest_on_simplex(s: &[Vector3<f64>]) -> (Vector3<f64>, Vec<Vector3<f64>>) {
    let n = s.len();
    let mut best: Option<(f64, Vector3<f64>, u32)> = None;
    for mask in 1u32..(1 << n) {
        let idx: Vec<usize> = (0..n).filter(|i| mask & (1 << i) != 0).collect();
        let Some(p) = project_origin(&idx.iter().map(|&i| s[i]).collect::<Vec<_>>()) else {
            continue;
        };
        let d = p.norm_squared();
        // (a smaller face first on ties: the loop visits masks by value,
        // so compare the counts)
        let better = match best {
            None => true,
            Some((bd, _, bm)) => d < bd || (d == bd && mask.count_ones() < bm.count_ones()),
        };
        if better {
            best = Some((d, p, mask));
        }
    }
    match best {
        Some((_, p, mask)) => (
            p,
            (0..n)
                .filter(|i| mask & (1 << i) != 0)
                .map(|i| s[i])
                .collect(),
        ),
        None => (s[0], vec![s[0]]),
    }
}

/// The projection of the origin onto the affine hull of `pts` (1 to 4
/// points) when it lies in their convex hull (every barycentric coordinate
/// `≥ −1e-12`), else `None` (also for a degenerate face).
fn project_origin(pts: &[Vector3<f64>]) -> Option<Vector3<f64>> {
    let p0 = pts[0];
    let k = pts.len() - 1;
    if k == 0 {
        return Some(p0);
    }
    // minimise |p0 + Σ λᵢ eᵢ|²: G λ = −(eᵢ · p0)
    let e: Vec<Vector3<f64>> = pts[1..].iter().map(|p| p - p0).collect();
    let mut g = [[0.0f64; 4]; 3];
    for i in 0..k {
        for j in 0..k {
            g[i][j] = e[i].dot(&e[j]);
        }
        g[i][3] = -e[i].dot(&p0);
    }
    // Gaussian elimination with partial pivoting
    let scale = (0..k).map(|i| g[i][i]).fold(0.0f64, f64::max);
    for c in 0..k {
        let piv = (c..k).max_by(|&x, &y| g[x][c].abs().total_cmp(&g[y][c].abs()))?;
        if g[piv][c].abs() <= 1e-14 * scale.max(1e-300) {
            return None;
        }
        g.swap(c, piv);
        for r in 0..k {
            if r != c {
                let f = g[r][c] / g[c][c];
                let pivot_row = g[c];
                for (x, p) in g[r].iter_mut().zip(pivot_row).skip(c) {
                    *x -= f * p;
                }
            }
        }
    }
    let lam: Vec<f64> = (0..k).map(|i| g[i][3] / g[i][i]).collect();
    let l0 = 1.0 - lam.iter().sum::<f64>();
    if l0 < -1e-12 || lam.iter().any(|&l| l < -1e-12) {
        return None;
    }
    Some(
        p0 + e
            .iter()
            .zip(&lam)
            .map(|(e, l)| e * *l)
            .sum::<Vector3<f64>>(),
    )
}

fn to_f64(iso: &Isometry3<f32>) -> Isometry3<f64> {
    iso.cast::<f64>()
}

/// Separating-axis test of the box `[−h, h]` against the convex polytope
/// with vertices `verts`, face normals `normals` and edge directions
/// `edges` (all in the box's frame). Touching counts as overlapping.
fn box_vs_polytope(
    h: &[f64; 3],
    verts: &[Vector3<f64>],
    normals: &[Vector3<f64>],
    edges: &[Vector3<f64>],
) -> bool {
    let separates = |a: &Vector3<f64>| {
        let len = a.norm();
        if len < 1e-12 {
            return false;
        }
        let a = a / len;
        let r = h[0] * a.x.abs() + h[1] * a.y.abs() + h[2] * a.z.abs();
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for p in verts {
            let s = p.dot(&a);
            lo = lo.min(s);
            hi = hi.max(s);
        }
        lo > r || hi < -r
    };
    let box_axes = [Vector3::x(), Vector3::y(), Vector3::z()];
    if box_axes.iter().any(separates) || normals.iter().any(separates) {
        return false;
    }
    !box_axes
        .iter()
        .any(|u| edges.iter().any(|e| separates(&u.cross(e))))
}

/// Squared distance from `p` to the box `[−h, h]`.
fn dist2_to_box(h: &[f64; 3], p: &Vector3<f64>) -> f64 {
    (0..3).map(|i| (p[i].abs() - h[i]).max(0.0).powi(2)).sum()
}

/// Least squared distance from the segment `a b` to the box `[−h, h]` (the
/// distance is convex along the segment: golden-section search).
fn segment_dist2_to_box(h: &[f64; 3], a: &Vector3<f64>, b: &Vector3<f64>) -> f64 {
    let f = |t: f64| dist2_to_box(h, &(a + (b - a) * t));
    let g = 0.5 * (5f64.sqrt() - 1.0);
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    let (mut x1, mut x2) = (hi - g * (hi - lo), lo + g * (hi - lo));
    let (mut f1, mut f2) = (f(x1), f(x2));
    for _ in 0..80 {
        if f1 <= f2 {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - g * (hi - lo);
            f1 = f(x1);
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + g * (hi - lo);
            f2 = f(x2);
        }
    }
    f(0.0).min(f(1.0)).min(f1).min(f2)
}

#[cfg(test)]
mod tests {
    use super::*;
    use parry3d::math::Rot3;
    use parry3d::shape::{
        Ball, Capsule, Compound, ConvexPolyhedron, Cuboid, Cylinder, SharedShape,
    };

    /// A segment of a cup's wall (5 mm thick, 100 mm tall) and a palm 3.5 mm
    /// above it: parry's GJK calls them intersecting (distance 0) at metre
    /// scale; they are apart, and overlap once the palm has moved 7 mm
    /// toward the segment (along the line between their closest points).
    #[test]
    fn a_palm_above_a_thin_wall_segment_is_apart() {
        let pts = [
            [0.1322902f32, 0.22447091, 0.0],
            [0.1317196, 0.22943825, 0.0],
            [0.13183373, 0.22844477, 0.1],
            [0.13126312, 0.23341212, 0.1],
            [0.120773815, 0.22077276, 0.0],
            [0.11834574, 0.22514361, 0.0],
            [0.11883135, 0.22426945, 0.1],
            [0.11640327, 0.2286403, 0.1],
        ];
        let v: Vec<Vector> = pts.iter().map(|p| Vector::new(p[0], p[1], p[2])).collect();
        let hull = ConvexPolyhedron::from_convex_hull(&v).unwrap();
        let q = Rot3::from_xyzw(-0.9099187, 0.40427202, 0.08692916, 0.032487236).normalize();
        let half = Vector::new(0.024186362, 0.01, 0.01);
        let toward = Vector::new(0.00102, 0.00166, -0.00293).normalize();
        let at = |s: f32| {
            Pose::from_parts(
                Vector::new(0.11323236, 0.21292926, 0.11243985) + toward * s,
                q,
            )
        };
        assert!(!box_overlaps(&at(0.0), half, &Pose::IDENTITY, &hull));
        assert!(box_overlaps(&at(0.007), half, &Pose::IDENTITY, &hull));
        let palm = Cuboid::new(half);
        assert!(!shapes_overlap(&at(0.0), &palm, &Pose::IDENTITY, &hull));
        assert!(shapes_overlap(&at(0.007), &palm, &Pose::IDENTITY, &hull));
        // the same pair ten times larger, where parry is right, agrees
        let big: Vec<Vector> = v.iter().map(|p| *p * 10.0).collect();
        let big = ConvexPolyhedron::from_convex_hull(&big).unwrap();
        let scaled = |dz: f32| {
            let p = at(dz);
            Pose::from_parts(p.translation * 10.0, p.rotation)
        };
        for dz in [0.0f32, 0.007] {
            let parry = parry3d::query::intersection_test(
                &scaled(dz),
                &Cuboid::new(half * 10.0),
                &Pose::IDENTITY,
                &big,
            )
            .unwrap()
            .intersecting;
            assert_eq!(parry, box_overlaps(&at(dz), half, &Pose::IDENTITY, &hull));
        }
    }

    /// Deterministic uniform numbers in `[0, 1)`.
    fn uniform(seed: u64) -> impl FnMut() -> f32 {
        let mut s = seed;
        move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 40) as f32 / (1u64 << 24) as f32
        }
    }

    /// One piece of each kind the models use, `k` times the size.
    fn piece_kinds(k: f32) -> Vec<SharedShape> {
        let mut next = uniform(5);
        let hull_pts: Vec<Vector> = (0..12)
            .map(|_| Vector::new(next() * 0.03, next() * 0.005, next() * 0.08) * k)
            .collect();
        vec![
            SharedShape::new(Cuboid::new(Vector::new(0.02, 0.004, 0.05) * k)),
            SharedShape::new(ConvexPolyhedron::from_convex_hull(&hull_pts).unwrap()),
            SharedShape::new(Cylinder::new(0.05 * k, 0.012 * k)),
            SharedShape::new(Ball::new(0.015 * k)),
            SharedShape::new(Capsule::new(
                Vector::new(-0.03, 0.0, 0.01) * k,
                Vector::new(0.04, 0.01, -0.02) * k,
                0.004 * k,
            )),
        ]
    }

    /// parry's distance and penetration depth (0 when apart) of `a` at `pa`
    /// and `b` at `pb`, both given ten times their size, in metres of the
    /// original size.
    fn parry_x10(pa: &Pose, a: &dyn Shape, pb: &Pose, b: &dyn Shape) -> (f32, f32) {
        let big = |p: &Pose| Pose::from_parts(p.translation * 10.0, p.rotation);
        let d = parry3d::query::distance(&big(pa), a, &big(pb), b)
            .unwrap()
            .distance
            / 10.0;
        let pen = parry3d::query::contact(&big(pa), a, &big(pb), b, 0.0)
            .unwrap()
            .map_or(0.0, |c| -c.dist / 10.0);
        (d, pen)
    }

    /// Random boxes near each kind of piece agree with parry's answer on the
    /// same pair scaled to ten times its size (where its tolerances are far
    /// below the gaps), except within 0.2 mm of touching; a compound
    /// overlaps exactly when one of its pieces does.
    #[test]
    fn agrees_with_parry_at_a_scale_where_it_is_exact() {
        let mut next = uniform(7);
        let shapes: Vec<(SharedShape, SharedShape)> = piece_kinds(1.0)
            .into_iter()
            .zip(piece_kinds(10.0))
            .collect();
        let (mut hits, mut misses) = (0, 0);
        for (small, large) in &shapes {
            for _ in 0..400 {
                let axis = Vector::new(next() - 0.5, next() - 0.5, next() - 0.5).normalize();
                let q = Rot3::from_axis_angle(axis, next() * 6.0);
                let half = Vector::new(0.005 + 0.02 * next(), 0.01, 0.004 + 0.03 * next());
                let centre = Vector::new(next() - 0.5, next() - 0.5, next() - 0.5) * 0.12
                    + Vector::new(0.4, -0.2, 0.7);
                let box_pose = Pose::from_parts(centre, q);
                let qs = Rot3::from_axis_angle(Vector::new(0.2, 0.9, 0.1).normalize(), 0.8);
                let pose = Pose::from_parts(Vector::new(0.4, -0.2, 0.7), qs);
                let (d, pen) = parry_x10(&box_pose, &Cuboid::new(half * 10.0), &pose, &**large);
                let ours = box_overlaps(&box_pose, half, &pose, &**small);
                if d > 2e-4 {
                    misses += 1;
                    assert!(!ours, "apart by {d} m, reported overlapping");
                } else if pen > 2e-4 {
                    hits += 1;
                    assert!(ours, "{pen} m deep, reported apart");
                }
                // the same piece inside a compound, beside a far one
                let far = SharedShape::new(Ball::new(0.01));
                let comp = Compound::new(vec![
                    (Pose::IDENTITY, small.clone()),
                    (
                        Pose::from_parts(Vector::new(5.0, 0.0, 0.0), Rot3::IDENTITY),
                        far,
                    ),
                ]);
                assert_eq!(box_overlaps(&box_pose, half, &pose, &comp), ours);
            }
        }
        // both outcomes were exercised
        assert!(hits > 100 && misses > 100, "{hits} hits, {misses} misses");
    }

    /// Pairs of pieces of every kind, posed at random near each other, agree
    /// with parry on the pair scaled ×10 (outside 0.2 mm of touching), and
    /// with the box test where one of them is a box.
    #[test]
    fn piece_pairs_agree_with_parry_at_a_scale_where_it_is_exact() {
        let mut next = uniform(11);
        let (small, large) = (piece_kinds(1.0), piece_kinds(10.0));
        let (mut hits, mut misses) = (0, 0);
        for i in 0..small.len() {
            for j in 0..small.len() {
                for _ in 0..120 {
                    let axis = Vector::new(next() - 0.5, next() - 0.5, next() - 0.5).normalize();
                    let pa = Pose::from_parts(
                        Vector::new(next() - 0.5, next() - 0.5, next() - 0.5) * 0.1
                            + Vector::new(0.4, -0.2, 0.7),
                        Rot3::from_axis_angle(axis, next() * 6.0),
                    );
                    let pb = Pose::from_parts(
                        Vector::new(0.4, -0.2, 0.7),
                        Rot3::from_axis_angle(Vector::new(0.2, 0.9, 0.1).normalize(), 0.8),
                    );
                    let (d, pen) = parry_x10(&pa, &*large[i], &pb, &*large[j]);
                    let ours = shapes_overlap(&pa, &*small[i], &pb, &*small[j]);
                    if d > 2e-4 {
                        misses += 1;
                        assert!(
                            !ours,
                            "pieces {i}, {j}: apart by {d} m, reported overlapping"
                        );
                    } else if pen > 2e-4 {
                        hits += 1;
                        assert!(ours, "pieces {i}, {j}: {pen} m deep, reported apart");
                    }
                    // (the box test's cylinder is a prism, slightly larger)
                    if let Some(c) = small[i].as_cuboid()
                        && j != 2
                    {
                        assert_eq!(box_overlaps(&pa, c.half_extents, &pb, &*small[j]), ours);
                    }
                }
            }
        }
        assert!(hits > 300 && misses > 300, "{hits} hits, {misses} misses");
    }
}
