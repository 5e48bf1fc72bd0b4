//! The gripper's collision model and collision queries against a cloud.
//!
//! The model is [`Gripper::boxes`] (both fingers and the palm) plus the
//! approach path: the fingers and the palm swept back along `−z` (the
//! approach axis points from the palm toward the object) by `sweep_m`, the
//! distance the open hand travels in a straight line before it reaches the
//! grasp pose. Every box is inflated by `margin_m` on each side. The free
//! space between the fingers (the closing region) is *not* part of the
//! model: the object is supposed to be there.

use kiddo::immutable::float::kdtree::ImmutableKdTree;
use langgrasp_core::{Grasp, Gripper, GripperBox};
use nalgebra::{Point3, Vector3};

/// The kd-tree of this crate: `f32` positions, `u32` point indices.
pub(crate) type Tree = ImmutableKdTree<f32, u32, 3, 32>;

/// Builds a kd-tree over positions (at most `u32::MAX` points, checked by
/// the callers).
pub(crate) fn build_tree(points: &[Point3<f32>]) -> Tree {
    let coords: Vec<[f32; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
    Tree::new_from_slice(&coords)
}

/// The collision boxes of a gripper opened to `width_m` with its fingertips
/// `depth_m` past the grasp origin, in the grasp frame: `[left finger,
/// right finger, palm]`, each swept back along `−z` by `sweep_m` (the
/// finger box then covers `z ∈ [depth − L − sweep, depth]`, the palm
/// `z ∈ [depth − L − palm − sweep, depth − L]`) and inflated by `margin_m`.
pub fn collision_boxes(
    gripper: &Gripper,
    width_m: f32,
    depth_m: f32,
    sweep_m: f32,
    margin_m: f32,
) -> [GripperBox; 3] {
    let b = gripper.boxes(width_m, depth_m);
    let sweep = |bx: GripperBox| GripperBox {
        center: bx.center - Vector3::z() * (sweep_m * 0.5),
        half_extents: bx.half_extents + Vector3::new(margin_m, margin_m, margin_m + sweep_m * 0.5),
    };
    [sweep(b.left_finger), sweep(b.right_finger), sweep(b.palm)]
}

/// A cloud prepared for gripper collision queries: the points binned in a
/// uniform grid (counting sort, cells of [`GRID_CELL_M`] or larger so that
/// no side has more than [`GRID_MAX_SIDE`] cells). A query visits, for each
/// swept box, the cells overlapping the box's world-frame bounding box,
/// skips those whose bounding sphere misses the box, tests the points of
/// the others and stops at the first point inside.
pub struct CollisionChecker {
    grid: PointGrid,
    gripper: Gripper,
    sweep_m: f32,
    margin_m: f32,
}

impl std::fmt::Debug for CollisionChecker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CollisionChecker")
            .field("points", &self.grid.len())
            .field("gripper", &self.gripper)
            .field("sweep_m", &self.sweep_m)
            .field("margin_m", &self.margin_m)
            .finish()
    }
}

impl CollisionChecker {
    /// Prepares `points` for queries with the given gripper, approach sweep
    /// and margin (metres). Points that are not finite are ignored.
    pub fn new(points: Vec<Point3<f32>>, gripper: Gripper, sweep_m: f32, margin_m: f32) -> Self {
        CollisionChecker {
            grid: PointGrid::new(&points, None),
            gripper,
            sweep_m,
            margin_m,
        }
    }

    /// Number of points checked against.
    pub fn len(&self) -> usize {
        self.grid.len()
    }

    /// Whether there is nothing to collide with.
    pub fn is_empty(&self) -> bool {
        self.grid.len() == 0
    }

    /// Whether any point lies inside the swept, inflated gripper of `grasp`.
    pub fn collides(&self, grasp: &Grasp) -> bool {
        let boxes = collision_boxes(
            &self.gripper,
            grasp.width_m,
            grasp.depth_m,
            self.sweep_m,
            self.margin_m,
        );
        boxes.iter().any(|b| self.grid.any_in_box(grasp, b))
    }
}

/// Cells of a [`CollisionChecker`] grid, metres (at least).
pub const GRID_CELL_M: f32 = 0.02;
/// Most cells along a side of a [`CollisionChecker`] grid.
pub const GRID_MAX_SIDE: usize = 128;

/// Points binned in a dense uniform grid (compressed rows: the points of
/// cell `k` are `points[start[k]..start[k + 1]]`).
#[derive(Debug, Clone)]
pub(crate) struct PointGrid {
    points: Vec<Point3<f32>>,
    start: Vec<u32>,
    lo: Vector3<f32>,
    cell: f32,
    dims: [usize; 3],
}

impl PointGrid {
    /// Bins the finite `points` (only those inside `bounds`, when given).
    pub(crate) fn new(
        points: &[Point3<f32>],
        bounds: Option<(Vector3<f32>, Vector3<f32>)>,
    ) -> PointGrid {
        let inside = |p: &Point3<f32>| {
            p.coords.iter().all(|c| c.is_finite())
                && bounds.is_none_or(|(lo, hi)| {
                    (0..3).all(|k| p.coords[k] >= lo[k] && p.coords[k] <= hi[k])
                })
        };
        let mut lo = Vector3::repeat(f32::INFINITY);
        let mut hi = Vector3::repeat(f32::NEG_INFINITY);
        let mut n = 0usize;
        for p in points.iter().filter(|p| inside(p)) {
            lo = lo.inf(&p.coords);
            hi = hi.sup(&p.coords);
            n += 1;
        }
        if n == 0 || n > u32::MAX as usize {
            return PointGrid {
                points: Vec::new(),
                start: vec![0, 0],
                lo: Vector3::zeros(),
                cell: 1.0,
                dims: [1, 1, 1],
            };
        }
        let ext = hi - lo;
        let cell = GRID_CELL_M.max(ext.max() / GRID_MAX_SIDE as f32) * 1.0001;
        let dims = [0, 1, 2].map(|k| ((ext[k] / cell) as usize + 1).min(GRID_MAX_SIDE));
        let mut grid = PointGrid {
            points: Vec::with_capacity(n),
            start: vec![0; dims[0] * dims[1] * dims[2] + 1],
            lo,
            cell,
            dims,
        };
        let keys: Vec<u32> = points
            .iter()
            .filter(|p| inside(p))
            .map(|p| grid.key(p) as u32)
            .collect();
        for &k in &keys {
            grid.start[k as usize + 1] += 1;
        }
        for k in 1..grid.start.len() {
            grid.start[k] += grid.start[k - 1];
        }
        let mut fill = grid.start.clone();
        grid.points = vec![Point3::origin(); n];
        for (p, &k) in points.iter().filter(|p| inside(p)).zip(&keys) {
            let slot = &mut fill[k as usize];
            grid.points[*slot as usize] = *p;
            *slot += 1;
        }
        grid
    }

    pub(crate) fn len(&self) -> usize {
        self.points.len()
    }

    #[inline]
    fn coord(&self, v: f32, k: usize) -> usize {
        (((v - self.lo[k]) / self.cell).max(0.0) as usize).min(self.dims[k] - 1)
    }

    #[inline]
    fn key(&self, p: &Point3<f32>) -> usize {
        let [i, j, k] = [0, 1, 2].map(|a| self.coord(p.coords[a], a));
        (k * self.dims[1] + j) * self.dims[0] + i
    }

    /// Whether any point lies in box `b` of `grasp`'s frame.
    pub(crate) fn any_in_box(&self, grasp: &Grasp, b: &GripperBox) -> bool {
        if self.points.is_empty() {
            return false;
        }
        let rot = grasp.pose.rotation.to_rotation_matrix();
        let m = rot.matrix();
        let centre = grasp.pose * b.center;
        // world half extents of the box's bounding box
        let he = m.abs() * b.half_extents;
        let (wlo, whi) = (centre.coords - he, centre.coords + he);
        for k in 0..3 {
            if whi[k] < self.lo[k] || wlo[k] > self.lo[k] + self.cell * self.dims[k] as f32 {
                return false;
            }
        }
        let r = [0, 1, 2].map(|k| (self.coord(wlo[k], k), self.coord(whi[k], k)));
        let inv = grasp.pose.inverse();
        let half_diag = 0.5 * self.cell * 3f32.sqrt();
        for kz in r[2].0..=r[2].1 {
            for ky in r[1].0..=r[1].1 {
                for kx in r[0].0..=r[0].1 {
                    let cell_c = self.lo
                        + Vector3::new(kx as f32 + 0.5, ky as f32 + 0.5, kz as f32 + 0.5)
                            * self.cell;
                    // the cell's sphere against the box, in the box's frame
                    let d = (inv * Point3::from(cell_c)) - b.center;
                    let out = Vector3::new(
                        (d.x.abs() - b.half_extents.x).max(0.0),
                        (d.y.abs() - b.half_extents.y).max(0.0),
                        (d.z.abs() - b.half_extents.z).max(0.0),
                    );
                    if out.norm_squared() > half_diag * half_diag {
                        continue;
                    }
                    let key = (kz * self.dims[1] + ky) * self.dims[0] + kx;
                    let (s, e) = (self.start[key] as usize, self.start[key + 1] as usize);
                    if self.points[s..e].iter().any(|p| b.contains(&(inv * p))) {
                        return true;
                    }
                }
            }
        }
        false
    }
}

/// Whether any of `points` lies inside the swept, inflated gripper of
/// `grasp` (a linear scan with a bounding-sphere pre-test; for one-off
/// checks against a large cloud where building a tree does not pay).
pub fn collides_linear(
    grasp: &Grasp,
    gripper: &Gripper,
    sweep_m: f32,
    margin_m: f32,
    points: &[Point3<f32>],
) -> bool {
    let boxes = collision_boxes(gripper, grasp.width_m, grasp.depth_m, sweep_m, margin_m);
    let (c, r) = bounding_sphere(&boxes);
    let wc = grasp.pose * c;
    let r2 = r * r;
    let inv = grasp.pose.inverse();
    points.iter().any(|p| {
        (p - wc).norm_squared() <= r2 && {
            let q = inv * p;
            boxes.iter().any(|b| b.contains(&q))
        }
    })
}

/// A sphere (grasp frame) around every box.
fn bounding_sphere(boxes: &[GripperBox]) -> (Point3<f32>, f32) {
    let mut lo = Vector3::repeat(f32::INFINITY);
    let mut hi = Vector3::repeat(f32::NEG_INFINITY);
    for b in boxes {
        lo = lo.inf(&(b.center.coords - b.half_extents));
        hi = hi.sup(&(b.center.coords + b.half_extents));
    }
    let c = Point3::from((lo + hi) * 0.5);
    (c, ((hi - lo) * 0.5).norm() + 1e-6)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    #[test]
    fn boxes_cover_fingers_palm_and_path_but_not_the_gap() {
        let g = Gripper::default();
        let grasp = Grasp::from_axes(
            Point3::new(0.0, 0.0, 0.5),
            Vector3::z(),
            Vector3::x(),
            0.04,
            0.02,
            0.02,
        )
        .unwrap();
        let probe = |p: Point3<f32>| collides_linear(&grasp, &g, 0.07, 0.0, &[p]);
        // between the fingers: free
        assert!(!probe(Point3::new(0.0, 0.0, 0.5)));
        assert!(!probe(Point3::new(0.015, 0.005, 0.51)));
        // in the right finger, the left finger, the palm
        assert!(probe(Point3::new(0.024, 0.0, 0.51)));
        assert!(probe(Point3::new(-0.024, 0.0, 0.49)));
        assert!(probe(Point3::new(0.0, 0.0, 0.5 + 0.02 - 0.045 - 0.01)));
        // on the approach path 6 cm behind the palm, not 9 cm behind it
        assert!(probe(Point3::new(0.0, 0.0, 0.5 - 0.045 - 0.06)));
        assert!(!probe(Point3::new(0.0, 0.0, 0.5 - 0.045 - 0.02 - 0.09)));
        // beyond the fingertips, beside the fingers along y
        assert!(!probe(Point3::new(0.024, 0.0, 0.5 + 0.025)));
        assert!(!probe(Point3::new(0.024, 0.011, 0.5)));
        // the tree-backed checker agrees
        let pts: Vec<_> = (0..400)
            .map(|i| {
                let f = i as f32;
                Point3::new(
                    (f * 0.37).sin() * 0.05,
                    (f * 0.11).cos() * 0.02,
                    0.4 + f * 0.0005,
                )
            })
            .collect();
        let chk = CollisionChecker::new(pts.clone(), g, 0.07, 0.001);
        for q in &pts {
            let p = [*q];
            assert_eq!(
                CollisionChecker::new(p.to_vec(), g, 0.07, 0.001).collides(&grasp),
                collides_linear(&grasp, &g, 0.07, 0.001, &p)
            );
        }
        assert_eq!(
            chk.collides(&grasp),
            collides_linear(&grasp, &g, 0.07, 0.001, &pts)
        );
    }
}
