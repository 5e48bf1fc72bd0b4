//! Parallel-jaw gripper geometry.

use crate::error::{Error, Result};
use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

/// The geometry of a two-finger parallel-jaw gripper, in metres.
///
/// All boxes are given in the grasp frame of [`crate::grasp::Grasp`]
/// (`z` approach, `x` closing, `y = z × x`, origin `depth` short of the
/// fingertips):
///
/// ```text
///            y (finger width)
///            |
///   palm ====+====            z (approach) points up the page, toward the object
///        |   |   |
///  left  |   o   |  right     o = grasp origin, fingertips at z = depth
///        |       |
///        <-- w -->            w = opening width (along x)
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gripper {
    /// Largest opening between the finger pads.
    pub max_opening_m: f32,
    /// Finger size along `y` (GraspNet's grasp "height").
    pub finger_width_m: f32,
    /// Finger size along the approach axis `z`.
    pub finger_length_m: f32,
    /// Finger size along the closing axis `x`.
    pub finger_thickness_m: f32,
    /// Depth of the palm block behind the fingers, along `z`.
    pub palm_depth_m: f32,
}

impl Default for Gripper {
    /// A common two-finger gripper (Robotiq 2F-85 class): 85 mm stroke,
    /// 45 mm fingers, 20 mm pads, 10 mm thick.
    fn default() -> Self {
        Gripper {
            max_opening_m: 0.085,
            finger_width_m: 0.02,
            finger_length_m: 0.045,
            finger_thickness_m: 0.01,
            palm_depth_m: 0.02,
        }
    }
}

/// A box of the gripper model: centre and half-extents in the grasp frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripperBox {
    /// Centre, grasp frame.
    pub center: Point3<f32>,
    /// Half-extents along the grasp frame axes.
    pub half_extents: Vector3<f32>,
}

impl GripperBox {
    /// Whether a grasp-frame point lies inside the box.
    #[inline]
    pub fn contains(&self, p: &Point3<f32>) -> bool {
        let d = p - self.center;
        d.x.abs() <= self.half_extents.x
            && d.y.abs() <= self.half_extents.y
            && d.z.abs() <= self.half_extents.z
    }
}

/// The gripper model at one opening width and grasp depth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripperBoxes {
    /// Finger at `−x`.
    pub left_finger: GripperBox,
    /// Finger at `+x`.
    pub right_finger: GripperBox,
    /// Palm block behind the fingers.
    pub palm: GripperBox,
    /// The free space between the fingers (where the object must be).
    pub closing_region: GripperBox,
}

impl Gripper {
    /// Checks every dimension is finite and positive.
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [
            ("max_opening_m", self.max_opening_m),
            ("finger_width_m", self.finger_width_m),
            ("finger_length_m", self.finger_length_m),
            ("finger_thickness_m", self.finger_thickness_m),
            ("palm_depth_m", self.palm_depth_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::invalid(
                    format!("gripper.{name}"),
                    format!("{v} must be finite and positive"),
                ));
            }
        }
        Ok(())
    }

    /// The boxes of the gripper opened to `width_m` with the fingertips
    /// `depth_m` beyond the grasp origin.
    pub fn boxes(&self, width_m: f32, depth_m: f32) -> GripperBoxes {
        let half_w = width_m * 0.5;
        let t = self.finger_thickness_m;
        let fw = self.finger_width_m * 0.5;
        let finger_z = depth_m - self.finger_length_m * 0.5;
        let finger_half = Vector3::new(t * 0.5, fw, self.finger_length_m * 0.5);
        let base_z = depth_m - self.finger_length_m;
        GripperBoxes {
            left_finger: GripperBox {
                center: Point3::new(-half_w - t * 0.5, 0.0, finger_z),
                half_extents: finger_half,
            },
            right_finger: GripperBox {
                center: Point3::new(half_w + t * 0.5, 0.0, finger_z),
                half_extents: finger_half,
            },
            palm: GripperBox {
                center: Point3::new(0.0, 0.0, base_z - self.palm_depth_m * 0.5),
                half_extents: Vector3::new(half_w + t, fw, self.palm_depth_m * 0.5),
            },
            closing_region: GripperBox {
                center: Point3::new(0.0, 0.0, finger_z),
                half_extents: Vector3::new(half_w, fw, self.finger_length_m * 0.5),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn boxes_are_where_the_doc_says() {
        let g = Gripper::default();
        let b = g.boxes(0.05, 0.02);
        // fingertips at z = depth, fingers outside the opening
        assert!((b.left_finger.center.z + b.left_finger.half_extents.z - 0.02).abs() < 1e-6);
        assert!((b.right_finger.center.x - b.right_finger.half_extents.x - 0.025).abs() < 1e-6);
        assert!(b.closing_region.contains(&Point3::new(0.0, 0.0, 0.0)));
        assert!(!b.closing_region.contains(&Point3::new(0.0, 0.0, 0.03)));
        assert!(b.palm.contains(&Point3::new(0.0, 0.0, 0.02 - 0.045 - 0.01)));
        assert!(g.validate().is_ok());
        assert!(
            Gripper {
                max_opening_m: f32::NAN,
                ..g
            }
            .validate()
            .is_err()
        );
    }
}
