//! Property tests of the non-maximum suppression.

use langgrasp_core::Grasp;
use langgrasp_grasp::{grasp_angle, is_duplicate, nms};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use proptest::prelude::*;

fn grasp_strategy() -> impl Strategy<Value = Grasp> {
    (
        prop::array::uniform3(-0.05f32..0.05),
        prop::array::uniform3(-1.0f32..1.0),
        0.0f32..std::f32::consts::PI,
        0.0f32..1.0,
    )
        .prop_filter_map("axis", |(t, ax, ang, score)| {
            let axis = Vector3::from(ax).try_normalize(1e-3)?;
            Some(Grasp {
                pose: Isometry3::from_parts(
                    Translation3::new(t[0], t[1], t[2]),
                    UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_unchecked(axis), ang),
                ),
                width_m: 0.04,
                depth_m: 0.02,
                height_m: 0.02,
                score,
                target: None,
            })
        })
}

/// The angle between two parallel-jaw grasps computed from the rotation
/// matrices (independent of `grasp_angle`): `acos((tr(R₁ᵀ R₂) − 1) / 2)`,
/// the smaller of the two for `R₂` and `R₂` turned half a turn about its
/// approach axis (`z`).
fn matrix_angle(a: &Grasp, b: &Grasp) -> f32 {
    let ra = a
        .pose
        .rotation
        .to_rotation_matrix()
        .into_inner()
        .cast::<f64>();
    let rb = b
        .pose
        .rotation
        .to_rotation_matrix()
        .into_inner()
        .cast::<f64>();
    let flip = nalgebra::Matrix3::from_diagonal(&nalgebra::Vector3::new(-1.0, -1.0, 1.0));
    let angle = |m: nalgebra::Matrix3<f64>| ((m.trace() - 1.0) / 2.0).clamp(-1.0, 1.0).acos();
    angle(ra.transpose() * rb).min(angle(ra.transpose() * rb * flip)) as f32
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(1000))]

    /// No two grasps kept are closer than both thresholds (centre distance
    /// and orientation angle, the angle recomputed from the matrices here);
    /// the input order is kept, the best grasp is always kept, at most
    /// `max` come out, and below the cap everything dropped duplicates a
    /// kept grasp.
    #[test]
    fn no_two_outputs_are_duplicates(
        grasps in prop::collection::vec(grasp_strategy(), 0..60),
        dist in 0.0f32..0.08,
        angle in 0.0f32..2.0,
        max in 1usize..80,
    ) {
        let kept = nms(&grasps, dist, angle, max);
        prop_assert!(kept.len() <= max);
        for i in 0..kept.len() {
            for j in i + 1..kept.len() {
                let d = (kept[i].center() - kept[j].center()).norm();
                let a = grasp_angle(&kept[i], &kept[j]);
                prop_assert!(d >= dist || a >= angle, "kept {i},{j}: {d} m, {a} rad");
                // The same with the independent angle (to float noise).
                let m = matrix_angle(&kept[i], &kept[j]);
                prop_assert!((m - a).abs() < 2e-3, "grasp_angle {a} vs matrix angle {m}");
                prop_assert!(d >= dist || m >= angle - 2e-3, "kept {i},{j}: {d} m, {m} rad");
            }
        }
        if let Some(first) = grasps.first() {
            prop_assert_eq!(&kept[0], first, "the best grasp was dropped");
        }
        // order is kept and everything dropped before the cap is a duplicate of a kept one
        let mut it = grasps.iter();
        let mut last_input = 0;
        for k in &kept {
            let pos = it.position(|g| g == k).map(|p| p + last_input);
            prop_assert!(pos.is_some());
            last_input = pos.unwrap_or(0) + 1;
        }
        if kept.len() < max {
            for g in &grasps {
                prop_assert!(kept.iter().any(|k| k == g || is_duplicate(k, g, dist, angle)));
            }
        }
    }

    #[test]
    fn angle_is_a_symmetric_flip_invariant_distance(a in grasp_strategy(), b in grasp_strategy()) {
        let ab = grasp_angle(&a, &b);
        prop_assert!((ab - grasp_angle(&b, &a)).abs() < 1e-3);
        prop_assert!((0.0..=std::f32::consts::FRAC_PI_2 * 2.0 + 1e-3).contains(&ab));
        let flip = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f32::consts::PI);
        let bf = Grasp { pose: Isometry3::from_parts(b.pose.translation, b.pose.rotation * flip), ..b.clone() };
        prop_assert!((grasp_angle(&a, &bf) - ab).abs() < 2e-3);
    }
}
