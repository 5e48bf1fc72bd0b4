//! The gripper's collision model and collision queries against a cloud.
//!
//! The model is [`Gripper::boxes`] (both fingers and the palm) plus the
//! approach path: the fingers and the palm swept back along `−z` (the
//! approach axis points from the palm toward the object) by `sweep_m`, the
//! distance the open hand travels in a straight line before it reaches the
//! grasp pose. Every box is inflated by `margin_m` on each side. The free
//! space between the fingers (the closing region) is *not* part of the
//! model: the object is supposed to be there.

use kiddo::SquaredEuclidean;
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

/// A cloud prepared for gripper collision queries (kd-tree range queries
/// on the bounding sphere of the swept gripper, then exact box tests).
pub struct CollisionChecker {
    points: Vec<Point3<f32>>,
    tree: Tree,
    gripper: Gripper,
    sweep_m: f32,
    margin_m: f32,
}

impl std::fmt::Debug for CollisionChecker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CollisionChecker")
            .field("points", &self.points.len())
            .field("gripper", &self.gripper)
            .field("sweep_m", &self.sweep_m)
            .field("margin_m", &self.margin_m)
            .finish()
    }
}

impl CollisionChecker {
    /// Prepares `points` for queries with the given gripper, approach sweep
    /// and margin (metres). Points beyond `u32::MAX` are ignored.
    pub fn new(points: Vec<Point3<f32>>, gripper: Gripper, sweep_m: f32, margin_m: f32) -> Self {
        let mut points = points;
        points.truncate(u32::MAX as usize);
        let tree = build_tree(&points);
        CollisionChecker {
            points,
            tree,
            gripper,
            sweep_m,
            margin_m,
        }
    }

    /// Number of points checked against.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether there is nothing to collide with.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// Whether any point lies inside the swept, inflated gripper of `grasp`.
    pub fn collides(&self, grasp: &Grasp) -> bool {
        if self.points.is_empty() {
            return false;
        }
        let boxes = collision_boxes(
            &self.gripper,
            grasp.width_m,
            grasp.depth_m,
            self.sweep_m,
            self.margin_m,
        );
        let (c, r) = bounding_sphere(&boxes);
        let world_c = grasp.pose * c;
        let inv = grasp.pose.inverse();
        self.tree
            .within_unsorted::<SquaredEuclidean>(&[world_c.x, world_c.y, world_c.z], r * r)
            .iter()
            .any(|n| {
                let q = inv * self.points[n.item as usize];
                boxes.iter().any(|b| b.contains(&q))
            })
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
