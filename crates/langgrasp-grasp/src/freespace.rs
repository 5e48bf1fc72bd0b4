//! What the camera saw of the space around the target: a depth buffer of
//! the observed clouds, for telling space seen to be free from space the
//! camera could not see (behind a surface, or outside the cloud it was
//! given).
//!
//! Every observed point `o` lies on the ray from the camera `c`; the space
//! on that ray in front of `o` was seen through, so it is free. The buffer
//! is an angular grid (gnomonic projection on the plane facing the target,
//! cells `cell_scale` pixel pitches wide) holding per cell the nearest
//! observed depth `ρ_min` along the view axis (in a cell that narrow,
//! depth orders the points of a ray as their range does). A point `q` at
//! depth `ρ` in a cell is
//! - **free** when `ρ ≤ ρ_min + tol` (in front of, or at, the nearest
//!   surface seen there),
//! - **occluded** when it is behind that surface,
//! - **no data** in a cell with no observation (outside the region the
//!   localizer kept, or missing depth).
//!
//! The pixel pitch is not known to the detector; it is estimated from the
//! cloud itself: `N` raw points on the target left `n` voxels of edge `v`,
//! so the raw spacing on the surface is about `v·√(n/N)`, and its angle at
//! the target's median range `ρ̄` is `v·√(n/N)/ρ̄` (an over-estimate at
//! oblique incidence, which only makes the cells larger and the buffer
//! denser).

use crate::collision::collision_boxes;
use langgrasp_core::{Grasp, Gripper, GripperBox};
use nalgebra::{Isometry3, Point3, Vector3};

/// Most cells along either side of the buffer.
const MAX_SIDE: usize = 1024;

/// Most sample points along one axis of a gripper box.
const BOX_CELLS: usize = 8;

/// What the camera saw at a point.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Seen {
    /// In front of (or at) the nearest surface seen on its ray.
    Free,
    /// Behind the nearest surface seen on its ray.
    Occluded,
    /// On a ray with no observation.
    NoData,
}

/// The observed depth buffer.
#[derive(Debug, Clone)]
pub(crate) struct FreeSpace {
    cam: Point3<f32>,
    e1: Vector3<f32>,
    e2: Vector3<f32>,
    f: Vector3<f32>,
    a0: f32,
    b0: f32,
    inv_cell: f32,
    nx: usize,
    ny: usize,
    near: Vec<f32>,
    tol: f32,
}

impl FreeSpace {
    /// Builds the buffer from every observed cloud.
    ///
    /// `target` (non-empty) decides the view direction and the window: the
    /// target's projection widened by `reach_m` at its nearest range.
    /// `pitch_rad` is the angular spacing of the observations, `tol_m` the
    /// depth tolerance. `None` when the geometry is degenerate (target at
    /// the camera, or behind it).
    pub(crate) fn new<'a>(
        cam: Point3<f32>,
        target: &[Point3<f32>],
        observed: impl Iterator<Item = &'a Point3<f32>>,
        pitch_rad: f32,
        cell_scale: f32,
        reach_m: f32,
        tol_m: f32,
    ) -> Option<FreeSpace> {
        if target.is_empty() || !(pitch_rad.is_finite() && pitch_rad > 0.0) {
            return None;
        }
        let sum = target
            .iter()
            .fold(Vector3::zeros(), |s, p| s + (p - cam).normalize());
        let f = sum.try_normalize(1e-6)?;
        let helper = if f.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        let e1 = f.cross(&helper).normalize();
        let e2 = f.cross(&e1);
        let mut fs = FreeSpace {
            cam,
            e1,
            e2,
            f,
            a0: 0.0,
            b0: 0.0,
            inv_cell: 1.0,
            nx: 0,
            ny: 0,
            near: Vec::new(),
            tol: tol_m,
        };
        let (mut alo, mut ahi, mut blo, mut bhi) = (
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::INFINITY,
            f32::NEG_INFINITY,
        );
        let mut rmin = f32::INFINITY;
        for p in target {
            let (a, b, r) = fs.project(p)?;
            alo = alo.min(a);
            ahi = ahi.max(a);
            blo = blo.min(b);
            bhi = bhi.max(b);
            rmin = rmin.min(r);
        }
        let grow = (reach_m / rmin.max(1e-3)).min(2.0);
        let (alo, ahi, blo, bhi) = (alo - grow, ahi + grow, blo - grow, bhi + grow);
        let mut cell = pitch_rad * cell_scale;
        let side = ((ahi - alo).max(bhi - blo) / cell).ceil();
        if side > MAX_SIDE as f32 {
            cell *= side / MAX_SIDE as f32;
        }
        fs.a0 = alo;
        fs.b0 = blo;
        fs.inv_cell = 1.0 / cell;
        fs.nx = (((ahi - alo) / cell).ceil() as usize).clamp(1, MAX_SIDE);
        fs.ny = (((bhi - blo) / cell).ceil() as usize).clamp(1, MAX_SIDE);
        fs.near = vec![f32::INFINITY; fs.nx * fs.ny];
        for p in observed {
            if let Some((k, r)) = fs.cell_of(p) {
                let slot = &mut fs.near[k];
                if r < *slot {
                    *slot = r;
                }
            }
        }
        Some(fs)
    }

    /// Tangent-plane coordinates and depth along the view axis of `p`
    /// (within one narrow cell, depth orders points as range does);
    /// `None` behind the camera.
    #[inline]
    fn project(&self, p: &Point3<f32>) -> Option<(f32, f32, f32)> {
        let d = p - self.cam;
        let depth = d.dot(&self.f);
        if depth <= 1e-3 {
            return None;
        }
        let inv = 1.0 / depth;
        Some((d.dot(&self.e1) * inv, d.dot(&self.e2) * inv, depth))
    }

    #[inline]
    fn cell_of(&self, p: &Point3<f32>) -> Option<(usize, f32)> {
        let (a, b, r) = self.project(p)?;
        self.cell_at(a, b, r)
    }

    /// The cell of tangent-plane coordinates `(a, b)`, with the depth `r`.
    #[inline]
    fn cell_at(&self, a: f32, b: f32, r: f32) -> Option<(usize, f32)> {
        let i = (a - self.a0) * self.inv_cell;
        let j = (b - self.b0) * self.inv_cell;
        // (non-negative, so truncation is the floor)
        if !(i >= 0.0 && j >= 0.0 && i < self.nx as f32 && j < self.ny as f32) {
            return None;
        }
        Some((j as usize * self.nx + i as usize, r))
    }

    /// The depth of `q` along the view axis and the nearest depth observed
    /// in its cell; `None` outside the buffer or in a cell with no
    /// observation.
    #[inline]
    fn depths(&self, q: &Point3<f32>) -> Option<(f32, f32)> {
        self.cell_of(q).and_then(|c| self.observed(c))
    }

    /// Depth `r` in cell `k` with the nearest depth observed there; `None`
    /// where nothing was.
    #[inline]
    fn observed(&self, (k, r): (usize, f32)) -> Option<(f32, f32)> {
        let near = self.near[k];
        near.is_finite().then_some((r, near))
    }

    /// The depths (as [`FreeSpace::depths`]) of the cell-centred
    /// `n[0] × n[1] × n[2]` grid (at most [`BOX_CELLS`] a side) of points
    /// in box `b` of a gripper at
    /// `pose`, handed to `f` in order until it returns `false`.
    ///
    /// The points are an affine grid, so their offsets from the camera
    /// along `f`, `e1` and `e2` are sums of one term per grid axis, taken
    /// once per box: a point costs three sums of three and a division.
    pub(crate) fn visit_box(
        &self,
        pose: &Isometry3<f32>,
        b: &GripperBox,
        n: [usize; 3],
        mut f: impl FnMut(Option<(f32, f32)>) -> bool,
    ) {
        let rot = pose.rotation.to_rotation_matrix();
        let m = rot.matrix();
        let c = pose * b.center - self.cam;
        let proj = |v: Vector3<f32>| Vector3::new(v.dot(&self.f), v.dot(&self.e1), v.dot(&self.e2));
        let base = proj(c);
        // a grid axis' terms: the offsets of its cell centres, projected
        // (at most `BOX_CELLS` along an axis)
        let terms = |axis: usize| {
            let cells = n[axis].min(BOX_CELLS);
            let along = proj(m.column(axis) * b.half_extents[axis]);
            let mut t = [Vector3::zeros(); BOX_CELLS];
            for (i, ti) in t.iter_mut().enumerate().take(cells) {
                *ti = along * ((i as f32 + 0.5) / cells as f32 * 2.0 - 1.0);
            }
            (t, cells)
        };
        let ((tx, nx), (ty, ny), (tz, nz)) = (terms(0), terms(1), terms(2));
        for ux in &tx[..nx] {
            for uy in &ty[..ny] {
                let row = base + ux + uy;
                for uz in &tz[..nz] {
                    let q = row + uz;
                    let depths = if q.x <= 1e-3 {
                        None
                    } else {
                        let inv = 1.0 / q.x;
                        self.cell_at(q.y * inv, q.z * inv, q.x)
                            .and_then(|c| self.observed(c))
                    };
                    if !f(depths) {
                        return;
                    }
                }
            }
        }
    }

    /// Whether depths `(r, near)` lie behind the surface seen (see
    /// [`FreeSpace::seen`]).
    #[inline]
    fn behind(&self, (r, near): (f32, f32)) -> bool {
        r > near + self.tol
    }

    /// How far `q` lies behind the nearest surface seen on its ray, along
    /// the view axis; `None` unless `q` is occluded.
    #[cfg(test)]
    pub(crate) fn hidden_gap(&self, q: &Point3<f32>) -> Option<f32> {
        let (r, near) = self.depths(q)?;
        self.behind((r, near)).then_some(r - near)
    }

    /// What the camera saw at `q` (see the module docs).
    #[inline]
    pub(crate) fn seen(&self, q: &Point3<f32>) -> Seen {
        match self.depths(q) {
            None => Seen::NoData,
            Some(d) if self.behind(d) => Seen::Occluded,
            Some(_) => Seen::Free,
        }
    }
}

/// The share of the swept gripper of `grasp` (fingers and palm, each swept
/// back `sweep_m` along the approach) that lies behind a surface the camera
/// saw, on a grid of sample points per box. (Space with no observation at
/// all is not counted: a localizer that keeps only the region around the
/// target leaves most of the hand there, whatever the grasp.)
pub(crate) fn occluded_share(
    fs: &FreeSpace,
    grasp: &Grasp,
    gripper: &Gripper,
    sweep_m: f32,
) -> f32 {
    let boxes = collision_boxes(gripper, grasp.width_m, grasp.depth_m, sweep_m, 0.0);
    let (mut n, mut occluded) = (0usize, 0usize);
    for (k, b) in boxes.iter().enumerate() {
        let cells = if k < 2 { [2, 2, 8] } else { [4, 2, 6] };
        fs.visit_box(&grasp.pose, b, cells, |d| {
            n += 1;
            occluded += usize::from(d.is_some_and(|d| fs.behind(d)));
            true
        });
    }
    occluded as f32 / n.max(1) as f32
}

/// Whether either finger (at the grasp pose, no sweep, on a 2 × 2 × 4 grid
/// of points each) lies more than `max_share` behind a surface the camera
/// saw, by no more than `depth_m` along the view axis: a finger there is
/// in the item that hides it, or in what the item hides. A point further
/// behind is not in that item (it stands well in front of the grasp: a
/// mug in front of a roll of tape); what is there is unknown, as where
/// nothing was seen. A finger's count stops as soon as it decides.
pub(crate) fn finger_occluded(
    fs: &FreeSpace,
    grasp: &Grasp,
    gripper: &Gripper,
    depth_m: f32,
    max_share: f32,
) -> bool {
    const POINTS: usize = 16;
    // occluded points that make a finger's share exceed `max_share`
    let need = (0..=POINTS)
        .find(|&k| k as f32 / POINTS as f32 > max_share)
        .unwrap_or(POINTS + 1);
    if need > POINTS {
        return false;
    }
    let boxes = gripper.boxes(grasp.width_m, grasp.depth_m);
    for b in [&boxes.left_finger, &boxes.right_finger] {
        let (mut occluded, mut left) = (0usize, POINTS);
        fs.visit_box(&grasp.pose, b, [2, 2, 4], |d| {
            occluded += usize::from(d.is_some_and(|d| fs.behind(d) && d.0 - d.1 <= depth_m));
            left -= 1;
            // decided: over the share, or short of it with every point left
            occluded < need && occluded + left >= need
        });
        if occluded >= need {
            return true;
        }
    }
    false
}

/// The estimated angular pitch of the observations: `raw` points on the
/// target left `voxels` voxels of edge `voxel_m` at median range `range_m`.
pub(crate) fn estimate_pitch(raw: usize, voxels: usize, voxel_m: f32, range_m: f32) -> f32 {
    let spacing = voxel_m * (voxels as f32 / raw.max(1) as f32).sqrt().min(1.0);
    spacing / range_m.max(1e-3)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A wall 1 m away seen from the origin: space in front of it is free,
    /// behind it and outside the wall is not.
    #[test]
    fn space_in_front_of_what_was_seen_is_free() {
        let cam = Point3::origin();
        let mut wall = Vec::new();
        for i in -100..=100 {
            for j in -100..=100 {
                wall.push(Point3::new(i as f32 * 0.002, j as f32 * 0.002, 1.0));
            }
        }
        let target: Vec<Point3<f32>> = wall
            .iter()
            .filter(|p| p.x.abs() < 0.05 && p.y.abs() < 0.05)
            .copied()
            .collect();
        let fs = FreeSpace::new(cam, &target, wall.iter(), 0.002, 2.0, 0.2, 0.003).unwrap();
        let at = |x: f32, y: f32, z: f32| fs.seen(&Point3::new(x, y, z));
        assert_eq!(at(0.0, 0.0, 0.9), Seen::Free);
        assert_eq!(at(0.1, -0.1, 0.5), Seen::Free);
        assert_eq!(at(0.0, 0.0, 1.002), Seen::Free);
        assert_eq!(at(0.0, 0.0, 1.05), Seen::Occluded);
        let gap = fs.hidden_gap(&Point3::new(0.0, 0.0, 1.05)).unwrap();
        assert!((gap - 0.05).abs() < 1e-3, "{gap}");
        assert_eq!(fs.hidden_gap(&Point3::new(0.0, 0.0, 0.9)), None);
        assert_eq!(fs.hidden_gap(&Point3::new(0.3, 0.0, 0.95)), None);
        // outside the observed wall (|x| > 0.2 at 1 m)
        assert_eq!(at(0.3, 0.0, 0.95), Seen::NoData);
        // behind the camera
        assert_eq!(at(0.0, 0.0, -0.5), Seen::NoData);
        // a finger just behind the wall is in whatever the wall belongs
        // to; one far behind it is in unknown space
        let gripper = Gripper::default();
        let finger_at = |depth: f32| {
            let g = Grasp::from_axes(
                Point3::new(0.0, 0.0, depth),
                Vector3::y(),
                Vector3::x(),
                0.03,
                0.02,
                gripper.finger_width_m,
            )
            .unwrap();
            (
                finger_occluded(&fs, &g, &gripper, 0.085, 0.3),
                finger_occluded(&fs, &g, &gripper, 0.085, 0.99),
                finger_occluded(&fs, &g, &gripper, 0.085, 1.0),
            )
        };
        // wholly in the wall: over any share short of all of it
        assert_eq!(finger_at(1.05), (true, true, false));
        assert_eq!(finger_at(1.15), (false, false, false));
        assert_eq!(finger_at(0.95), (false, false, false));
        let pitch = estimate_pitch(10_000, 1_111, 0.006, 1.0);
        assert!((pitch - 0.002).abs() < 1e-4, "{pitch}");
    }

    /// A box's grid visited through its projected axis terms gives each
    /// point the depths its own projection gives (same cell, depth to a
    /// rounding), in the order of the axes, and stops when asked.
    #[test]
    fn a_box_grid_is_visited_as_its_points_project() {
        let cam = Point3::new(0.0, -0.45, 0.45);
        let mut u = crate::test_uniform(3);
        let mut seen = Vec::new();
        // a table and a crate on it, seen from the camera
        for i in -60..=60 {
            for j in -60..=60 {
                let (x, y) = (i as f32 * 0.002, j as f32 * 0.002);
                let z = if x.abs() < 0.03 && y.abs() < 0.03 {
                    0.05
                } else {
                    0.0
                };
                seen.push(Point3::new(x, y, z + 0.001 * (u() - 0.5)));
            }
        }
        let target: Vec<Point3<f32>> = seen.iter().filter(|p| p.z > 0.03).copied().collect();
        let fs = FreeSpace::new(cam, &target, seen.iter(), 0.003, 2.0, 0.15, 0.003).unwrap();
        let gripper = Gripper::default();
        let (mut with_data, mut behind) = (0, 0);
        for trial in 0..40 {
            let axis = Vector3::new(u() - 0.5, u() - 0.5, u() - 0.5).normalize();
            let rot = nalgebra::UnitQuaternion::from_axis_angle(
                &nalgebra::Unit::new_normalize(axis),
                6.0 * u(),
            );
            let at = Vector3::new(0.1 * (u() - 0.5), 0.1 * (u() - 0.5), 0.08 * u());
            let pose = Isometry3::from_parts(at.into(), rot);
            let boxes = collision_boxes(&gripper, 0.05, 0.03, 0.1, 0.0);
            for (k, b) in boxes.iter().enumerate() {
                let n = if k < 2 { [2, 2, 8] } else { [4, 2, 6] };
                let mut want = Vec::new();
                for i in 0..n[0] {
                    for j in 0..n[1] {
                        for l in 0..n[2] {
                            let t = |c: usize, s: usize| (c as f32 + 0.5) / s as f32 * 2.0 - 1.0;
                            let local = b.center
                                + Vector3::new(
                                    t(i, n[0]) * b.half_extents.x,
                                    t(j, n[1]) * b.half_extents.y,
                                    t(l, n[2]) * b.half_extents.z,
                                );
                            want.push(fs.depths(&(pose * local)));
                        }
                    }
                }
                let mut got = Vec::new();
                fs.visit_box(&pose, b, n, |d| {
                    got.push(d);
                    true
                });
                assert_eq!(got.len(), want.len());
                for (g, w) in got.iter().zip(&want) {
                    match (g, w) {
                        (None, None) => {}
                        (Some((gr, gn)), Some((wr, wn))) => {
                            assert!((gr - wr).abs() < 1e-5, "trial {trial}: {gr} vs {wr}");
                            assert_eq!(gn, wn, "trial {trial}: another cell");
                            with_data += 1;
                            behind += usize::from(fs.behind((*gr, *gn)));
                        }
                        _ => panic!("trial {trial}: {g:?} vs {w:?}"),
                    }
                }
                // stopped after the third point
                let mut calls = 0;
                fs.visit_box(&pose, b, n, |_| {
                    calls += 1;
                    calls < 3
                });
                assert_eq!(calls, 3);
            }
        }
        // the poses put points both in front of and behind what was seen
        assert!(with_data > 1000 && behind > 100, "{with_data} {behind}");
    }
}
