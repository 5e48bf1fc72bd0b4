//! Non-maximum suppression of near-duplicate grasps.

use langgrasp_core::Grasp;
use nalgebra::{UnitQuaternion, Vector3};

/// The angle (radians) between two parallel-jaw grasp orientations.
///
/// A parallel-jaw grasp turned by 180° about its approach axis is the same
/// grasp (the fingers swap), so the distance is
/// `min(∠(R₁, R₂), ∠(R₁, R₂ · Rot_z(π)))`.
pub fn grasp_angle(a: &Grasp, b: &Grasp) -> f32 {
    let flip = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f32::consts::PI);
    let d1 = a.pose.rotation.angle_to(&b.pose.rotation);
    let d2 = a.pose.rotation.angle_to(&(b.pose.rotation * flip));
    d1.min(d2)
}

/// Whether `a` and `b` are near-duplicates: centres closer than
/// `distance_m` **and** orientations closer than `angle_rad`
/// (see [`grasp_angle`]).
pub fn is_duplicate(a: &Grasp, b: &Grasp, distance_m: f32, angle_rad: f32) -> bool {
    (a.center() - b.center()).norm() < distance_m && grasp_angle(a, b) < angle_rad
}

/// Greedy non-maximum suppression: walks `grasps` in the given order (best
/// first) and keeps a grasp unless it is a duplicate ([`is_duplicate`]) of
/// one already kept; at most `max` are kept. The result keeps the input
/// order, so no two grasps returned are duplicates.
pub fn nms(grasps: &[Grasp], distance_m: f32, angle_rad: f32, max: usize) -> Vec<Grasp> {
    let mut kept: Vec<Grasp> = Vec::new();
    for g in grasps {
        if kept.len() >= max {
            break;
        }
        if !kept
            .iter()
            .any(|k| is_duplicate(k, g, distance_m, angle_rad))
        {
            kept.push(g.clone());
        }
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    #[test]
    fn flipped_grasp_is_the_same_grasp() {
        let a = Grasp::from_axes(
            Point3::origin(),
            Vector3::z(),
            Vector3::x(),
            0.04,
            0.02,
            0.02,
        )
        .unwrap();
        let b = Grasp::from_axes(
            Point3::origin(),
            Vector3::z(),
            -Vector3::x(),
            0.04,
            0.02,
            0.02,
        )
        .unwrap();
        let c = Grasp::from_axes(
            Point3::origin(),
            Vector3::z(),
            Vector3::y(),
            0.04,
            0.02,
            0.02,
        )
        .unwrap();
        assert!(grasp_angle(&a, &b) < 1e-3);
        assert!((grasp_angle(&a, &c) - std::f32::consts::FRAC_PI_2).abs() < 1e-3);
        let kept = nms(&[a.clone(), b, c.clone()], 0.01, 0.3, 10);
        assert_eq!(kept, vec![a, c]);
    }
}
