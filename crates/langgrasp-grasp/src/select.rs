//! Task-aware selection: the step's intent decides among good grasps.
//!
//! The detector's quality `q ∈ [0, 1]` ranks grasps geometrically. Among
//! the *good* ones, `q ≥ q_best − good_margin`, the purpose adds a task
//! term `τ ∈ [0, 1]` and they are ranked by `(1 − λ)·q + λ·τ`; the others
//! follow by `q`:
//! - [`GraspPurpose::Handover`] with a user position `u`: `τ = (1 + z·ĥ)/2`
//!   with `ĥ` the horizontal unit vector from the grasp centre toward the
//!   user (`u − c` less its component along `up`) and `z` the approach
//!   axis — the hand comes from the side away from the user, so the item,
//!   and the part left free, is presented to them (`λ =
//!   handover_weight`). A hand from straight above leaves every side free:
//!   `τ = ½`, however high the user stands. (Measured along `u − c` itself,
//!   a user standing higher than the item marked every hand from above
//!   down: on a bowl in the simulated Table 5, a hand from the side
//!   pinching the rim vertically, its lower finger reaching under the rim
//!   into what the camera could not see, outranked the better hands from
//!   above and hit the bowl.) The grasp itself is on the requested part
//!   (the plan names the part to hold), so the other part stays free.
//! - [`GraspPurpose::Place`]: `τ = (1 + clamp((−z·up − cos 45°) / (1 −
//!   cos 45°), 0, 1))/2`, a top-down hold that lets the item be set down
//!   upright (`λ = place_weight`): 1 straight down, ½ for any approach
//!   more than 45° from it. A hand tilted 30° down holds the item no
//!   better for setting it down than a level one (its lower finger is the
//!   nearer the surface), and reaches over and behind it into what the
//!   camera saw least (a shelf above, a vase's shoulder): in the simulated
//!   Table 5 it was chosen over level grasps of nearly the same quality
//!   and collided.
//! - [`GraspPurpose::Pick`]: `λ = 0`.
//!
//! Part restriction ("for use, the handle") is geometric and applies to
//! every purpose: when the localization names target points, grasps must
//! close on them (see [`crate::antipodal`]); the dilated surroundings are
//! only obstacles.

use crate::antipodal::Candidate;
use crate::error::GraspError;
use langgrasp_core::{Grasp, GraspIntent, GraspPurpose, Localization};
use nalgebra::Vector3;

/// Parameters of the task-aware selection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskConfig {
    /// Grasps within this much quality of the best are "good" and re-ranked.
    pub good_margin: f32,
    /// Weight λ of the handover term. The default, 0.15, leans toward the
    /// user's side only among grasps close in quality: in the simulated
    /// Table 5 (`langgrasp eval e2e`, 8 seeds, 360 trials) a stronger pull
    /// chose tilted approaches reaching behind items, into what the camera
    /// does not see: 284 trials succeeded at 0.6, 291 at 0.15, 297 at 0
    /// (measured when the term still looked at the user in 3-D).
    /// The item is turned to the user at delivery in any case.
    pub handover_weight: f32,
    /// Weight λ of the place term.
    pub place_weight: f32,
}

impl Default for TaskConfig {
    fn default() -> Self {
        TaskConfig {
            good_margin: 0.15,
            handover_weight: 0.15,
            place_weight: 0.3,
        }
    }
}

impl TaskConfig {
    /// Checks every value is finite and in `[0, 1]`.
    ///
    /// # Errors
    /// [`GraspError::InvalidConfig`] naming the bad field.
    pub fn validate(&self) -> Result<(), GraspError> {
        for (name, v) in [
            ("task.good_margin", self.good_margin),
            ("task.handover_weight", self.handover_weight),
            ("task.place_weight", self.place_weight),
        ] {
            if !(v.is_finite() && (0.0..=1.0).contains(&v)) {
                return Err(GraspError::config(name, format!("{v} is not in [0, 1]")));
            }
        }
        Ok(())
    }
}

/// Approaches further than this from straight down count as level for the
/// place term, degrees.
const PLACE_TOP_DOWN_DEG: f32 = 45.0;

/// The task term `τ` of a grasp for an intent (`None` for a plain pick or a
/// handover without a user position).
pub fn task_term(grasp: &Grasp, intent: &GraspIntent) -> Option<f32> {
    let z = grasp.approach();
    match intent.purpose {
        GraspPurpose::Pick => None,
        GraspPurpose::Place => {
            let c0 = PLACE_TOP_DOWN_DEG.to_radians().cos();
            let down = ((-z.dot(&intent.up) - c0) / (1.0 - c0)).clamp(0.0, 1.0);
            Some(0.5 * (1.0 + down))
        }
        GraspPurpose::Handover => {
            let u = intent.user_position?;
            let up = intent.up.try_normalize(1e-9)?;
            let d = u - grasp.center();
            let dir = (d - up * d.dot(&up)).try_normalize(1e-9)?;
            Some(((1.0 + z.dot(&dir)) * 0.5).clamp(0.0, 1.0))
        }
    }
}

/// Re-ranks candidates (sorted best quality first) for the intent.
pub(crate) fn task_rank(
    cands: Vec<Candidate>,
    intent: &GraspIntent,
    cfg: &TaskConfig,
) -> Vec<Grasp> {
    let lambda = match intent.purpose {
        GraspPurpose::Pick => 0.0,
        GraspPurpose::Place => cfg.place_weight,
        GraspPurpose::Handover => cfg.handover_weight,
    };
    let Some(best) = cands.first().map(|c| c.quality) else {
        return Vec::new();
    };
    if lambda == 0.0 {
        return cands.into_iter().map(|c| c.grasp).collect();
    }
    let split = cands
        .iter()
        .position(|c| c.quality < best - cfg.good_margin)
        .unwrap_or(cands.len());
    let mut good: Vec<(f32, Grasp)> = cands[..split]
        .iter()
        .map(|c| {
            let key = match task_term(&c.grasp, intent) {
                Some(t) => (1.0 - lambda) * c.quality + lambda * t,
                None => c.quality,
            };
            (key, c.grasp.clone())
        })
        .collect();
    good.sort_by(|a, b| b.0.total_cmp(&a.0));
    good.into_iter()
        .map(|(_, g)| g)
        .chain(cands[split..].iter().map(|c| c.grasp.clone()))
        .collect()
}

/// The intent with `up` normalised, after checking every number is finite.
pub(crate) fn checked_intent(intent: &GraspIntent) -> Result<GraspIntent, GraspError> {
    let up = intent
        .up
        .try_normalize(1e-6)
        .filter(|u: &Vector3<f32>| u.iter().all(|c| c.is_finite()))
        .ok_or_else(|| GraspError::input("intent.up", "must be a finite non-zero vector"))?;
    if !intent.camera_position.coords.iter().all(|c| c.is_finite()) {
        return Err(GraspError::input(
            "intent.camera_position",
            "must be finite",
        ));
    }
    if let Some(u) = intent.user_position
        && !u.coords.iter().all(|c| c.is_finite())
    {
        return Err(GraspError::input("intent.user_position", "must be finite"));
    }
    Ok(GraspIntent {
        up,
        ..intent.clone()
    })
}

/// Validates the clouds and returns which region points are target points.
pub(crate) fn target_mask(loc: &Localization) -> Result<Vec<bool>, GraspError> {
    loc.region
        .validate()
        .map_err(|e| GraspError::input("region", e.to_string()))?;
    if let Some(c) = &loc.context {
        c.validate()
            .map_err(|e| GraspError::input("context", e.to_string()))?;
    }
    let n = loc.region.len();
    match &loc.target {
        None => Ok(vec![true; n]),
        Some(t) => {
            let mut mask = vec![false; n];
            for &i in t {
                let slot = mask.get_mut(i as usize).ok_or_else(|| {
                    GraspError::input(
                        "target",
                        format!("index {i} is out of range for {n} region points"),
                    )
                })?;
                *slot = true;
            }
            Ok(mask)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::task_term;
    use langgrasp_core::{Grasp, GraspIntent, GraspPurpose};
    use nalgebra::{Point3, Vector3};

    /// A grasp at the origin approaching `deg` below the horizontal (90:
    /// straight down), closing along `y`.
    fn tilted(deg: f32) -> Grasp {
        let r = deg.to_radians();
        let z = Vector3::new(r.cos(), 0.0, -r.sin());
        Grasp::from_axes(Point3::origin(), z, Vector3::y(), 0.04, 0.02, 0.02).unwrap()
    }

    fn intent(purpose: GraspPurpose) -> GraspIntent {
        GraspIntent {
            object: "vase".into(),
            part: None,
            purpose,
            up: Vector3::z(),
            camera_position: Point3::new(-0.5, 0.0, 0.5),
            user_position: None,
        }
    }

    /// For a place, straight down is best; a level hand and one tilted 30°
    /// down score the same (the tilt holds the item no better for setting
    /// it down); steeper tilts rise toward straight down.
    #[test]
    fn the_place_term_rewards_only_a_hand_from_above() {
        let place = intent(GraspPurpose::Place);
        let t = |deg: f32| task_term(&tilted(deg), &place).unwrap();
        assert!((t(90.0) - 1.0).abs() < 1e-5, "{}", t(90.0));
        assert!((t(0.0) - 0.5).abs() < 1e-5, "{}", t(0.0));
        assert!((t(30.0) - 0.5).abs() < 1e-5, "{}", t(30.0));
        assert!((t(45.0) - 0.5).abs() < 1e-4, "{}", t(45.0));
        assert!(t(60.0) > 0.5 && t(60.0) < t(75.0) && t(75.0) < 1.0);
        assert_eq!(task_term(&tilted(30.0), &intent(GraspPurpose::Pick)), None);
    }

    /// For a handover, a hand from the side away from the user scores
    /// highest and one from the user's side lowest, whatever the user's
    /// height; a hand from straight above scores ½, even with the user
    /// standing well above the item; a user straight above gives no term.
    #[test]
    fn the_handover_term_looks_at_the_user_across_the_table() {
        for height in [0.0f32, 0.35, 1.5] {
            let handover = GraspIntent {
                user_position: Some(Point3::new(1.0, 0.0, height)),
                ..intent(GraspPurpose::Handover)
            };
            let t = |deg: f32| task_term(&tilted(deg), &handover).unwrap();
            assert!((t(0.0) - 1.0).abs() < 1e-5, "height {height}: {}", t(0.0));
            assert!((t(90.0) - 0.5).abs() < 1e-5, "height {height}: {}", t(90.0));
            assert!(t(0.0) > t(30.0) && t(30.0) > t(60.0) && t(60.0) > t(90.0));
            let mut from_user = tilted(0.0);
            from_user.pose.rotation =
                nalgebra::UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f32::consts::PI)
                    * from_user.pose.rotation;
            assert!(task_term(&from_user, &handover).unwrap() < 1e-5);
        }
        let above = GraspIntent {
            user_position: Some(Point3::new(0.0, 0.0, 1.0)),
            ..intent(GraspPurpose::Handover)
        };
        assert_eq!(task_term(&tilted(0.0), &above), None);
    }
}
