//! Arm execution and the safety layer every backend shares.
//!
//! Poses given to an [`ArmBackend`] are gripper poses in the **world** frame
//! (robot base, `z` up), in the grasp-frame convention of
//! [`crate::grasp`]. The pipeline checks every pose against the
//! [`Workspace`] before sending it, and every backend must check again with
//! [`Workspace::check_command`] before it moves.

use crate::error::Result;
use crate::grasp::Grasp;
use nalgebra::{Isometry3, Point3};
use serde::{Deserialize, Serialize};
use std::fmt;

/// The space the gripper may move in, and the motion limits.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Workspace {
    /// Lower corner of the allowed box (world frame, metres).
    pub min_m: [f32; 3],
    /// Upper corner of the allowed box (world frame, metres).
    pub max_m: [f32; 3],
    /// Height of the table top (world `z`, metres).
    pub table_height_m: f32,
    /// The grasp centre and fingertips stay at least this far above the table.
    pub min_height_above_table_m: f32,
    /// Fastest allowed Cartesian speed of the gripper.
    pub max_speed_m_s: f32,
    /// Strongest allowed gripping force.
    pub max_force_n: f32,
}

impl Default for Workspace {
    /// A 1.6 m × 1.6 m × 1.2 m box above a table at `z = 0`, 1 mm clearance,
    /// 0.25 m/s and 40 N.
    fn default() -> Self {
        Workspace {
            min_m: [-0.8, -0.8, 0.0],
            max_m: [0.8, 0.8, 1.2],
            table_height_m: 0.0,
            min_height_above_table_m: 0.001,
            max_speed_m_s: 0.25,
            max_force_n: 40.0,
        }
    }
}

/// A command the safety layer refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[non_exhaustive]
pub enum SafetyViolation {
    /// A pose with NaN or infinite numbers.
    #[error("{what} is not a finite pose")]
    NonFinite {
        /// Which pose.
        what: String,
    },
    /// A point outside the workspace box.
    #[error("{what} at ({:.3}, {:.3}, {:.3}) m is outside the workspace", position[0], position[1], position[2])]
    OutsideWorkspace {
        /// Which point.
        what: String,
        /// World position.
        position: [f32; 3],
    },
    /// A point too close to (or below) the table.
    #[error("{what} at z = {z_m:.3} m is below the minimum height {min_m:.3} m")]
    TooLow {
        /// Which point.
        what: String,
        /// Its height.
        z_m: f32,
        /// The lowest allowed height.
        min_m: f32,
    },
    /// Speed above the limit.
    #[error("speed {requested:.3} m/s exceeds the limit {limit:.3} m/s")]
    Speed {
        /// Requested.
        requested: f32,
        /// Allowed.
        limit: f32,
    },
    /// Force above the limit.
    #[error("force {requested:.1} N exceeds the limit {limit:.1} N")]
    Force {
        /// Requested.
        requested: f32,
        /// Allowed.
        limit: f32,
    },
    /// A gripper width outside what the gripper can do.
    #[error("gripper width {width_m:.4} m is invalid")]
    Width {
        /// Requested width.
        width_m: f32,
    },
    /// The workspace itself is malformed.
    #[error("the workspace is invalid: {reason}")]
    BadWorkspace {
        /// Why.
        reason: String,
    },
}

impl Workspace {
    /// Checks the box and limits are well-formed.
    pub fn validate(&self) -> std::result::Result<(), SafetyViolation> {
        let nums = self.min_m.iter().chain(&self.max_m).chain([
            &self.table_height_m,
            &self.min_height_above_table_m,
            &self.max_speed_m_s,
            &self.max_force_n,
        ]);
        let bad = |reason: &str| SafetyViolation::BadWorkspace {
            reason: reason.into(),
        };
        if !nums.into_iter().all(|v| v.is_finite()) {
            return Err(bad("non-finite number"));
        }
        if (0..3).any(|i| self.min_m[i] >= self.max_m[i]) {
            return Err(bad("min corner is not below the max corner"));
        }
        if self.max_speed_m_s <= 0.0
            || self.max_force_n <= 0.0
            || self.min_height_above_table_m < 0.0
        {
            return Err(bad("limits must be positive"));
        }
        Ok(())
    }

    /// Checks one world point.
    pub fn check_point(
        &self,
        what: &str,
        p: &Point3<f32>,
    ) -> std::result::Result<(), SafetyViolation> {
        if !p.coords.iter().all(|c| c.is_finite()) {
            return Err(SafetyViolation::NonFinite { what: what.into() });
        }
        if (0..3).any(|i| p[i] < self.min_m[i] || p[i] > self.max_m[i]) {
            return Err(SafetyViolation::OutsideWorkspace {
                what: what.into(),
                position: [p.x, p.y, p.z],
            });
        }
        let min_z = self.table_height_m + self.min_height_above_table_m;
        if p.z < min_z {
            return Err(SafetyViolation::TooLow {
                what: what.into(),
                z_m: p.z,
                min_m: min_z,
            });
        }
        Ok(())
    }

    /// Checks a gripper pose: its origin and its fingertips (`depth_m` along
    /// the approach axis) must be inside the box and above the table.
    pub fn check_pose(
        &self,
        what: &str,
        pose: &Isometry3<f32>,
        depth_m: f32,
    ) -> std::result::Result<(), SafetyViolation> {
        self.validate()?;
        let finite = pose.translation.vector.iter().all(|c| c.is_finite())
            && pose.rotation.coords.iter().all(|c| c.is_finite())
            && depth_m.is_finite();
        if !finite {
            return Err(SafetyViolation::NonFinite { what: what.into() });
        }
        let origin = Point3::from(pose.translation.vector);
        self.check_point(what, &origin)?;
        let tips = origin + pose.rotation * nalgebra::Vector3::z() * depth_m;
        self.check_point(&format!("{what} fingertips"), &tips)
    }

    /// Checks a whole command against the box and the motion limits.
    pub fn check_command(&self, command: &ArmCommand) -> std::result::Result<(), SafetyViolation> {
        self.validate()?;
        let limits = |m: &Motion| -> std::result::Result<(), SafetyViolation> {
            if !(m.speed_m_s.is_finite() && m.speed_m_s > 0.0 && m.speed_m_s <= self.max_speed_m_s)
            {
                return Err(SafetyViolation::Speed {
                    requested: m.speed_m_s,
                    limit: self.max_speed_m_s,
                });
            }
            if !(m.force_n.is_finite() && m.force_n >= 0.0 && m.force_n <= self.max_force_n) {
                return Err(SafetyViolation::Force {
                    requested: m.force_n,
                    limit: self.max_force_n,
                });
            }
            Ok(())
        };
        match command {
            ArmCommand::Grasp {
                grasp,
                lift_m,
                motion,
            } => {
                limits(motion)?;
                if !(grasp.width_m.is_finite() && grasp.width_m >= 0.0) {
                    return Err(SafetyViolation::Width {
                        width_m: grasp.width_m,
                    });
                }
                self.check_pose("grasp", &grasp.pose, grasp.depth_m)?;
                let lifted = Isometry3::from_parts(
                    (grasp.pose.translation.vector + nalgebra::Vector3::z() * *lift_m).into(),
                    grasp.pose.rotation,
                );
                if !lift_m.is_finite() || *lift_m < 0.0 {
                    return Err(SafetyViolation::NonFinite {
                        what: "lift".into(),
                    });
                }
                self.check_pose("lifted grasp", &lifted, grasp.depth_m)
            }
            ArmCommand::Place {
                pose,
                depth_m,
                motion,
            } => {
                limits(motion)?;
                self.check_pose("place pose", pose, *depth_m)
            }
            ArmCommand::Handover {
                pose,
                depth_m,
                user_position,
                motion,
            } => {
                limits(motion)?;
                self.check_pose("handover pose", pose, *depth_m)?;
                if !user_position.coords.iter().all(|c| c.is_finite()) {
                    return Err(SafetyViolation::NonFinite {
                        what: "user position".into(),
                    });
                }
                Ok(())
            }
            ArmCommand::Open | ArmCommand::Stop => Ok(()),
        }
    }
}

/// Speed and force of one motion.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Motion {
    /// Cartesian speed of the gripper, m/s.
    pub speed_m_s: f32,
    /// Gripping force, N.
    pub force_n: f32,
}

impl Default for Motion {
    /// 0.1 m/s, 20 N.
    fn default() -> Self {
        Motion {
            speed_m_s: 0.1,
            force_n: 20.0,
        }
    }
}

/// What the arm is asked to do. All poses are world-frame gripper poses.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum ArmCommand {
    /// Approach along the grasp's approach axis, close the fingers at the
    /// grasp, then lift straight up by `lift_m`.
    Grasp {
        /// The grasp (world frame), produced by a grasp detector.
        grasp: Grasp,
        /// Lift height after closing.
        lift_m: f32,
        /// Speed and force.
        motion: Motion,
    },
    /// Move the held item so the gripper is at `pose`, open, retreat.
    Place {
        /// Gripper pose at release.
        pose: Isometry3<f32>,
        /// Finger depth of the held grasp (for the fingertip check).
        depth_m: f32,
        /// Speed and force.
        motion: Motion,
    },
    /// Move the held item to the user and release it when they take it.
    Handover {
        /// Gripper pose at the handover.
        pose: Isometry3<f32>,
        /// Finger depth of the held grasp.
        depth_m: f32,
        /// Where the user is (the free part should point there).
        user_position: Point3<f32>,
        /// Speed and force.
        motion: Motion,
    },
    /// Open the gripper where it is.
    Open,
    /// Stop all motion now.
    Stop,
}

impl ArmCommand {
    /// The command's name.
    pub fn name(&self) -> &'static str {
        match self {
            ArmCommand::Grasp { .. } => "grasp",
            ArmCommand::Place { .. } => "place",
            ArmCommand::Handover { .. } => "handover",
            ArmCommand::Open => "open",
            ArmCommand::Stop => "stop",
        }
    }
}

/// Why an arm action failed (the same reasons for every backend, so
/// experiments can count them).
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case", tag = "kind")]
#[non_exhaustive]
pub enum ArmFailure {
    /// The gripper hit something on the way or at the grasp.
    Collision {
        /// What it hit (`table`, `wall`, an object name).
        with: String,
    },
    /// The fingers closed on nothing, or not on the target.
    MissedTarget,
    /// The fingers closed on the target but on another part.
    WrongPart {
        /// The part actually grasped.
        got: String,
    },
    /// The contacts did not hold the item against gravity.
    Slipped,
    /// Nothing is held (place / handover with an empty gripper).
    NothingHeld,
    /// The pose cannot be reached.
    Unreachable {
        /// Why.
        reason: String,
    },
    /// The driver failed (crashed, timed out, answered garbage).
    Driver {
        /// What happened.
        reason: String,
    },
}

impl ArmFailure {
    /// A short key for tables (`collision`, `missed-target`, ...).
    pub fn key(&self) -> &'static str {
        match self {
            ArmFailure::Collision { .. } => "collision",
            ArmFailure::MissedTarget => "missed-target",
            ArmFailure::WrongPart { .. } => "wrong-part",
            ArmFailure::Slipped => "slipped",
            ArmFailure::NothingHeld => "nothing-held",
            ArmFailure::Unreachable { .. } => "unreachable",
            ArmFailure::Driver { .. } => "driver",
        }
    }
}

impl fmt::Display for ArmFailure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ArmFailure::Collision { with } => write!(f, "collision with {with}"),
            ArmFailure::MissedTarget => f.write_str("closed on nothing of the target"),
            ArmFailure::WrongPart { got } => write!(f, "grasped the wrong part ({got})"),
            ArmFailure::Slipped => f.write_str("the item slipped"),
            ArmFailure::NothingHeld => f.write_str("nothing is held"),
            ArmFailure::Unreachable { reason } => write!(f, "unreachable: {reason}"),
            ArmFailure::Driver { reason } => write!(f, "driver: {reason}"),
        }
    }
}

/// What the arm reports after a successful command.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ArmReport {
    /// The item now held, if any.
    pub holding: Option<String>,
    /// Measured finger opening, when the gripper reports it.
    pub gripper_width_m: Option<f32>,
    /// Free-text detail (for a handover: which part points to the user).
    pub message: String,
}

/// A robot arm with a parallel-jaw gripper.
///
/// `execute` returns `Ok` when the action succeeded; an unsuccessful action
/// is [`crate::Error::ArmFailed`] with an [`ArmFailure`], a refused pose is
/// [`crate::Error::Safety`]. Backends check commands against their
/// [`Workspace`] before moving.
pub trait ArmBackend: Send + Sync {
    /// A short name for logs.
    fn name(&self) -> &str;
    /// The arm's own workspace and limits.
    fn workspace(&self) -> Workspace;
    /// Executes one command.
    fn execute(&self, command: &ArmCommand) -> Result<ArmReport>;
    /// Stops all motion now.
    fn stop(&self) -> Result<()>;
}

crate::forward_impls!(ArmBackend {
    fn name(&self) -> &str;
    fn workspace(&self) -> Workspace;
    fn execute(&self, command: &ArmCommand) -> Result<ArmReport>;
    fn stop(&self) -> Result<()>;
});

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Translation3, UnitQuaternion, Vector3};

    fn grasp_at(x: f32, y: f32, z: f32) -> Grasp {
        Grasp::from_axes(
            Point3::new(x, y, z),
            -Vector3::z(),
            Vector3::x(),
            0.04,
            0.02,
            0.02,
        )
        .unwrap()
    }

    #[test]
    fn workspace_box_and_table() {
        let ws = Workspace {
            min_m: [-0.8, -0.8, -0.5],
            ..Workspace::default()
        };
        let ok = ArmCommand::Grasp {
            grasp: grasp_at(0.3, 0.0, 0.05),
            lift_m: 0.1,
            motion: Motion::default(),
        };
        assert_eq!(ws.check_command(&ok), Ok(()));
        let far = ArmCommand::Grasp {
            grasp: grasp_at(2.0, 0.0, 0.05),
            lift_m: 0.1,
            motion: Motion::default(),
        };
        assert!(matches!(
            ws.check_command(&far),
            Err(SafetyViolation::OutsideWorkspace { .. })
        ));
        // fingertips 2 cm below a centre at 1 cm: into the table
        let low = ArmCommand::Grasp {
            grasp: grasp_at(0.3, 0.0, 0.01),
            lift_m: 0.1,
            motion: Motion::default(),
        };
        assert!(matches!(
            ws.check_command(&low),
            Err(SafetyViolation::TooLow { .. })
        ));
        let fast = ArmCommand::Grasp {
            grasp: grasp_at(0.3, 0.0, 0.05),
            lift_m: 0.1,
            motion: Motion {
                speed_m_s: 3.0,
                force_n: 10.0,
            },
        };
        assert!(matches!(
            ws.check_command(&fast),
            Err(SafetyViolation::Speed { .. })
        ));
        let nan = ArmCommand::Place {
            pose: Isometry3::from_parts(
                Translation3::new(f32::NAN, 0.0, 0.3),
                UnitQuaternion::identity(),
            ),
            depth_m: 0.02,
            motion: Motion::default(),
        };
        assert!(matches!(
            ws.check_command(&nan),
            Err(SafetyViolation::NonFinite { .. })
        ));
        let bad = Workspace {
            min_m: [1.0, 0.0, 0.0],
            ..ws
        };
        assert!(matches!(
            bad.check_command(&ArmCommand::Open),
            Err(SafetyViolation::BadWorkspace { .. })
        ));
    }
}
