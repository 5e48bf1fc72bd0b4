//! Exact ray casts against the scene's pieces.
//!
//! parry's ray cast on a `ConvexPolyhedron` is a GJK iteration on its
//! support points, which can stop millimetres short of the surface on hulls
//! with many near-coplanar faces. Hulls are therefore cast exactly here by
//! clipping the ray against their face planes (Kay–Kajiya on planes):
//! with face normals `nᵢ` and offsets `dᵢ`, the ray `o + t·r` is inside
//! where every `nᵢ·(o + t r) ≤ dᵢ`; it enters at the largest `t` of the
//! planes it crosses inward (`nᵢ·r < 0`) and leaves at the smallest of the
//! others. Cylinders (also GJK-cast by parry) are cast analytically.
//! Every other shape uses parry's analytic ray cast.

use parry3d::math::{Pose, Vector};
use parry3d::query::Ray;
use parry3d::shape::{Compound, ConvexPolyhedron, Cylinder, SharedShape};

/// Ray (piece-local) against a convex polyhedron: `(t, local normal)`.
fn hull_cast(c: &ConvexPolyhedron, ray: &Ray, max_t: f32) -> Option<(f32, Vector)> {
    let (mut t_in, mut t_out) = (0.0f32, max_t);
    let mut normal = None;
    let pts = c.points();
    let adj = c.vertices_adj_to_face();
    for f in c.faces() {
        let v = pts[*adj.get(f.first_vertex_or_edge as usize)? as usize];
        let n = f.normal;
        let dist = n.dot(ray.origin - v);
        let denom = n.dot(ray.dir);
        if denom.abs() < 1e-12 {
            if dist > 0.0 {
                return None;
            }
            continue;
        }
        let t = -dist / denom;
        if denom < 0.0 {
            if t > t_in {
                t_in = t;
                normal = Some(n);
            }
        } else if t < t_out {
            t_out = t;
        }
        if t_in > t_out {
            return None;
        }
    }
    // origin inside (solid cast): t = 0, normal against the ray
    Some((t_in, normal.unwrap_or(-ray.dir)))
}

/// Ray (piece-local) against a cylinder along local `y` (radius `r`, half
/// height `h`): the side solves `(ox + t rx)² + (oz + t rz)² = r²`, the caps
/// `oy + t ry = ±h`; a solid cast from inside gives `t = 0`.
fn cylinder_cast(c: &Cylinder, ray: &Ray, max_t: f32) -> Option<(f32, Vector)> {
    let (r, h) = (c.radius, c.half_height);
    let (o, d) = (ray.origin, ray.dir);
    if o.x * o.x + o.z * o.z <= r * r && o.y.abs() <= h {
        return Some((0.0, -d));
    }
    let mut best: Option<(f32, Vector)> = None;
    let mut take = |t: f32, n: Vector| {
        if (0.0..=max_t).contains(&t) && best.is_none_or(|b| t < b.0) {
            best = Some((t, n));
        }
    };
    let a = d.x * d.x + d.z * d.z;
    if a > 1e-12 {
        let b = o.x * d.x + o.z * d.z;
        let cc = o.x * o.x + o.z * o.z - r * r;
        let disc = b * b - a * cc;
        if disc >= 0.0 {
            let t = (-b - disc.sqrt()) / a;
            let p = o + d * t;
            if p.y.abs() <= h {
                take(t, Vector::new(p.x, 0.0, p.z) / r);
            }
        }
    }
    if d.y.abs() > 1e-12 {
        for s in [-1.0f32, 1.0] {
            let t = (s * h - o.y) / d.y;
            let p = o + d * t;
            if p.x * p.x + p.z * p.z <= r * r {
                take(t, Vector::new(0.0, s, 0.0));
            }
        }
    }
    best
}

/// Ray (world) against one piece at `pose`: `(t, world normal)`.
pub(crate) fn cast_piece(
    pose: &Pose,
    shape: &SharedShape,
    ray: &Ray,
    max_t: f32,
) -> Option<(f32, Vector)> {
    if let Some(c) = shape.as_convex_polyhedron() {
        let local = ray.inverse_transform_by(pose);
        hull_cast(c, &local, max_t).map(|(t, n)| (t, pose.rotation * n))
    } else if let Some(c) = shape.as_cylinder() {
        let local = ray.inverse_transform_by(pose);
        cylinder_cast(c, &local, max_t).map(|(t, n)| (t, pose.rotation * n))
    } else {
        shape
            .cast_ray_and_get_normal(pose, ray, max_t, true)
            .map(|h| (h.time_of_impact, h.normal))
    }
}

/// Ray (world) against a compound placed at `pose` (`None`: the compound is
/// in world coordinates): `(piece index, t, world normal)`, through the
/// compound's BVH.
pub(crate) fn cast_compound(
    c: &Compound,
    pose: Option<&Pose>,
    ray: &Ray,
    max_t: f32,
) -> Option<(u32, f32, Vector)> {
    let local = match pose {
        Some(p) => ray.inverse_transform_by(p),
        None => *ray,
    };
    let shapes = c.shapes();
    let (id, t) = c.bvh().cast_ray(&local, max_t, |i, best| {
        let (pp, s) = shapes.get(i as usize)?;
        cast_piece(pp, s, &local, best).map(|h| h.0)
    })?;
    let (pp, s) = shapes.get(id as usize)?;
    let (_, n) = cast_piece(pp, s, &local, max_t)?;
    let n = match pose {
        Some(p) => p.rotation * n,
        None => n,
    };
    Some((id, t, n))
}

/// Distance from a world point to a piece at `pose` (0 inside). Exact for
/// primitives (parry); for hulls the largest signed face-plane distance,
/// which equals the Euclidean distance off the face interiors and is a
/// lower bound near edges and vertices (parry's GJK projection on hulls can
/// be off by millimetres, like its ray cast).
pub(crate) fn piece_distance(pose: &Pose, shape: &SharedShape, p: Vector) -> f32 {
    if let Some(c) = shape.as_convex_polyhedron() {
        let lp = pose.inverse_transform_point(p);
        let pts = c.points();
        let adj = c.vertices_adj_to_face();
        let mut worst = f32::NEG_INFINITY;
        for f in c.faces() {
            if let Some(&vid) = adj.get(f.first_vertex_or_edge as usize) {
                worst = worst.max(f.normal.dot(lp - pts[vid as usize]));
            }
        }
        worst.max(0.0)
    } else if let Some(c) = shape.as_cylinder() {
        let lp = pose.inverse_transform_point(p);
        let dr = (lp.x * lp.x + lp.z * lp.z).sqrt() - c.radius;
        let dy = lp.y.abs() - c.half_height;
        if dr > 0.0 && dy > 0.0 {
            (dr * dr + dy * dy).sqrt()
        } else {
            dr.max(dy).max(0.0)
        }
    } else {
        shape.distance_to_point(pose, p, true)
    }
}
