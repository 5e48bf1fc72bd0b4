//! Post-processing shared by every detector of this crate: part
//! restriction, task-aware ranking, collision filtering and NMS.

use crate::antipodal::Candidate;
use crate::collision::{CollisionChecker, collides_linear};
use crate::nms::is_duplicate;
use crate::select::{TaskConfig, task_rank};
use crate::support::Support;
use langgrasp_core::{Grasp, GraspIntent, GraspTarget, Gripper, Localization};
use nalgebra::Point3;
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
}

/// Ranks `cands` (sorted best quality first) for the intent, then walks
/// them in rank order keeping each grasp that duplicates no kept grasp and
/// collides neither with `checker` (the downsampled obstacles, with its
/// margin) nor with the full-resolution context and region (no margin).
pub(crate) fn finish(
    cands: Vec<Candidate>,
    f: &Finish<'_>,
    checker: &CollisionChecker,
    loc: &Localization,
    intent: &GraspIntent,
) -> Vec<Grasp> {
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
    let target = GraspTarget {
        object: intent.object.clone(),
        part: intent.part.clone(),
    };
    let mut kept: Vec<Grasp> = Vec::new();
    for mut g in ranked {
        if kept.len() >= f.max_grasps {
            break;
        }
        if kept
            .iter()
            .any(|k| is_duplicate(k, &g, f.nms_distance_m, f.nms_angle_rad))
        {
            continue;
        }
        if f.support
            .is_some_and(|s| s.lowest_height(&g, f.gripper, f.sweep_m) < 0.5 * s.clearance_m)
            || checker.collides(&g)
            || collides_linear(&g, f.gripper, f.sweep_m, 0.0, &full_ctx)
            || (loc.context.is_some()
                && collides_linear(&g, f.gripper, f.sweep_m, 0.0, &full_region))
        {
            continue;
        }
        g.target = Some(target.clone());
        kept.push(g);
    }
    kept
}
