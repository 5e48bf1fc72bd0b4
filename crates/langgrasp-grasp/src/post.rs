//! Post-processing shared by every detector of this crate: part
//! restriction, task-aware ranking, collision filtering and NMS.

use crate::antipodal::Candidate;
use crate::collision::{CollisionChecker, collides_linear};
use crate::nms::is_duplicate;
use crate::select::{TaskConfig, task_rank};
use langgrasp_core::{Grasp, GraspIntent, GraspTarget, Gripper, Localization};

/// What the final selection needs.
pub(crate) struct Finish<'a> {
    pub gripper: &'a Gripper,
    pub sweep_m: f32,
    pub nms_distance_m: f32,
    pub nms_angle_rad: f32,
    pub max_grasps: usize,
    pub task: &'a TaskConfig,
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
    let full_ctx = &loc.context_cloud().points;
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
        if checker.collides(&g)
            || collides_linear(&g, f.gripper, f.sweep_m, 0.0, full_ctx)
            || (loc.context.is_some()
                && collides_linear(&g, f.gripper, f.sweep_m, 0.0, &loc.region.points))
        {
            continue;
        }
        g.target = Some(target.clone());
        kept.push(g);
    }
    kept
}
