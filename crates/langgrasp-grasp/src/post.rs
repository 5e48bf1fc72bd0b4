//! Post-processing shared by every detector of this crate: part
//! restriction, task-aware ranking, collision filtering and NMS.

use crate::antipodal::Candidate;
use crate::collision::{CollisionChecker, PointGrid, collision_boxes};
use crate::freespace::FreeSpace;
use crate::nms::is_duplicate;
use crate::select::{TaskConfig, task_rank};
use crate::support::Support;
use crate::walls::Wall;
use langgrasp_core::{Grasp, GraspIntent, GraspTarget, Gripper, Localization};
use nalgebra::{Point3, Vector3};
use std::borrow::Cow;

/// What the final selection needs.
pub(crate) struct Finish<'a> {
    pub gripper: &'a Gripper,
    pub sweep_m: f32,
    pub nms_distance_m: f32,
    pub nms_angle_rad: f32,
    pub max_grasps: usize,
    pub task: &'a TaskConfig,
    /// The support plane under the target, when one was found: its points
    /// are not obstacles, the plane itself is (analytically).
    pub support: Option<Support>,
    /// Where a kept grasp's gripper can be (the targets' bounds widened by
    /// the gripper's reach); points outside are not checked. `None`: all.
    pub bounds: Option<(Vector3<f32>, Vector3<f32>)>,
    /// Walls beside the target, continued where the camera saw no free
    /// space (the `walls` module).
    pub walls: &'a [Wall],
    /// What the camera saw to be free, for the walls.
    pub free: Option<&'a FreeSpace>,
}

/// What [`finish`] did with the candidates it was given.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub(crate) struct FinishStats {
    /// Dropped as duplicates of a kept grasp.
    pub duplicates: usize,
    /// Dropped for a collision (support, downsampled or full clouds).
    pub collisions: usize,
    /// Not examined: `max_grasps` were kept first.
    pub unexamined: usize,
}

/// Ranks `cands` (sorted best quality first) for the intent, then walks
/// them in rank order keeping each grasp that duplicates no kept grasp and
/// collides neither with the support plane, a wall, `checker` (the
/// downsampled obstacles, with its margin) nor the full-resolution context
/// and region (no margin).
pub(crate) fn finish(
    cands: Vec<Candidate>,
    f: &Finish<'_>,
    checker: &CollisionChecker,
    loc: &Localization,
    intent: &GraspIntent,
) -> (Vec<Grasp>, FinishStats) {
    let ranked = task_rank(cands, intent, f.task);
    let off_support = |pts: &'_ [Point3<f32>]| -> Vec<Point3<f32>> {
        match &f.support {
            Some(s) => pts.iter().filter(|p| !s.is_support(p)).copied().collect(),
            None => pts.to_vec(),
        }
    };
    let full_ctx: Cow<'_, [Point3<f32>]> = match &f.support {
        Some(_) => Cow::Owned(off_support(&loc.context_cloud().points)),
        None => Cow::Borrowed(&loc.context_cloud().points),
    };
    let full_region: Cow<'_, [Point3<f32>]> = match (&f.support, loc.context.is_some()) {
        (Some(_), true) => Cow::Owned(off_support(&loc.region.points)),
        _ => Cow::Borrowed(&loc.region.points),
    };
    let ctx_grid = PointGrid::new(&full_ctx, f.bounds);
    let region_grid = loc
        .context
        .is_some()
        .then(|| PointGrid::new(&full_region, f.bounds));
    let exact = |g: &Grasp, grid: &PointGrid| {
        collision_boxes(f.gripper, g.width_m, g.depth_m, f.sweep_m, 0.0)
            .iter()
            .any(|b| grid.any_in_box(g, b))
    };
    let target = GraspTarget {
        object: intent.object.clone(),
        part: intent.part.clone(),
    };
    let mut kept: Vec<Grasp> = Vec::new();
    let mut stats = FinishStats::default();
    let total = ranked.len();
    for (seen, mut g) in ranked.into_iter().enumerate() {
        if kept.len() >= f.max_grasps {
            stats.unexamined = total - seen;
            break;
        }
        if kept
            .iter()
            .any(|k| is_duplicate(k, &g, f.nms_distance_m, f.nms_angle_rad))
        {
            stats.duplicates += 1;
            continue;
        }
        if f.support
            .is_some_and(|s| s.lowest_height(&g, f.gripper, f.sweep_m) < 0.5 * s.clearance_m)
            || crate::walls::any_blocks(f.walls, &g, f.gripper, f.sweep_m, f.free)
            || checker.collides(&g)
            || exact(&g, &ctx_grid)
            || region_grid.as_ref().is_some_and(|r| exact(&g, r))
        {
            stats.collisions += 1;
            continue;
        }
        g.target = Some(target.clone());
        kept.push(g);
    }
    (kept, stats)
}
