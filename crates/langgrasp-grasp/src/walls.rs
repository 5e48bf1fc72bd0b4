//! Walls: vertical boards seen in part beside the target (a cabinet's back
//! and side walls), continued where the camera could not see them.
//!
//! A localizer that keeps only the dilated mask (the paper's expansion)
//! gives the detector a rim of background under a centimetre wide around
//! the target. Behind an apple standing 4–30 mm from a cabinet's back
//! wall, that rim holds a strip of the wall above the apple and one of the
//! side wall beside it; the boards behind the apple are hidden by it, and
//! the boards above the strips are outside the rim. A hand whose far
//! finger goes down between the apple and a board, or is swept back up
//! along it, meets no point there, and hits the board.
//!
//! So the faces of vertical planes are looked for among the region's
//! points away from the target (farther than the detector's wall gap from
//! every target point: a mask eroded by the segmenter leaves the target's
//! own flank outside it) and off the support ([`Wall::fit`]). A face seen
//! over at least [`MIN_WALL_SPAN_M`] along the level and
//! [`MIN_WALL_HEIGHT_M`] up, with the whole target on one side of its
//! plane `n·p + d = 0` (`n` level, toward the target), is a wall. A point
//! `q` of the swept gripper is *in the wall* when it lies beyond the
//! plane, `n·q + d < 0`, where the camera did not see free space
//! ([`FreeSpace`]: behind a surface it saw, or where it saw nothing). A
//! real board hides everything beyond it, so the test only gives up space
//! that may be the board; where the plane was the face of a box, the space
//! seen past the box's edges stays free.
//!
//! A box of the gripper is tested at its corners (the deepest point beyond
//! a plane is a corner) and, when one is beyond, on a grid over its volume
//! at most [`GRID_STEP_M`] apart.

use crate::collision::collision_boxes;
use crate::freespace::{FreeSpace, Seen};
use crate::support::densest_run;
use langgrasp_core::{Grasp, Gripper, GripperBox};
use nalgebra::{Point3, Vector3};

/// Most walls around one target (a cabinet's corner has two).
const MAX_WALLS: usize = 2;
/// Faces looked for.
const ROUNDS: usize = 4;
/// Fewest points of a wall's face (downsampled).
const MIN_WALL_POINTS: usize = 20;
/// Level directions a face's normal is looked for in (5° apart).
const DIRECTIONS: usize = 72;
/// Largest angle between a face's normal and its points' normals, degrees.
const DIRECTION_TOLERANCE_DEG: f32 = 15.0;
/// Points whose normals are within 25° of level are looked at:
/// `|n·up| ≤ sin 25°`.
const SIDE_FACING_SIN: f32 = 0.42;
/// Most distance of a face's points from its plane, metres.
const INLIER_M: f32 = 0.004;
/// Widest gap along a face between the points of one stretch, metres.
const MAX_RUN_GAP_M: f32 = 0.015;
/// Least length of a wall's stretch, metres: more than the band of a round
/// item's side (radius up to 6 cm) within [`INLIER_M`] of a plane, `2√(2 r
/// INLIER_M)`.
const MIN_WALL_SPAN_M: f32 = 0.05;
/// Least height seen of a wall's stretch, metres.
const MIN_WALL_HEIGHT_M: f32 = 0.02;
/// Share of the target on the wall's side (within [`TARGET_TOLERANCE_M`]).
const TARGET_SIDE_SHARE: f32 = 0.98;
/// How far beyond a wall a target point may be seen (noise), metres.
const TARGET_TOLERANCE_M: f32 = 0.004;
/// Most spacing of the grid a box beyond a wall is tested on, metres.
const GRID_STEP_M: f32 = 0.01;

/// A wall: the plane `normal · p + d = 0`, `normal` level and pointing to
/// the target's side.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Wall {
    /// Unit normal, level, toward the target.
    pub normal: Vector3<f32>,
    /// Offset, metres.
    pub d: f32,
}

impl Wall {
    /// Signed distance of `p` from the wall, positive on the target's side.
    #[inline]
    pub fn distance(&self, p: &Point3<f32>) -> f32 {
        self.normal.dot(&p.coords) + self.d
    }

    /// The walls among `candidates` (points with their normals), at most
    /// [`MAX_WALLS`], found face by face, [`ROUNDS`] times at most:
    ///
    /// 1. of the candidates whose normals are within 25° of level, with
    ///    level normals `h = (n − (n·up) up)/‖·‖`, the level direction
    ///    `n̂` (of [`DIRECTIONS`]) and the offset `o` for which the most
    ///    points have `h·n̂ ≥ cos 15°` and `|n̂·p + o| ≤` [`INLIER_M`] give
    ///    the face: its normal is level by construction (a cabinet's boards
    ///    are vertical, and many planes through its long axis fit a narrow
    ///    strip of one);
    /// 2. the face's plane is refitted twice: its normal becomes the
    ///    face's level direction of least spread (the minor principal axis
    ///    of the points projected on the level plane), its offset their
    ///    median, and the face is taken again;
    /// 3. the face is split into stretches along the level with no gap
    ///    wider than [`MAX_RUN_GAP_M`]; if one has at least
    ///    [`MIN_WALL_POINTS`] points, spans [`MIN_WALL_SPAN_M`] along the
    ///    level and [`MIN_WALL_HEIGHT_M`] up, and the target lies on the
    ///    plane's side, the plane is a wall;
    /// 4. the points of that direction are removed.
    pub fn fit(
        candidates: &[(Point3<f32>, Vector3<f32>)],
        target: &[Point3<f32>],
        up: &Vector3<f32>,
    ) -> Vec<Wall> {
        let mut walls = Vec::new();
        if target.is_empty() {
            return walls;
        }
        let Some(e1) = up
            .cross(&Vector3::x())
            .try_normalize(1e-3)
            .or_else(|| up.cross(&Vector3::y()).try_normalize(1e-3))
        else {
            return walls;
        };
        let e2 = up.cross(&e1);
        // (point, level normal)
        let mut rest: Vec<(Point3<f32>, Vector3<f32>)> = candidates
            .iter()
            .filter(|(_, n)| n.dot(up).abs() <= SIDE_FACING_SIN)
            .filter_map(|(p, n)| Some((*p, (n - up * n.dot(up)).try_normalize(1e-6)?)))
            .collect();
        let inv = 1.0 / target.len() as f32;
        let centroid = target.iter().fold(Vector3::zeros(), |a, p| a + p.coords) * inv;
        let cos_dir = DIRECTION_TOLERANCE_DEG.to_radians().cos();
        let mut offs: Vec<f32> = Vec::new();
        for _ in 0..ROUNDS {
            if walls.len() >= MAX_WALLS || rest.len() < MIN_WALL_POINTS {
                break;
            }
            // the direction and offset holding the most points
            let (mut best, mut n, mut d) = (0usize, Vector3::zeros(), 0.0f32);
            for k in 0..DIRECTIONS {
                let a = k as f32 * std::f32::consts::TAU / DIRECTIONS as f32;
                let dir = e1 * a.cos() + e2 * a.sin();
                offs.clear();
                offs.extend(
                    rest.iter()
                        .filter(|(_, h)| h.dot(&dir) >= cos_dir)
                        .map(|(p, _)| -dir.dot(&p.coords)),
                );
                if offs.len() <= best {
                    continue;
                }
                offs.sort_unstable_by(f32::total_cmp);
                let (lo, count) = densest_run(&offs, 2.0 * INLIER_M);
                if count > best {
                    (best, n, d) = (count, dir, offs[lo + (count - 1) / 2]);
                }
            }
            if best < MIN_WALL_POINTS {
                break;
            }
            let along: Vec<bool> = rest.iter().map(|(_, h)| h.dot(&n) >= cos_dir).collect();
            let mut face: Vec<Point3<f32>> = Vec::new();
            for refit in 0..3 {
                face.clear();
                face.extend(
                    rest.iter()
                        .zip(&along)
                        .filter(|((p, _), a)| **a && (n.dot(&p.coords) + d).abs() <= INLIER_M)
                        .map(|((p, _), _)| *p),
                );
                if refit == 2 || face.len() < MIN_WALL_POINTS {
                    break;
                }
                if let Some(m) = level_normal(&face, &e1, &e2)
                    && m.dot(&n).abs() >= cos_dir
                {
                    n = if m.dot(&n) < 0.0 { -m } else { m };
                }
                let mut o: Vec<f32> = face.iter().map(|p| -n.dot(&p.coords)).collect();
                let mid = o.len() / 2;
                d = *o.select_nth_unstable_by(mid, f32::total_cmp).1;
            }
            let (n, d) = if n.dot(&centroid) + d < 0.0 {
                (-n, -d)
            } else {
                (n, d)
            };
            let on_side = target
                .iter()
                .filter(|p| n.dot(&p.coords) + d > -TARGET_TOLERANCE_M)
                .count();
            let tangent = up.cross(&n);
            let stretch = runs(&face, &tangent, up)
                .into_iter()
                .any(|(span, count, h)| {
                    count >= MIN_WALL_POINTS && span >= MIN_WALL_SPAN_M && h >= MIN_WALL_HEIGHT_M
                });
            if stretch && on_side as f32 >= TARGET_SIDE_SHARE * target.len() as f32 {
                walls.push(Wall { normal: n, d });
            }
            let mut it = along.iter();
            rest.retain(|_| !it.next().copied().unwrap_or(false));
        }
        walls
    }

    /// Whether the gripper of `grasp`, its boxes swept back by `sweep_m`,
    /// reaches into the wall where the camera did not see free space
    /// (anywhere beyond the plane when `free` is `None`).
    #[cfg(test)]
    pub fn blocks(
        &self,
        grasp: &Grasp,
        gripper: &Gripper,
        sweep_m: f32,
        free: Option<&FreeSpace>,
    ) -> bool {
        any_blocks(std::slice::from_ref(self), grasp, gripper, sweep_m, free)
    }

    fn box_blocked(&self, grasp: &Grasp, b: &GripperBox, free: Option<&FreeSpace>) -> bool {
        let at = |u: f32, v: f32, w: f32| {
            grasp.pose
                * (b.center
                    + Vector3::new(
                        u * b.half_extents.x,
                        v * b.half_extents.y,
                        w * b.half_extents.z,
                    ))
        };
        let corners_clear = (0..8u8).all(|k| {
            let s = |bit: u8| if k & bit == 0 { -1.0 } else { 1.0 };
            self.distance(&at(s(1), s(2), s(4))) >= 0.0
        });
        if corners_clear {
            return false;
        }
        let steps = |h: f32| ((2.0 * h / GRID_STEP_M).ceil() as usize).clamp(1, 64) + 1;
        let (sx, sy, sz) = (
            steps(b.half_extents.x),
            steps(b.half_extents.y),
            steps(b.half_extents.z),
        );
        let t = |c: usize, s: usize| c as f32 / (s - 1) as f32 * 2.0 - 1.0;
        for i in 0..sx {
            for j in 0..sy {
                for l in 0..sz {
                    let q = at(t(i, sx), t(j, sy), t(l, sz));
                    if self.distance(&q) < 0.0 && free.is_none_or(|fs| fs.seen(&q) != Seen::Free) {
                        return true;
                    }
                }
            }
        }
        false
    }
}

/// Whether the gripper of `grasp`, its boxes swept back by `sweep_m` (built
/// once for all the walls), reaches into any of `walls` where the camera
/// did not see free space.
pub(crate) fn any_blocks(
    walls: &[Wall],
    grasp: &Grasp,
    gripper: &Gripper,
    sweep_m: f32,
    free: Option<&FreeSpace>,
) -> bool {
    if walls.is_empty() {
        return false;
    }
    let boxes = collision_boxes(gripper, grasp.width_m, grasp.depth_m, sweep_m, 0.0);
    walls
        .iter()
        .any(|w| boxes.iter().any(|b| w.box_blocked(grasp, b, free)))
}

/// The level direction across which the points spread least: the minor
/// principal axis of their projection on the level plane `(e1, e2)`.
fn level_normal(pts: &[Point3<f32>], e1: &Vector3<f32>, e2: &Vector3<f32>) -> Option<Vector3<f32>> {
    let k = pts.len() as f32;
    let (mut sa, mut sb) = (0.0f32, 0.0f32);
    for p in pts {
        sa += e1.dot(&p.coords);
        sb += e2.dot(&p.coords);
    }
    let (ma, mb) = (sa / k, sb / k);
    let (mut caa, mut cab, mut cbb) = (0.0f32, 0.0f32, 0.0f32);
    for p in pts {
        let (a, b) = (e1.dot(&p.coords) - ma, e2.dot(&p.coords) - mb);
        caa += a * a;
        cab += a * b;
        cbb += b * b;
    }
    // the major axis is at angle φ with tan 2φ = 2 c_ab / (c_aa − c_bb)
    let phi = 0.5 * (2.0 * cab).atan2(caa - cbb);
    let major = e1 * phi.cos() + e2 * phi.sin();
    let minor = e1 * (-phi.sin()) + e2 * phi.cos();
    let spread = |v: &Vector3<f32>| {
        pts.iter()
            .map(|p| {
                let a = v.dot(&p.coords) - (v.dot(e1) * ma + v.dot(e2) * mb);
                a * a
            })
            .sum::<f32>()
    };
    (spread(&major) > 4.0 * spread(&minor)).then_some(minor)
}

/// The stretches of `face` along `tangent` with no gap wider than
/// [`MAX_RUN_GAP_M`]: `(length, points, height span along up)` of each.
fn runs(face: &[Point3<f32>], tangent: &Vector3<f32>, up: &Vector3<f32>) -> Vec<(f32, usize, f32)> {
    let mut th: Vec<(f32, f32)> = face
        .iter()
        .map(|p| (tangent.dot(&p.coords), up.dot(&p.coords)))
        .collect();
    th.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
    let mut out = Vec::new();
    let mut start = 0;
    for k in 1..=th.len() {
        if k == th.len() || th[k].0 - th[k - 1].0 > MAX_RUN_GAP_M {
            let run = &th[start..k];
            let (lo, hi) = run
                .iter()
                .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), (_, h)| {
                    (a.min(*h), b.max(*h))
                });
            out.push((run[run.len() - 1].0 - run[0].0, run.len(), hi - lo));
            start = k;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A cabinet's corner: a back wall at `x = 0.1` seen only in a strip
    /// above `z = 0.05` and a side wall at `y = 0.1`, a shelf, and a
    /// round item standing in the corner: both walls are found, and a hand
    /// whose far finger goes down behind the item is blocked while one
    /// closing across it, parallel to the back wall and clear of the side
    /// wall, is not.
    #[test]
    fn a_wall_seen_above_the_item_blocks_the_finger_behind_it() {
        let up = Vector3::z();
        let mut cands = Vec::new();
        for i in 0..30 {
            for k in 0..10 {
                let (a, z) = (-0.1 + 0.005 * i as f32, 0.05 + 0.004 * k as f32);
                cands.push((Point3::new(0.1, a, z), -Vector3::x()));
                cands.push((Point3::new(a, 0.1, z), -Vector3::y()));
            }
        }
        // the shelf (facing up: not a wall candidate)
        for i in 0..20 {
            for j in 0..20 {
                let p = Point3::new(-0.1 + 0.01 * i as f32, -0.1 + 0.01 * j as f32, 0.0);
                cands.push((p, Vector3::z()));
            }
        }
        let target: Vec<Point3<f32>> = (0..100)
            .map(|i| {
                let a = i as f32 * 0.0628;
                Point3::new(0.05 + 0.03 * a.cos(), 0.05 + 0.03 * a.sin(), 0.04)
            })
            .collect();
        let walls = Wall::fit(&cands, &target, &up);
        assert_eq!(walls.len(), 2, "{walls:?}");
        for w in &walls {
            assert!(w.normal.dot(&up).abs() < 1e-3);
            assert!(w.distance(&Point3::new(0.05, 0.05, 0.04)) > 0.04);
        }
        let g = Gripper::default();
        // from above, closing along x: the far finger is beyond x = 0.1
        let grasp = |x: Vector3<f32>| {
            Grasp::from_axes(Point3::new(0.05, 0.05, 0.06), -up, x, 0.085, 0.02, 0.02).unwrap()
        };
        let across = grasp(Vector3::x());
        assert!(walls.iter().any(|w| w.blocks(&across, &g, 0.1, None)));
        let along = Grasp::from_axes(
            Point3::new(0.05, 0.0, 0.06),
            -up,
            Vector3::y(),
            0.085,
            0.02,
            0.02,
        )
        .unwrap();
        assert!(!walls.iter().any(|w| w.blocks(&along, &g, 0.1, None)));
        // no target, no walls; a plane the target straddles is no wall
        assert!(Wall::fit(&cands, &[], &up).is_empty());
        let straddling: Vec<Point3<f32>> = (0..50)
            .map(|i| Point3::new(0.05 + 0.002 * i as f32, 0.0, 0.04))
            .collect();
        let w = Wall::fit(&cands, &straddling, &up);
        assert!(
            w.iter().all(|w| w.normal.dot(&Vector3::x()).abs() < 0.5),
            "{w:?}"
        );
    }

    /// A box's face beside the target is a plane too: past the box's edge,
    /// where the camera saw the floor behind it, the space is free and the
    /// hand may go; behind the face, and where nothing was seen, it may not.
    /// The side of a round item (a bottle) is no wall.
    #[test]
    fn a_plane_continues_only_where_nothing_was_seen_free() {
        let up = Vector3::z();
        let cam = Point3::new(0.0, -0.5, 0.3);
        // a box face at y = 0.06 facing −y, x ∈ [−0.05, 0.05], z ∈ [0, 0.06]
        let mut cands = Vec::new();
        for i in 0..34 {
            for k in 0..20 {
                let p = Point3::new(-0.05 + 0.003 * i as f32, 0.06, 0.003 * k as f32);
                cands.push((p, -Vector3::y()));
            }
        }
        let target: Vec<Point3<f32>> = (0..60)
            .map(|i| Point3::new(-0.02 + 0.001 * i as f32, 0.0, 0.03))
            .collect();
        let walls = Wall::fit(&cands, &target, &up);
        assert_eq!(walls.len(), 1, "{walls:?}");
        let wall = walls[0];
        assert!((wall.normal + Vector3::y()).norm() < 1e-3, "{wall:?}");
        // what the camera saw: the face, and the floor around the box and
        // far past it (x from −0.3 to 0.45, y from −0.15 to 0.5)
        let mut seen: Vec<Point3<f32>> = cands.iter().map(|(p, _)| *p).collect();
        for i in 0..300 {
            for j in 0..260 {
                let p = Point3::new(-0.3 + 0.0025 * i as f32, -0.15 + 0.0025 * j as f32, 0.0);
                let on_box = p.x.abs() <= 0.05 && p.y >= 0.06 && p.y <= 0.12;
                if !on_box {
                    seen.push(p);
                }
            }
        }
        let fs = FreeSpace::new(cam, &target, seen.iter(), 0.005, 2.5, 0.25, 0.003).unwrap();
        let g = Gripper::default();
        let hand = |x: f32| {
            Grasp::from_axes(
                Point3::new(x, 0.06, 0.04),
                -up,
                Vector3::y(),
                0.03,
                0.02,
                0.02,
            )
            .unwrap()
        };
        // beside the box's end, over the floor the camera saw: free
        assert!(!wall.blocks(&hand(0.15), &g, 0.0, Some(&fs)));
        // nothing known: blocked
        assert!(wall.blocks(&hand(0.15), &g, 0.0, None));
        // behind the face, hidden by it: blocked
        assert!(wall.blocks(&hand(0.0), &g, 0.0, Some(&fs)));
        // a bottle (radius 3.5 cm) beside the target is no wall
        let bottle: Vec<(Point3<f32>, Vector3<f32>)> = (0..40)
            .flat_map(|i| {
                let a = -1.2 + 0.06 * i as f32;
                let n = Vector3::new(a.sin(), -a.cos(), 0.0);
                (0..30).map(move |k| {
                    let p = Point3::new(0.035 * a.sin(), 0.095 - 0.035 * a.cos(), 0.003 * k as f32);
                    (p, n)
                })
            })
            .collect();
        assert!(Wall::fit(&bottle, &target, &up).is_empty());
    }
}
