//! Parallel-jaw grasps and their GraspNet-1Billion form.
//!
//! # The grasp frame (used everywhere in langgrasp)
//!
//! A [`Grasp`]'s `pose` maps grasp-frame coordinates to the frame the grasp
//! is expressed in (the camera frame unless said otherwise):
//! - `z` is the **approach** axis, pointing from the palm toward the object;
//! - `x` is the **closing** axis, the line through both finger pads;
//! - `y = z × x` runs along the finger width;
//! - the **origin** is the grasp centre: the point the jaws close around, on
//!   the approach axis, `depth_m` short of the fingertips (GraspNet's
//!   translation). The fingertips sit at `origin + depth_m · z`.
//!
//! # GraspNet-1Billion convention
//!
//! graspnetAPI stores a grasp as 17 floats `[score, width, height, depth,
//! R (3×3, row-major), t (3), object_id]` where the rotation's columns are
//! `(approach, closing, height)` and `t` is the grasp centre. So
//! `R_graspnet = [z | x | y]` of ours, and the translation is the same point.

use crate::error::{Error, Result};
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

/// What a grasp holds.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct GraspTarget {
    /// Canonical object name.
    pub object: String,
    /// The part, when the grasp is on one part.
    pub part: Option<String>,
}

/// A 6-DoF parallel-jaw grasp. See the module docs for the frame convention.
#[derive(Debug, Clone, PartialEq)]
pub struct Grasp {
    /// Grasp frame to reference frame.
    pub pose: Isometry3<f32>,
    /// Opening width between the finger pads, metres.
    pub width_m: f32,
    /// How far the fingertips reach past the grasp centre, metres.
    pub depth_m: f32,
    /// Finger width along `y` (GraspNet's height), metres.
    pub height_m: f32,
    /// Quality, higher is better (detector-specific scale, usually 0..1).
    pub score: f32,
    /// The object (and part) grasped, when known.
    pub target: Option<GraspTarget>,
}

/// Number of floats in a GraspNet grasp row.
pub const GRASPNET_ROW_LEN: usize = 17;

impl Grasp {
    /// The approach axis (`z` of the grasp frame).
    pub fn approach(&self) -> Vector3<f32> {
        self.pose.rotation * Vector3::z()
    }
    /// The closing axis (`x` of the grasp frame).
    pub fn closing_axis(&self) -> Vector3<f32> {
        self.pose.rotation * Vector3::x()
    }
    /// The grasp centre.
    pub fn center(&self) -> Point3<f32> {
        Point3::from(self.pose.translation.vector)
    }
    /// The midpoint of the two fingertips.
    pub fn fingertip_center(&self) -> Point3<f32> {
        self.center() + self.approach() * self.depth_m
    }
    /// The same grasp in another frame: `iso` maps the current reference frame to the new one.
    pub fn transformed(&self, iso: &Isometry3<f32>) -> Grasp {
        Grasp {
            pose: iso * self.pose,
            ..self.clone()
        }
    }
    /// Whether every number is finite and the sizes are non-negative.
    pub fn validate(&self) -> Result<()> {
        let finite = self.pose.translation.vector.iter().all(|c| c.is_finite())
            && self.pose.rotation.coords.iter().all(|c| c.is_finite())
            && [self.width_m, self.depth_m, self.height_m, self.score]
                .iter()
                .all(|c| c.is_finite());
        if !finite {
            return Err(Error::invalid("grasp", "non-finite pose or size"));
        }
        if self.width_m < 0.0 || self.height_m < 0.0 {
            return Err(Error::invalid("grasp", "negative width or height"));
        }
        Ok(())
    }

    /// The GraspNet rotation matrix: columns `(approach, closing, height)`.
    pub fn graspnet_rotation(&self) -> Matrix3<f32> {
        let r = self.pose.rotation.to_rotation_matrix();
        let m = r.matrix();
        Matrix3::from_columns(&[
            m.column(2).into_owned(),
            m.column(0).into_owned(),
            m.column(1).into_owned(),
        ])
    }

    /// The 17-float GraspNet row `[score, width, height, depth, R row-major, t, object_id]`.
    pub fn to_graspnet(&self, object_id: f32) -> [f32; GRASPNET_ROW_LEN] {
        let r = self.graspnet_rotation();
        let t = self.pose.translation.vector;
        let mut row = [0.0f32; GRASPNET_ROW_LEN];
        row[0] = self.score;
        row[1] = self.width_m;
        row[2] = self.height_m;
        row[3] = self.depth_m;
        for i in 0..3 {
            for j in 0..3 {
                row[4 + 3 * i + j] = r[(i, j)];
            }
        }
        row[13..16].copy_from_slice(t.as_slice());
        row[16] = object_id;
        row
    }

    /// Decodes a GraspNet row (the object id is returned beside the grasp).
    /// The rotation must be orthonormal with determinant +1 to within 1e-3;
    /// it is re-orthonormalised.
    pub fn from_graspnet(row: &[f32]) -> Result<(Grasp, f32)> {
        if row.len() != GRASPNET_ROW_LEN {
            return Err(Error::invalid(
                "graspnet row",
                format!("{} values, expected {GRASPNET_ROW_LEN}", row.len()),
            ));
        }
        if !row.iter().all(|v| v.is_finite()) {
            return Err(Error::invalid("graspnet row", "non-finite value"));
        }
        let r_gn = Matrix3::from_row_slice(&row[4..13]);
        let ortho_err = (r_gn.transpose() * r_gn - Matrix3::identity()).abs().max();
        if ortho_err > 1e-3 || (r_gn.determinant() - 1.0).abs() > 1e-3 {
            return Err(Error::invalid(
                "graspnet row",
                "rotation is not a proper rotation matrix",
            ));
        }
        let ours = Matrix3::from_columns(&[
            r_gn.column(1).into_owned(),
            r_gn.column(2).into_owned(),
            r_gn.column(0).into_owned(),
        ]);
        // Nearly orthonormal (checked above): the quaternion of the matrix,
        // renormalised, is its nearest rotation (exact for half turns too).
        // Extracted in f64: near half turns the f32 extraction loses ~1e-5.
        let rot64 = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
            ours.cast::<f64>(),
        ));
        let rot = UnitQuaternion::new_normalize(rot64.into_inner().cast::<f32>());
        let t = Translation3::new(row[13], row[14], row[15]);
        let g = Grasp {
            pose: Isometry3::from_parts(t, rot),
            width_m: row[1],
            height_m: row[2],
            depth_m: row[3],
            score: row[0],
            target: None,
        };
        g.validate()?;
        Ok((g, row[16]))
    }

    /// Builds a grasp from its axes: `approach` and `closing` need not be
    /// exactly orthogonal (`closing` is projected off `approach`).
    pub fn from_axes(
        center: Point3<f32>,
        approach: Vector3<f32>,
        closing: Vector3<f32>,
        width_m: f32,
        depth_m: f32,
        height_m: f32,
    ) -> Result<Grasp> {
        let z = approach
            .try_normalize(1e-9)
            .ok_or_else(|| Error::invalid("grasp", "zero approach axis"))?;
        let x = (closing - z * closing.dot(&z))
            .try_normalize(1e-9)
            .ok_or_else(|| Error::invalid("grasp", "closing axis parallel to approach"))?;
        let y = z.cross(&x);
        let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
            Matrix3::from_columns(&[x, y, z]),
        ));
        let g = Grasp {
            pose: Isometry3::from_parts(Translation3::from(center.coords), rot),
            width_m,
            depth_m,
            height_m,
            score: 0.0,
            target: None,
        };
        g.validate()?;
        Ok(g)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn graspnet_axes_are_permuted_correctly() {
        // Approach straight down the camera z, closing along camera x.
        let g = Grasp::from_axes(
            Point3::new(0.1, 0.2, 0.5),
            Vector3::z(),
            Vector3::x(),
            0.04,
            0.02,
            0.02,
        )
        .unwrap();
        let row = g.to_graspnet(3.0);
        let r = Matrix3::from_row_slice(&row[4..13]);
        // GraspNet column 0 is the approach, column 1 the closing axis.
        assert!((r.column(0) - Vector3::z()).norm() < 1e-6);
        assert!((r.column(1) - Vector3::x()).norm() < 1e-6);
        assert!((r.column(2) - Vector3::new(0.0, 1.0, 0.0)).norm() < 1e-6);
        assert_eq!(&row[13..16], &[0.1, 0.2, 0.5]);
        assert_eq!((row[1], row[2], row[3], row[16]), (0.04, 0.02, 0.02, 3.0));
        assert!((g.fingertip_center() - Point3::new(0.1, 0.2, 0.52)).norm() < 1e-6);
    }

    #[test]
    fn graspnet_round_trip() {
        let rot = UnitQuaternion::from_euler_angles(0.3, -1.1, 2.0);
        let g = Grasp {
            pose: Isometry3::from_parts(Translation3::new(-0.2, 0.05, 0.7), rot),
            width_m: 0.06,
            depth_m: 0.03,
            height_m: 0.02,
            score: 0.8,
            target: None,
        };
        let (back, id) = Grasp::from_graspnet(&g.to_graspnet(7.0)).unwrap();
        assert_eq!(id, 7.0);
        assert!(back.pose.rotation.angle_to(&g.pose.rotation) < 1e-5);
        assert!((back.center() - g.center()).norm() < 1e-7);
        assert_eq!(
            (back.width_m, back.depth_m, back.height_m, back.score),
            (0.06, 0.03, 0.02, 0.8)
        );
    }

    #[test]
    fn graspnet_rejects_bad_rows() {
        assert!(Grasp::from_graspnet(&[0.0; 16]).is_err());
        let mut row = [0.0f32; 17];
        assert!(Grasp::from_graspnet(&row).is_err(), "zero rotation");
        row[4] = 1.0;
        row[8] = 1.0;
        row[12] = -1.0; // det = -1
        assert!(Grasp::from_graspnet(&row).is_err());
        row[12] = 1.0;
        assert!(Grasp::from_graspnet(&row).is_ok());
        row[13] = f32::NAN;
        assert!(Grasp::from_graspnet(&row).is_err());
    }
}
