//! Hand-eye calibration on synthetic stations: exact recovery without
//! noise, ≤ 1 mm / 0.1° at realistic noise, eye-to-hand, the JSON format,
//! and the degenerate inputs that must be typed errors.

use langgrasp_core::calibration::{
    CalibrationError, CalibrationInput, HandEyeOptions, HandEyeSetup, PoseJson, PosePair,
    calibrate_eye_to_hand_json, calibrate_json, solve_ax_xb, solve_eye_in_hand, solve_eye_to_hand,
};
use langgrasp_core::nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// The true camera → gripper transform: a camera 8 cm ahead of the flange,
/// 5 cm off-axis, tilted by a few degrees.
fn true_x() -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(0.032, -0.051, 0.083),
        UnitQuaternion::from_euler_angles(0.05, -0.12, 1.62),
    )
}

/// The target (a board on the table) in the base frame.
fn target_in_base() -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(0.55, 0.05, 0.01),
        UnitQuaternion::from_euler_angles(0.0, 0.0, 0.3),
    )
}

fn gauss(rng: &mut ChaCha8Rng) -> f64 {
    // Box–Muller.
    let u1: f64 = rng.random_range(1e-12..1.0);
    let u2: f64 = rng.random::<f64>();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

fn gauss3(rng: &mut ChaCha8Rng, sigma: f64) -> Vector3<f64> {
    Vector3::new(gauss(rng), gauss(rng), gauss(rng)) * sigma
}

/// Perturbs a pose by Gaussian translation (m) and rotation (deg, per axis) noise.
fn perturb(rng: &mut ChaCha8Rng, iso: &Isometry3<f64>, t_m: f64, r_deg: f64) -> Isometry3<f64> {
    let dr = UnitQuaternion::from_scaled_axis(gauss3(rng, r_deg.to_radians()));
    let dt = gauss3(rng, t_m);
    Isometry3::from_parts(
        Translation3::from(iso.translation.vector + dt),
        dr * iso.rotation,
    )
}

/// A camera pose (camera → base) that looks at the target from `dist_m`,
/// tilted up to `tilt_deg` off the vertical, rolled about its optical axis.
fn camera_pose(rng: &mut ChaCha8Rng, tilt_deg: f64) -> Isometry3<f64> {
    let target = Point3::from(target_in_base().translation.vector);
    let tilt = rng.random_range(0.0..tilt_deg).to_radians();
    let azim = rng.random_range(0.0..std::f64::consts::TAU);
    let dist = rng.random_range(0.35..0.6);
    let dir = Vector3::new(tilt.sin() * azim.cos(), tilt.sin() * azim.sin(), tilt.cos());
    let eye = target + dir * dist;
    // Camera z (optical axis) points at the target.
    let z = (target - eye).normalize();
    let up = if z.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let x = up.cross(&z).normalize();
    let y = z.cross(&x);
    let look = UnitQuaternion::from_rotation_matrix(
        &langgrasp_core::nalgebra::Rotation3::from_matrix_unchecked(
            langgrasp_core::nalgebra::Matrix3::from_columns(&[x, y, z]),
        ),
    );
    let roll = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rng.random_range(-0.8..0.8));
    Isometry3::from_parts(Translation3::from(eye.coords), look * roll)
}

/// `n` eye-in-hand stations with noise: the gripper pose gets `g_*` noise
/// (robot repeatability), the target observation gets `c_*` noise.
fn eye_in_hand_stations(
    seed: u64,
    n: usize,
    g_t_m: f64,
    g_r_deg: f64,
    c_t_m: f64,
    c_r_deg: f64,
) -> Vec<PosePair> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let x = true_x();
    let w = target_in_base();
    (0..n)
        .map(|_| {
            let cam = camera_pose(&mut rng, 35.0);
            let g = cam * x.inverse();
            let c = cam.inverse() * w;
            PosePair {
                gripper_pose: perturb(&mut rng, &g, g_t_m, g_r_deg),
                target_pose: perturb(&mut rng, &c, c_t_m, c_r_deg),
            }
        })
        .collect()
}

fn errors(got: &Isometry3<f64>, want: &Isometry3<f64>) -> (f64, f64) {
    let t = (got.translation.vector - want.translation.vector).norm();
    let r = got.rotation.angle_to(&want.rotation).to_degrees();
    (t, r)
}

#[test]
fn exact_recovery_without_noise() {
    let pairs = eye_in_hand_stations(7, 6, 0.0, 0.0, 0.0, 0.0);
    let r = solve_eye_in_hand(&pairs, &HandEyeOptions::default()).unwrap();
    let (t_err, r_err) = errors(&r.camera_to_gripper, &true_x());
    assert!(t_err < 1e-9, "translation error {t_err}");
    assert!(r_err < 1e-7, "rotation error {r_err}°");
    assert!(r.rotation_residual_deg < 1e-7 && r.translation_residual_m < 1e-9);
    assert_eq!((r.pairs_used, r.motions_used), (6, 15));
    // The inverse (gripper → camera) is a different transform: make sure
    // the test would notice a flipped convention.
    let (t_inv, _) = errors(&r.camera_to_gripper.inverse(), &true_x());
    assert!(t_inv > 0.01);
}

#[test]
fn realistic_noise_within_a_millimetre_and_a_tenth_of_a_degree() {
    // Robot: 0.1 mm / 0.02° per axis (repeatability of a cobot). Target
    // pose from a ChArUco board at 0.35–0.6 m: 0.3 mm / 0.05° per axis.
    // 30 stations, up to 35° of tilt and ±46° of roll. Every seed must pass.
    for seed in 1..=10 {
        let pairs = eye_in_hand_stations(seed, 30, 1e-4, 0.02, 3e-4, 0.05);
        let r = solve_eye_in_hand(&pairs, &HandEyeOptions::default()).unwrap();
        let (t_err, r_err) = errors(&r.camera_to_gripper, &true_x());
        assert!(t_err < 1e-3, "seed {seed}: translation error {t_err} m");
        assert!(r_err < 0.1, "seed {seed}: rotation error {r_err}°");
        // The residuals reflect the noise (not zero, not huge).
        assert!(
            r.rotation_residual_deg > 0.01 && r.rotation_residual_deg < 0.5,
            "seed {seed}: rotation residual {}",
            r.rotation_residual_deg
        );
        assert!(
            r.translation_residual_m > 1e-4 && r.translation_residual_m < 3e-3,
            "seed {seed}: translation residual {}",
            r.translation_residual_m
        );
    }
}

#[test]
fn noisier_targets_are_within_a_millimetre_and_a_tenth_of_a_degree_on_average() {
    // A plain chessboard: 0.5 mm / 0.1° per axis, 25 stations. Single runs
    // can miss (about 1.6 mm / 0.15° at worst over 40 seeds); the mean does not.
    let seeds = 1..=16u64;
    let (mut t_sum, mut r_sum) = (0.0, 0.0);
    for seed in seeds.clone() {
        let pairs = eye_in_hand_stations(seed, 25, 1e-4, 0.02, 5e-4, 0.1);
        let r = solve_eye_in_hand(&pairs, &HandEyeOptions::default()).unwrap();
        let (t, rr) = errors(&r.camera_to_gripper, &true_x());
        assert!(t < 3e-3 && rr < 0.3, "seed {seed}: {t} m, {rr}°");
        t_sum += t;
        r_sum += rr;
    }
    let n = seeds.count() as f64;
    assert!(t_sum / n < 1e-3, "mean translation error {} m", t_sum / n);
    assert!(r_sum / n < 0.1, "mean rotation error {}°", r_sum / n);
}

#[test]
fn heavy_noise_degrades_gracefully_and_shows_in_the_residuals() {
    let clean = solve_eye_in_hand(
        &eye_in_hand_stations(3, 25, 1e-4, 0.02, 5e-4, 0.1),
        &HandEyeOptions::default(),
    )
    .unwrap();
    let noisy = solve_eye_in_hand(
        &eye_in_hand_stations(3, 25, 1e-3, 0.2, 5e-3, 1.0),
        &HandEyeOptions::default(),
    )
    .unwrap();
    assert!(noisy.rotation_residual_deg > 5.0 * clean.rotation_residual_deg);
    assert!(noisy.translation_residual_m > 5.0 * clean.translation_residual_m);
    let (t_err, r_err) = errors(&noisy.camera_to_gripper, &true_x());
    assert!(t_err < 0.02 && r_err < 2.0, "{t_err} m, {r_err}°");
}

#[test]
fn eye_to_hand_recovers_camera_to_base() {
    // A fixed camera looks at a board held by the gripper.
    let mut rng = ChaCha8Rng::seed_from_u64(11);
    let cam_in_base = Isometry3::from_parts(
        Translation3::new(0.9, 0.1, 0.7),
        UnitQuaternion::from_euler_angles(2.4, 0.1, -1.4),
    );
    let board_in_gripper = Isometry3::from_parts(
        Translation3::new(0.0, 0.01, 0.12),
        UnitQuaternion::from_euler_angles(0.0, 0.2, 0.0),
    );
    let pairs: Vec<PosePair> = (0..25)
        .map(|_| {
            let g = Isometry3::from_parts(
                Translation3::new(
                    rng.random_range(0.3..0.6),
                    rng.random_range(-0.2..0.2),
                    rng.random_range(0.2..0.5),
                ),
                UnitQuaternion::from_scaled_axis(gauss3(&mut rng, 0.4)),
            );
            let c = cam_in_base.inverse() * g * board_in_gripper;
            PosePair {
                gripper_pose: perturb(&mut rng, &g, 1e-4, 0.02),
                target_pose: perturb(&mut rng, &c, 5e-4, 0.1),
            }
        })
        .collect();
    let r = solve_eye_to_hand(&pairs, &HandEyeOptions::default()).unwrap();
    let (t_err, r_err) = errors(&r.camera_to_base, &cam_in_base);
    assert!(t_err < 1e-3 && r_err < 0.1, "{t_err} m, {r_err}°");
    // The same data read as eye-in-hand is inconsistent: big residuals.
    let wrong = solve_eye_in_hand(&pairs, &HandEyeOptions::default()).unwrap();
    assert!(wrong.translation_residual_m > 20.0 * r.translation_residual_m);
}

#[test]
fn json_round_trip_and_the_three_pose_forms() {
    let pairs = eye_in_hand_stations(5, 12, 1e-4, 0.02, 5e-4, 0.1);
    let input = CalibrationInput {
        setup: HandEyeSetup::EyeInHand,
        pairs: pairs.clone(),
    };
    let text = input.to_json();
    let direct = solve_eye_in_hand(&pairs, &HandEyeOptions::default()).unwrap();
    let via_json = calibrate_json(&text).unwrap();
    let (t, r) = errors(&via_json.camera_to_gripper, &direct.camera_to_gripper);
    assert!(t < 1e-9 && r < 1e-7);
    assert_eq!(via_json.pairs_used, 12);

    // The same stations with target poses as OpenCV rvec/tvec and gripper
    // poses as 4 × 4 matrices.
    let mut value: serde_json::Value = serde_json::from_str(&text).unwrap();
    for (i, p) in value["pairs"]
        .as_array_mut()
        .unwrap()
        .iter_mut()
        .enumerate()
    {
        let c = pairs[i].target_pose;
        let rv = c.rotation.scaled_axis();
        p["target_pose"] = serde_json::json!({
            "rvec": [rv.x, rv.y, rv.z],
            "tvec_m": [c.translation.x, c.translation.y, c.translation.z],
        });
        let m = pairs[i].gripper_pose.to_homogeneous();
        let rows: Vec<Vec<f64>> = (0..4)
            .map(|r| (0..4).map(|c| m[(r, c)]).collect())
            .collect();
        p["gripper_pose"] = serde_json::json!({ "matrix": rows });
    }
    let other = calibrate_json(&value.to_string()).unwrap();
    let (t, r) = errors(&other.camera_to_gripper, &direct.camera_to_gripper);
    assert!(t < 1e-9 && r < 1e-6, "{t} {r}");

    // PoseJson is what a caller writes into a config.
    let pj = PoseJson::from(&direct.camera_to_gripper);
    let back = pj.to_isometry().unwrap();
    assert!(errors(&back, &direct.camera_to_gripper).0 < 1e-12);
}

#[test]
fn json_errors_are_typed() {
    let good = CalibrationInput {
        setup: HandEyeSetup::EyeInHand,
        pairs: eye_in_hand_stations(5, 4, 0.0, 0.0, 0.0, 0.0),
    }
    .to_json();
    // Unknown field.
    let bad = good.replacen("\"pairs\"", "\"pairz\"", 1);
    assert!(matches!(
        calibrate_json(&bad),
        Err(CalibrationError::Json { .. })
    ));
    // Not JSON.
    assert!(matches!(
        calibrate_json("{\"pairs\": [1, 2"),
        Err(CalibrationError::Json { .. })
    ));
    // A quaternion that is not unit.
    let q = r#"{"pairs": [{"gripper_pose": {"position_m": [0,0,0], "quaternion_xyzw": [0,0,0,2]},
                           "target_pose": {"rvec": [0,0,0], "tvec_m": [0,0,1]}}]}"#;
    assert!(matches!(
        calibrate_json(q),
        Err(CalibrationError::InvalidPose {
            pair: 0,
            field: "gripper_pose",
            ..
        })
    ));
    // Two forms in one pose.
    let two = r#"{"pairs": [{"gripper_pose": {"position_m": [0,0,0], "quaternion_xyzw": [0,0,0,1], "rvec": [0,0,0]},
                             "target_pose": {"rvec": [0,0,0], "tvec_m": [0,0,1]}}]}"#;
    assert!(matches!(
        calibrate_json(two),
        Err(CalibrationError::InvalidPose { .. })
    ));
    // A matrix that is not a rotation.
    let m = r#"{"pairs": [{"gripper_pose": {"matrix": [[2,0,0,0],[0,1,0,0],[0,0,1,0]]},
                           "target_pose": {"rvec": [0,0,0], "tvec_m": [0,0,1]}}]}"#;
    assert!(matches!(
        calibrate_json(m),
        Err(CalibrationError::InvalidPose { .. })
    ));
    // The wrong mounting for the function.
    assert!(matches!(
        calibrate_eye_to_hand_json(&good),
        Err(CalibrationError::WrongSetup { .. })
    ));
    // Into the core error, and back.
    let e: langgrasp_core::Error = calibrate_json("[]").unwrap_err().into();
    assert!(matches!(
        e.downcast_backend::<CalibrationError>(),
        Some(CalibrationError::Json { .. })
    ));
}

#[test]
fn fewer_than_three_pairs() {
    let pairs = eye_in_hand_stations(2, 2, 0.0, 0.0, 0.0, 0.0);
    for n in 0..=2 {
        assert!(matches!(
            solve_eye_in_hand(&pairs[..n], &HandEyeOptions::default()),
            Err(CalibrationError::TooFewPairs { got, need: 3 }) if got == n
        ));
    }
    assert!(matches!(
        solve_ax_xb(&[], &[Isometry3::identity()], &HandEyeOptions::default()),
        Err(CalibrationError::LengthMismatch { a: 0, b: 1 })
    ));
}

#[test]
fn pure_translations_are_refused() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let x = true_x();
    let w = target_in_base();
    let rot = UnitQuaternion::from_euler_angles(3.1, 0.0, 0.0);
    let pairs: Vec<PosePair> = (0..10)
        .map(|_| {
            let g = Isometry3::from_parts(
                Translation3::from(Vector3::new(0.5, 0.0, 0.45) + gauss3(&mut rng, 0.05)),
                rot,
            );
            let c = (g * x).inverse() * w;
            PosePair {
                gripper_pose: perturb(&mut rng, &g, 1e-4, 0.02),
                target_pose: perturb(&mut rng, &c, 5e-4, 0.1),
            }
        })
        .collect();
    match solve_eye_in_hand(&pairs, &HandEyeOptions::default()) {
        Err(CalibrationError::NoRotation {
            max_rotation_deg, ..
        }) => assert!(max_rotation_deg < 0.5),
        other => panic!("expected NoRotation, got {other:?}"),
    }
}

#[test]
fn parallel_rotation_axes_are_refused() {
    // The gripper only ever turns about its own z axis (a SCARA-like
    // sweep): the motions' axes are all parallel.
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let x = true_x();
    let w = target_in_base();
    let base_rot = UnitQuaternion::from_euler_angles(3.1, 0.1, 0.0);
    let pairs: Vec<PosePair> = (0..12)
        .map(|_| {
            let spin =
                UnitQuaternion::from_axis_angle(&Vector3::z_axis(), rng.random_range(-1.0..1.0));
            let g = Isometry3::from_parts(
                Translation3::from(Vector3::new(0.5, 0.0, 0.45) + gauss3(&mut rng, 0.05)),
                base_rot * spin,
            );
            let c = (g * x).inverse() * w;
            PosePair {
                gripper_pose: perturb(&mut rng, &g, 1e-4, 0.02),
                target_pose: perturb(&mut rng, &c, 5e-4, 0.1),
            }
        })
        .collect();
    match solve_eye_in_hand(&pairs, &HandEyeOptions::default()) {
        Err(CalibrationError::ParallelAxes { spread_deg, .. }) => assert!(spread_deg < 1.0),
        other => panic!("expected ParallelAxes, got {other:?}"),
    }
}

#[test]
fn nan_poses_are_refused() {
    let mut pairs = eye_in_hand_stations(8, 6, 0.0, 0.0, 0.0, 0.0);
    pairs[3].target_pose.translation.y = f64::NAN;
    assert!(matches!(
        solve_eye_in_hand(&pairs, &HandEyeOptions::default()),
        Err(CalibrationError::NonFinite {
            pair: 3,
            field: "target_pose"
        })
    ));
    let mut pairs = eye_in_hand_stations(8, 6, 0.0, 0.0, 0.0, 0.0);
    pairs[0].gripper_pose.translation.x = f64::INFINITY;
    assert!(matches!(
        solve_eye_to_hand(&pairs, &HandEyeOptions::default()),
        Err(CalibrationError::NonFinite {
            pair: 0,
            field: "gripper_pose"
        })
    ));
}
