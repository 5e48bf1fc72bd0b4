//! The support surface (table top, shelf board) under the target, treated
//! analytically.
//!
//! Depth noise grows with `z²` (≈1–2 mm at 0.65 m), so the points of the
//! table a low, flat item lies on scatter above the true surface by a few
//! millimetres: tested as points, they either stop the fingers well above
//! the table (no depth left on a 1 cm handle) or make every top-down grasp
//! collide. Instead the plane `n·p + d = 0` (normal `n` toward `up`) is
//! fitted robustly with RANSAC ([`langgrasp_pcl::fit_plane_ransac`]) on the
//! non-target points, then refitted by least squares on the points within
//! `max(2σ̂, 1.5 mm)` of it, three times (RANSAC's 4 mm inlier band takes
//! in the feet of walls and the undersides of items lying on the support,
//! all above it, and tilts by up to a degree for them); when RANSAC's
//! plane is more than [`LEVEL_TILT_DEG`] out of level and the level plane
//! (normal `up`) at the height holding the most points within 4 mm holds
//! at least [`LEVEL_SHARE`] as many, the refit starts from the level plane
//! instead (in the narrow ring an expansion keeps around a
//! low item, RANSAC can join the table on one side to a flat neighbour on
//! the other: a knife's blade 7 mm up gave a plane 18° out of level, and
//! the knife's handle sank into it). Points of height `h = n·p + d < band` are dropped
//! from the obstacles and the contents (`band = clamp(3σ̂, …)`, with
//! `σ̂ = 1.4826 · median|h|` over the points within 1 cm of the plane),
//! and the gripper is kept `clearance` above the plane exactly: for a box
//! spanning `X ∈ [x₀, x₁]`, `Y ∈ [−f, f]`, `Z ∈ [z₀, z₁]` in the hand frame
//! with origin `p`, its lowest height is
//! `h(p) + min(x₀ n_x, x₁ n_x) − f |n_y| + min(z₀ n_z, z₁ n_z)` with
//! `n_· = n · axis`.

use langgrasp_core::{Grasp, Gripper, PointCloud};
use langgrasp_pcl::{Plane, RansacParams, fit_plane_least_squares, fit_plane_ransac};
use nalgebra::{Point3, Vector3};

/// A support plane below the target.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Support {
    /// Unit normal, pointing up (away from the support).
    pub normal: Vector3<f32>,
    /// Offset: height of `p` is `normal · p + d`, metres.
    pub d: f32,
    /// Points lower than this above the plane are the support itself.
    pub band_m: f32,
    /// Least height of any gripper box above the plane, metres.
    pub clearance_m: f32,
}

/// RANSAC's inlier distance, metres.
const INLIER_M: f32 = 0.004;
/// Largest angle between the support's normal and `up`, degrees.
const MAX_TILT_DEG: f32 = 20.0;
/// Fewest inliers of a support plane.
const MIN_INLIERS: usize = 30;

impl Support {
    /// Height of `p` above the plane, metres.
    #[inline]
    pub fn height(&self, p: &Point3<f32>) -> f32 {
        self.normal.dot(&p.coords) + self.d
    }

    /// Fits the support plane: up to three RANSAC planes are tried on
    /// `points` (each after removing the previous one's inliers); the first
    /// within [`MAX_TILT_DEG`] of `up` that has most of `target` above it
    /// wins, or the level plane in its place when it holds nearly as many
    /// points and has the target above it too (see the module docs).
    /// `None` when there is none.
    pub fn fit(
        points: &[Point3<f32>],
        target: &[Point3<f32>],
        up: &Vector3<f32>,
        min_band_m: f32,
        max_band_m: f32,
        clearance_m: f32,
    ) -> Option<Support> {
        let mut rest: Vec<Point3<f32>> = points.to_vec();
        let cos_tilt = MAX_TILT_DEG.to_radians().cos();
        for round in 0..3u64 {
            if rest.len() < MIN_INLIERS {
                return None;
            }
            let cloud = PointCloud::from_points(rest.clone());
            let params = RansacParams {
                distance_m: INLIER_M,
                max_iterations: 300,
                seed: round,
                ..RansacParams::default()
            };
            let fit = fit_plane_ransac(&cloud, &params).ok()?;
            if fit.inliers.len() < MIN_INLIERS {
                return None;
            }
            let (mut normal, mut d) = upward(&fit.plane, up);
            if normal.dot(up) >= cos_tilt && mostly_above(target, &normal, d) {
                // the level plane holding the most points, when it holds
                // nearly as many: in a narrow ring around a low item RANSAC
                // can join the table on one side to a flat neighbour (a
                // knife's blade) on the other
                if normal.dot(up) < LEVEL_TILT_DEG.to_radians().cos()
                    && let Some((lc, ld)) = level_plane(&rest, up)
                    && lc as f32 >= LEVEL_SHARE * fit.inliers.len() as f32
                    && mostly_above(target, up, ld)
                {
                    (normal, d) = (*up, ld);
                }
                (normal, d) = trimmed_refit(&rest, normal, d, up, cos_tilt);
                let h = |p: &Point3<f32>| normal.dot(&p.coords) + d;
                let mut res: Vec<f32> = rest
                    .iter()
                    .map(|p| h(p).abs())
                    .filter(|r| *r < 0.01)
                    .collect();
                res.sort_unstable_by(f32::total_cmp);
                let mad = res.get(res.len() / 2).copied().unwrap_or(0.0);
                let band_m = (3.0 * 1.4826 * mad).clamp(min_band_m, max_band_m);
                return Some(Support {
                    normal,
                    d,
                    band_m,
                    clearance_m,
                });
            }
            let mut keep = vec![true; rest.len()];
            for &i in &fit.inliers {
                if let Some(k) = keep.get_mut(i) {
                    *k = false;
                }
            }
            let mut it = keep.iter();
            rest.retain(|_| it.next().copied().unwrap_or(true));
        }
        None
    }

    /// Whether `p` belongs to the support (height below the band).
    #[inline]
    pub fn is_support(&self, p: &Point3<f32>) -> bool {
        self.height(p) < self.band_m
    }

    /// Lowest height above the plane of the gripper of `grasp`, its boxes
    /// swept back by `sweep_m` along the approach.
    pub fn lowest_height(&self, grasp: &Grasp, gripper: &Gripper, sweep_m: f32) -> f32 {
        let boxes =
            crate::collision::collision_boxes(gripper, grasp.width_m, grasp.depth_m, sweep_m, 0.0);
        let mut lo = f32::INFINITY;
        for b in &boxes {
            for k in 0..8u8 {
                let s = |bit: u8| if k & bit == 0 { -1.0 } else { 1.0 };
                let c = b.center.coords
                    + Vector3::new(
                        s(1) * b.half_extents.x,
                        s(2) * b.half_extents.y,
                        s(4) * b.half_extents.z,
                    );
                lo = lo.min(self.height(&(grasp.pose * Point3::from(c))));
            }
        }
        lo
    }
}

/// The plane's normal and offset, the normal turned toward `up`.
fn upward(plane: &Plane, up: &Vector3<f32>) -> (Vector3<f32>, f32) {
    let n = plane.normal.into_inner();
    if n.dot(up) < 0.0 {
        (-n, -plane.d)
    } else {
        (n, plane.d)
    }
}

/// Whether at least 80 % of `target` lies above the plane `n·p + d = 0`
/// (less than 1 cm below it counts).
fn mostly_above(target: &[Point3<f32>], n: &Vector3<f32>, d: f32) -> bool {
    let above = target
        .iter()
        .filter(|p| n.dot(&p.coords) + d > -0.01)
        .count();
    above * 10 >= target.len() * 8
}

/// The level plane (normal `up`) holding the most of `points` within
/// [`INLIER_M`]: their count and its offset (the median height of those
/// points, negated).
fn level_plane(points: &[Point3<f32>], up: &Vector3<f32>) -> Option<(usize, f32)> {
    let mut hs: Vec<f32> = points.iter().map(|p| up.dot(&p.coords)).collect();
    hs.sort_unstable_by(f32::total_cmp);
    let (lo, count) = densest_run(&hs, 2.0 * INLIER_M);
    (count > 0).then(|| (count, -hs[lo + (count - 1) / 2]))
}

/// The first longest run of `sorted` (ascending) spanning at most
/// `width`: its start and length (`(0, 0)` when empty). The support's level
/// plane and the walls' offsets ([`crate::walls`]) are found with it.
pub(crate) fn densest_run(sorted: &[f32], width: f32) -> (usize, usize) {
    let (mut lo, mut best) = (0usize, (0usize, 0usize));
    for hi in 0..sorted.len() {
        while sorted[hi] - sorted[lo] > width {
            lo += 1;
        }
        if hi + 1 - lo > best.1 {
            best = (lo, hi + 1 - lo);
        }
    }
    best
}

/// Share of RANSAC's inliers the level plane must hold to be taken instead
/// of a RANSAC plane more than [`LEVEL_TILT_DEG`] out of level
/// ([`Support::fit`]).
const LEVEL_SHARE: f32 = 0.8;
/// A RANSAC plane less out of level than this is kept, degrees.
const LEVEL_TILT_DEG: f32 = 5.0;

/// Rounds of [`trimmed_refit`].
const REFIT_ROUNDS: usize = 3;
/// Least half-width of the band [`trimmed_refit`] fits, metres.
const REFIT_MIN_BAND_M: f32 = 0.0015;

/// The RANSAC plane refitted by least squares on the points within
/// `max(2σ̂, 1.5 mm)` of it (`σ̂` as for the band, about the median
/// height), [`REFIT_ROUNDS`] times. RANSAC's inlier band (4 mm) takes in
/// the feet of the walls and the undersides of items lying on the support,
/// all on one side of it, and its own least-squares refinement tilts by
/// up to a degree for them: 1.5 mm over 10 cm of shelf, as much as the
/// fingertips' clearance. A refit that would leave too few points or turn
/// past [`MAX_TILT_DEG`] is not taken.
fn trimmed_refit(
    points: &[Point3<f32>],
    mut normal: Vector3<f32>,
    mut d: f32,
    up: &Vector3<f32>,
    cos_tilt: f32,
) -> (Vector3<f32>, f32) {
    let mut hs: Vec<f32> = Vec::new();
    let mut band: Vec<Point3<f32>> = Vec::new();
    for _ in 0..REFIT_ROUNDS {
        let h = |p: &Point3<f32>| normal.dot(&p.coords) + d;
        hs.clear();
        hs.extend(points.iter().map(h).filter(|v| v.abs() < 0.01));
        if hs.len() < MIN_INLIERS {
            break;
        }
        let mid = hs.len() / 2;
        let med = *hs.select_nth_unstable_by(mid, f32::total_cmp).1;
        for v in hs.iter_mut() {
            *v = (*v - med).abs();
        }
        let mad = *hs.select_nth_unstable_by(mid, f32::total_cmp).1;
        let tau = (2.0 * 1.4826 * mad).max(REFIT_MIN_BAND_M);
        band.clear();
        band.extend(points.iter().filter(|p| (h(p) - med).abs() < tau));
        if band.len() < MIN_INLIERS {
            break;
        }
        let Some(pl) = fit_plane_least_squares(&band) else {
            break;
        };
        let (n, nd) = upward(&pl, up);
        if n.dot(up) < cos_tilt {
            break;
        }
        (normal, d) = (n, nd);
    }
    (normal, d)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A shelf in a cabinet's corner (±0.3 mm of noise, as the simulated
    /// camera gives at 0.65 m), the feet of its back and side walls and a
    /// flat blade lying on it all within RANSAC's 4 mm of the board: the
    /// fitted plane is the board's, not tilted toward the walls' feet.
    #[test]
    fn the_walls_feet_do_not_tilt_the_shelf() {
        let mut rng = crate::test_uniform(11);
        let mut shelf = Vec::new();
        for i in 0..80 {
            for j in 0..60 {
                let (x, y) = (-0.12 + 0.003 * i as f32, -0.12 + 0.003 * j as f32);
                shelf.push(Point3::new(x, y, 0.0006 * (rng() - 0.5)));
            }
        }
        // walls at y = 0.06 and x = 0.12, sampled every 3 mm up from the board
        for k in 0..40 {
            let z = 0.003 * k as f32;
            for i in 0..80 {
                shelf.push(Point3::new(-0.12 + 0.003 * i as f32, 0.06, z));
            }
            for j in 0..60 {
                shelf.push(Point3::new(0.12, -0.12 + 0.003 * j as f32, z));
            }
        }
        // a blade 2 mm thick lying in the corner
        for i in 0..30 {
            for j in 0..8 {
                shelf.push(Point3::new(
                    0.02 + 0.003 * i as f32,
                    0.03 + 0.003 * j as f32,
                    0.002,
                ));
            }
        }
        let item: Vec<Point3<f32>> = (0..40)
            .map(|i| Point3::new(0.001 * i as f32, 0.0, 0.004))
            .collect();
        let up = Vector3::z();
        let s = Support::fit(&shelf, &item, &up, 0.005, 0.008, 0.002).unwrap();
        let tilt = s.normal.dot(&up).min(1.0).acos().to_degrees();
        assert!(tilt < 0.05, "tilted by {tilt}°");
        for p in [Point3::new(0.0, 0.0, 0.0), Point3::new(0.1, 0.05, 0.0)] {
            let h = s.height(&p);
            assert!(h.abs() < 3e-4, "the board at {p} is {h} m off the plane");
        }
    }

    /// A noisy table (uniform ±2.5 mm) with an item above it: the fitted
    /// plane is the table's mid-plane, the band covers the noise.
    #[test]
    fn fits_the_table_under_the_item() {
        let mut table = Vec::new();
        for i in 0..100 {
            for j in 0..100 {
                let k = (i * 100 + j) as f32;
                let noise =
                    0.0025 * (((k * 12.9898).sin() * 43_758.547).rem_euclid(1.0) * 2.0 - 1.0);
                table.push(Point3::new(
                    -0.15 + 0.003 * i as f32,
                    -0.15 + 0.003 * j as f32,
                    0.3 + noise,
                ));
            }
        }
        let item: Vec<Point3<f32>> = (0..50)
            .map(|i| Point3::new(0.001 * i as f32, 0.0, 0.31))
            .collect();
        let up = Vector3::z();
        let s = Support::fit(&table, &item, &up, 0.003, 0.008, 0.002).unwrap();
        assert!(s.normal.dot(&up) > 0.999, "{:?}", s.normal);
        let h0 = s.height(&Point3::new(0.0, 0.0, 0.3));
        assert!(h0.abs() < 5e-4, "table mid-plane at {h0}");
        assert!(s.band_m >= 0.0025 && s.band_m <= 0.008, "band {}", s.band_m);
        assert!(table.iter().filter(|p| s.is_support(p)).count() > 9_500);
        assert!(!item.iter().any(|p| s.is_support(p)));
        // an item below the only plane: no support
        let below: Vec<Point3<f32>> = item.iter().map(|p| p - Vector3::z() * 0.03).collect();
        assert!(Support::fit(&table, &below, &up, 0.003, 0.008, 0.002).is_none());
    }

    /// A narrow ring of table around a low item, a flat neighbour 7 mm up
    /// on one side and the table there mostly out of the ring: a plane
    /// through the table on the left and the neighbour on the right holds
    /// more points than the table, 7° out of level. The level table is
    /// taken.
    #[test]
    fn a_flat_neighbour_does_not_tilt_the_table() {
        let mut pts = Vec::new();
        for j in 0..10 {
            let y = -0.02 + 0.004 * j as f32;
            for i in 0..20 {
                // table left of the item, 200 points
                pts.push(Point3::new(-0.02 + 0.001 * i as f32, y, 0.0));
            }
            for i in 0..10 {
                // a blade 7 mm up, 100 points
                pts.push(Point3::new(0.035 + 0.001 * i as f32, y, 0.007));
            }
            for i in 0..8 {
                // table right of the blade, 80 points
                pts.push(Point3::new(0.07 + 0.0015 * i as f32, y, 0.0));
            }
        }
        let item: Vec<Point3<f32>> = (0..30)
            .map(|i| Point3::new(0.001 * i as f32, 0.0, 0.015))
            .collect();
        let up = Vector3::z();
        let s = Support::fit(&pts, &item, &up, 0.005, 0.008, 0.002).unwrap();
        let tilt = s.normal.dot(&up).min(1.0).acos().to_degrees();
        assert!(tilt < 0.5, "tilted by {tilt}°");
        assert!(s.height(&Point3::new(0.05, 0.0, 0.0)).abs() < 1e-3);
        let (n, d) = level_plane(&pts, &up).unwrap();
        // (the table and the blade lie within 4 mm of one level plane; its
        // offset is their median height, the table's)
        assert_eq!(n, 380);
        assert!(d.abs() < 1e-6);
    }
}
