//! Exact ray casts against the scene's pieces.
//!
//! parry's ray cast on a `ConvexPolyhedron` is a GJK iteration on its
//! support points, which can stop millimetres short of the surface on hulls
//! with many near-coplanar faces. Hulls are therefore cast exactly here by
//! clipping the ray against their face planes (Kay–Kajiya on planes):
//! with face normals `nᵢ` and offsets `dᵢ`, the ray `o + t·r` is inside
//! where every `nᵢ·(o + t r) ≤ dᵢ`; it enters at the largest `t` of the
//! planes it crosses inward (`nᵢ·r < 0`) and leaves at the smallest of the
//! others. Cylinders (also GJK-cast by parry) are cast analytically, and
//! boxes (the fixtures) by the slab method without parry's shape dispatch.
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

/// Ray (piece-local) against a box of half extents `he` (slab method):
/// along each axis the ray is inside for `t ∈ [(−he − o)/d, (he − o)/d]`;
/// it enters at the largest lower end (normal: that axis, against the ray)
/// and must not have left before. `None` also when the origin is inside
/// (the caller then uses parry's solid cast).
fn cuboid_cast(he: Vector, ray: &Ray, max_t: f32) -> Option<(f32, Vector)> {
    let (o, d) = (ray.origin.to_array(), ray.dir.to_array());
    let h = he.to_array();
    let (mut t_in, mut t_out) = (f32::NEG_INFINITY, f32::INFINITY);
    let mut axis = 0usize;
    for i in 0..3 {
        if d[i].abs() < 1e-12 {
            if o[i].abs() > h[i] {
                return None;
            }
            continue;
        }
        let inv = 1.0 / d[i];
        let (a, b) = ((-h[i] - o[i]) * inv, (h[i] - o[i]) * inv);
        let (near, far) = if a < b { (a, b) } else { (b, a) };
        if near > t_in {
            t_in = near;
            axis = i;
        }
        t_out = t_out.min(far);
    }
    if t_in < 0.0 || t_in > t_out || t_in > max_t {
        return None;
    }
    let mut n = [0.0f32; 3];
    n[axis] = if d[axis] > 0.0 { -1.0 } else { 1.0 };
    Some((t_in, Vector::from_array(n)))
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
    } else if let Some(c) = shape.as_cuboid() {
        let local = ray.inverse_transform_by(pose);
        let inside = local.origin.abs().cmple(c.half_extents).all();
        if inside {
            shape
                .cast_ray_and_get_normal(pose, ray, max_t, true)
                .map(|h| (h.time_of_impact, h.normal))
        } else {
            cuboid_cast(c.half_extents, &local, max_t).map(|(t, n)| (t, pose.rotation * n))
        }
    } else {
        shape
            .cast_ray_and_get_normal(pose, ray, max_t, true)
            .map(|h| (h.time_of_impact, h.normal))
    }
}

/// Ray (world) against a compound placed at `pose` (`None`: the compound is
/// in world coordinates): `(piece index, t, world normal)`, through the
/// compound's BVH (the reference the camera's [`ScreenIndex`] is tested against).
#[cfg(test)]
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

/// One candidate piece of a screen tile: the piece's pixel rectangle
/// (inclusive) and a lower bound on the distance of any of its hits.
#[derive(Debug, Clone, Copy)]
struct Candidate {
    piece: u32,
    u0: u16,
    u1: u16,
    v0: u16,
    v1: u16,
    /// Distance from the camera centre to the piece's world AABB, minus a
    /// small margin: no ray can hit the piece closer than this.
    min_t: f32,
}

/// A screen-space index of a compound's pieces for one camera: each piece's
/// world AABB is projected (its 8 corners, `u = f_x x/z + c_x`,
/// `v = f_y y/z + c_y` in the optical frame) to a pixel rectangle grown by
/// one pixel, and each `TILE × TILE` tile lists the pieces whose rectangle
/// touches it, nearest AABB first. A pixel's ray is cast only against its
/// tile's candidates whose rectangle covers the pixel, stopping at the first
/// candidate whose AABB lies beyond the nearest hit so far. A piece whose
/// AABB reaches behind the camera's plane (`z ≤ ε`) covers the whole image.
pub(crate) struct ScreenIndex {
    /// Per piece: the box fast path (axis-aligned box at a pure
    /// translation: world centre and half extents), resolved once.
    boxes: Vec<Option<(Vector, Vector)>>,
    tiles_x: usize,
    /// CSR: candidates of tile `i` are `cands[start[i]..start[i + 1]]`.
    start: Vec<u32>,
    cands: Vec<Candidate>,
}

const TILE: usize = 16;

impl ScreenIndex {
    /// `world_to_cam(p)` maps a world point to the optical frame.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn new(
        c: &Compound,
        world_to_cam: impl Fn(Vector) -> Vector,
        origin: Vector,
        (fx, fy, cx, cy): (f32, f32, f32, f32),
        (w, h): (usize, usize),
        max_t: f32,
    ) -> Self {
        let tiles_x = w.div_ceil(TILE);
        let tiles_y = h.div_ceil(TILE);
        let (umax, vmax) = (w.saturating_sub(1) as f32, h.saturating_sub(1) as f32);
        let mut per_piece: Vec<Candidate> = Vec::with_capacity(c.shapes().len());
        for (i, (pose, shape)) in c.shapes().iter().enumerate() {
            let aabb = shape.compute_aabb(pose);
            let (mn, mx) = (aabb.mins, aabb.maxs);
            let closest = origin.clamp(mn, mx);
            let min_t = (closest - origin).length() - 1e-4;
            if !min_t.is_finite() || min_t > max_t {
                continue;
            }
            let (mut a0, mut a1, mut b0, mut b1) = (
                f32::INFINITY,
                f32::NEG_INFINITY,
                f32::INFINITY,
                f32::NEG_INFINITY,
            );
            let (mut behind, mut all_behind) = (false, true);
            for k in 0..8 {
                let p = Vector::new(
                    if k & 1 == 0 { mn.x } else { mx.x },
                    if k & 2 == 0 { mn.y } else { mx.y },
                    if k & 4 == 0 { mn.z } else { mx.z },
                );
                let q = world_to_cam(p);
                if q.z >= 0.0 {
                    all_behind = false;
                }
                if q.z <= 1e-4 {
                    behind = true;
                    continue;
                }
                let (u, v) = (fx * q.x / q.z + cx, fy * q.y / q.z + cy);
                a0 = a0.min(u);
                a1 = a1.max(u);
                b0 = b0.min(v);
                b1 = b1.max(v);
            }
            if all_behind {
                // every ray goes forward (optical z grows along it)
                continue;
            }
            let (u0, u1, v0, v1) = if behind {
                (0.0, umax, 0.0, vmax)
            } else {
                (
                    (a0.floor() - 1.0).max(0.0),
                    (a1.ceil() + 1.0).min(umax),
                    (b0.floor() - 1.0).max(0.0),
                    (b1.ceil() + 1.0).min(vmax),
                )
            };
            if !(u0 <= u1 && v0 <= v1) {
                continue; // off screen (or NaN)
            }
            per_piece.push(Candidate {
                piece: i as u32,
                u0: u0 as u16,
                u1: u1 as u16,
                v0: v0 as u16,
                v1: v1 as u16,
                min_t,
            });
        }
        // nearest first; ties by piece index (stable sort)
        per_piece.sort_by(|a, b| a.min_t.total_cmp(&b.min_t));
        let n_tiles = tiles_x * tiles_y;
        let mut count = vec![0u32; n_tiles + 1];
        let tile_range = |c: &Candidate| {
            (
                usize::from(c.u0) / TILE..=usize::from(c.u1) / TILE,
                usize::from(c.v0) / TILE..=usize::from(c.v1) / TILE,
            )
        };
        for c in &per_piece {
            let (tx, ty) = tile_range(c);
            for y in ty {
                for x in tx.clone() {
                    count[y * tiles_x + x + 1] += 1;
                }
            }
        }
        for i in 0..n_tiles {
            count[i + 1] += count[i];
        }
        let start = count;
        let mut fill: Vec<u32> = start[..n_tiles].to_vec();
        let mut cands = vec![
            Candidate {
                piece: 0,
                u0: 0,
                u1: 0,
                v0: 0,
                v1: 0,
                min_t: 0.0,
            };
            start[n_tiles] as usize
        ];
        for c in &per_piece {
            let (tx, ty) = tile_range(c);
            for y in ty {
                for x in tx.clone() {
                    let slot = &mut fill[y * tiles_x + x];
                    cands[*slot as usize] = *c;
                    *slot += 1;
                }
            }
        }
        let boxes = c
            .shapes()
            .iter()
            .map(|(pose, shape)| {
                let cub = shape.as_cuboid()?;
                (pose.rotation == parry3d::math::Rot3::IDENTITY)
                    .then_some((pose.translation, cub.half_extents))
            })
            .collect();
        ScreenIndex {
            boxes,
            tiles_x,
            start,
            cands,
        }
    }

    /// The nearest hit of pixel `(u, v)`'s world ray: `(piece index, t,
    /// world normal)`, as [`cast_compound`] with no pose would give.
    pub(crate) fn cast(
        &self,
        c: &Compound,
        u: usize,
        v: usize,
        ray: &Ray,
        max_t: f32,
    ) -> Option<(u32, f32, Vector)> {
        let tile = (v / TILE) * self.tiles_x + u / TILE;
        let (a, b) = (
            *self.start.get(tile)? as usize,
            *self.start.get(tile + 1)? as usize,
        );
        let shapes = c.shapes();
        let (uu, vv) = (u as u16, v as u16);
        let mut best: Option<(u32, f32, Vector)> = None;
        let mut best_t = max_t;
        for cand in self.cands.get(a..b)? {
            if cand.min_t > best_t {
                break;
            }
            if uu < cand.u0 || uu > cand.u1 || vv < cand.v0 || vv > cand.v1 {
                continue;
            }
            let hit = match self.boxes.get(cand.piece as usize) {
                // identity rotation: the local ray is the world ray shifted
                Some(Some((centre, he))) if !(ray.origin - *centre).abs().cmple(*he).all() => {
                    cuboid_cast(*he, &Ray::new(ray.origin - *centre, ray.dir), best_t)
                }
                _ => {
                    let Some((pp, s)) = shapes.get(cand.piece as usize) else {
                        continue;
                    };
                    cast_piece(pp, s, ray, best_t)
                }
            };
            if let Some((t, n)) = hit
                && (best.is_none() || t < best_t)
            {
                best_t = t;
                best = Some((cand.piece, t, n));
            }
        }
        best
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use parry3d::math::Rot3;
    use parry3d::query::RayCast;
    use parry3d::shape::Cuboid;

    /// The slab cast of a posed box agrees with parry's analytic cuboid cast
    /// (hit or miss, distance, normal) on rays from every side.
    #[test]
    fn cuboid_cast_matches_parry() {
        let he = Vector::new(0.6, 0.8, 0.02);
        let cube = Cuboid::new(he);
        let shape = SharedShape::new(cube);
        let pose = Pose::from_parts(Vector::new(0.3, -0.1, -0.02), Rot3::from_rotation_z(0.3));
        let (mut hits, mut misses) = (0, 0);
        for i in 0..20 {
            for j in 0..20 {
                for k in 0..6 {
                    let origin = Vector::new(
                        -1.5 + 3.0 * (k as f32 / 5.0),
                        -1.0 + 0.1 * j as f32,
                        if k % 2 == 0 { 0.7 } else { -0.5 },
                    );
                    let target = Vector::new(-1.0 + 0.1 * i as f32, -1.0 + 0.1 * j as f32, 0.0);
                    let ray = Ray::new(origin, (target - origin).normalize());
                    let ours = cast_piece(&pose, &shape, &ray, 5.0);
                    let theirs = cube
                        .cast_ray_and_get_normal(&pose, &ray, 5.0, true)
                        .map(|h| (h.time_of_impact, h.normal));
                    match (ours, theirs) {
                        (None, None) => misses += 1,
                        (Some((ta, na)), Some((tb, nb))) => {
                            hits += 1;
                            assert!((ta - tb).abs() < 1e-5, "{ta} vs {tb}");
                            assert!((na - nb).length() < 1e-4, "{na} vs {nb}");
                        }
                        _ => panic!("{ours:?} vs {theirs:?} for {ray:?}"),
                    }
                }
            }
        }
        assert!(hits > 100 && misses > 100, "{hits} hits, {misses} misses");
    }
}
