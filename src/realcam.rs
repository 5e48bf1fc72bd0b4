//! The real-camera path: recorded frames in, grasps out.
//!
//! A recorded frame rarely comes with its extrinsics. When none are
//! configured, [`level_from_table`] estimates them from the scene itself:
//! the dominant plane (the table, RANSAC) becomes the world's `z = 0` with
//! `z` up toward the camera, the origin under the camera, world `x` along
//! the camera's `x`. That is all the pipeline needs to know which way is up
//! and where the table is.

use langgrasp_core::nalgebra::{
    Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3,
};
use langgrasp_core::{Error, Result, RgbdFrame};
use langgrasp_pcl::{DepthRange, RansacParams, deproject_full, fit_plane_ransac, voxel_downsample};

/// Estimates camera-to-world from the dominant plane of the frame (see the
/// module docs). Fails when the frame has no plane of at least 20 % of its
/// points within 1 cm.
pub fn level_from_table(frame: &RgbdFrame) -> Result<Isometry3<f32>> {
    let range = DepthRange {
        near_m: 0.1,
        far_m: 3.0,
    };
    let cloud = deproject_full(&frame.depth, &frame.intrinsics, None, range)?;
    let cloud = voxel_downsample(&cloud, 0.01)?;
    let fit = fit_plane_ransac(
        &cloud,
        &RansacParams {
            distance_m: 0.01,
            ..RansacParams::default()
        },
    )?;
    if fit.inliers.len() * 5 < cloud.len() {
        return Err(Error::invalid(
            "frame",
            format!(
                "no dominant table plane ({} of {} points)",
                fit.inliers.len(),
                cloud.len()
            ),
        ));
    }
    // Orient the normal toward the camera (at the origin).
    let (mut n, mut d) = (fit.plane.normal.into_inner(), fit.plane.d);
    if d < 0.0 {
        n = -n;
        d = -d;
    }
    let x = Vector3::x();
    let x_w = (x - n * x.dot(&n))
        .try_normalize(1e-6)
        .ok_or_else(|| Error::invalid("frame", "camera x is perpendicular to the table"))?;
    let y_w = n.cross(&x_w);
    let r = Matrix3::from_rows(&[x_w.transpose(), y_w.transpose(), n.transpose()]);
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    // The camera sits d above the plane, over the world origin.
    Ok(Isometry3::from_parts(Translation3::new(0.0, 0.0, d), rot))
}

#[cfg(test)]
mod tests {
    use super::*;
    use langgrasp_core::{CameraIntrinsics, DepthImage, RgbImage};

    #[test]
    fn a_tilted_table_becomes_level() {
        // A table 0.7 m below a camera tilted 30° about its x axis.
        let k = CameraIntrinsics::new(80, 60, 70.0, 70.0, 39.5, 29.5).unwrap();
        let tilt = 30f32.to_radians();
        let n_cam = Vector3::new(0.0, -tilt.cos(), -tilt.sin()); // toward the camera
        let mut depth = vec![0f32; 80 * 60];
        for v in 0..60 {
            for u in 0..80 {
                let ray = Vector3::new((u as f32 - 39.5) / 70.0, (v as f32 - 29.5) / 70.0, 1.0);
                // plane: n·p + 0.7 = 0 → z = -0.7 / (n·ray)
                let t = -0.7 / n_cam.dot(&ray);
                depth[v * 80 + u] = if t > 0.0 { t } else { 0.0 };
            }
        }
        let d = DepthImage::from_metres(80, 60, &depth, 0.001).unwrap();
        let frame = RgbdFrame::new(RgbImage::new(80, 60), d, k, Isometry3::identity()).unwrap();
        let t = level_from_table(&frame).unwrap();
        assert!(
            (t.translation.vector.z - 0.7).abs() < 0.01,
            "{}",
            t.translation.vector
        );
        // a table point maps to z = 0
        let p = k.deproject(40.0, 50.0, frame.depth.depth_m(40, 50).unwrap());
        assert!((t * p).z.abs() < 0.01);
        // the camera looks down-ish: its optical axis has a negative world z
        assert!((t.rotation * Vector3::z()).z < -0.4);
    }
}
