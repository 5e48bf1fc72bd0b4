//! Hand-eye calibration: the camera-to-gripper transform from recorded pose
//! pairs, by solving `AX = XB` (Park & Martin, "Robot sensor calibration:
//! solving AX = XB on the Euclidean group", IEEE T-RA 10(5), 1994).
//!
//! The paper's code hard-codes this transform; every real setup needs its
//! own. Record `n ≥ 3` (in practice 15–30) arm stations while the camera sees
//! a calibration target (chessboard, ChArUco, AprilTag): at each station the
//! gripper pose from the robot controller and the target pose from the
//! camera (`cv2.solvePnP`, `cv2.aruco.estimatePoseCharucoBoard`, ...).
//!
//! # Conventions
//!
//! As everywhere in langgrasp, `a_to_b` maps `a`-frame coordinates to
//! `b`-frame coordinates (it is the pose of frame `a` expressed in `b`).
//! - `gripper_pose` `G_i` = gripper → base (what forward kinematics reports);
//! - `target_pose` `C_i` = target → camera (what `solvePnP` returns as
//!   `rvec`/`tvec`);
//! - the result `X` = camera → gripper, so a point seen by the camera is at
//!   `G · X · p_camera` in the base frame.
//!
//! # The equations
//!
//! **Eye-in-hand** (camera on the gripper, target fixed on the table): the
//! target's base pose `G_i X C_i` is the same at every station, so for every
//! two stations `i < j`
//!
//! ```text
//! A_ij X = X B_ij,   A_ij = G_j⁻¹ G_i,   B_ij = C_j C_i⁻¹.
//! ```
//!
//! **Eye-to-hand** (camera fixed, target held by the gripper): the target's
//! gripper pose `G_i⁻¹ Y C_i` is constant, which gives the same equation for
//! `Y` = camera → base with `A_ij = G_j G_i⁻¹` (the gripper poses inverted).
//!
//! Every pair of stations `i < j` is used as one motion (`n(n−1)/2` motions).
//!
//! **Rotation** (Park–Martin). Splitting `AX = XB` gives `R_A R_X = R_X R_B`,
//! so the log maps (rotation vectors) satisfy `α_k = R_X β_k` with
//! `α_k = log R_A,k`, `β_k = log R_B,k`. The least-squares rotation
//! `argmin Σ‖α_k − R β_k‖²` is the closed form
//!
//! ```text
//! M = Σ_k β_k α_kᵀ = U S Vᵀ (SVD),   R_X = V diag(1, 1, det(V Uᵀ)) Uᵀ,
//! ```
//!
//! which equals Park–Martin's `(MᵀM)^(-1/2) Mᵀ` whenever that is a rotation
//! and is always a proper rotation. The singular values of `M` are the
//! spread of the rotation axes: when all axes are parallel the second one is
//! zero and `R_X` is not determined (a rotation about the common axis is
//! free), so the solver refuses when `atan(√(s₁/s₀))` (the *axis spread*) is
//! below [`HandEyeOptions::min_axis_spread_deg`].
//!
//! **Translation**: the translation part `R_A t_X + t_A = R_X t_B + t_X`,
//! stacked over all motions, is the `3m × 3` linear least-squares problem
//!
//! ```text
//! (R_A,k − I) t_X = R_X t_B,k − t_A,k,   k = 1..m,
//! ```
//!
//! solved with faer's QR. It is well-posed exactly when the rotation axes
//! are not all parallel (each `R_A − I` has the rotation axis as null
//! space).
//!
//! **Residuals**: over all motions, the RMS angle between `R_A R_X` and
//! `R_X R_B` (degrees) and the RMS of `‖R_A t_X + t_A − R_X t_B − t_X‖`
//! (metres). With good data they are of the order of the pose noise.
//!
//! # JSON input (`langgrasp calibrate`)
//!
//! ```json
//! {
//!   "setup": "eye-in-hand",
//!   "pairs": [
//!     { "gripper_pose": { "position_m": [0.41, -0.02, 0.38],
//!                         "quaternion_xyzw": [0.99, 0.0, 0.12, 0.02] },
//!       "target_pose":  { "rvec": [0.1, -0.2, 3.0], "tvec_m": [0.02, 0.01, 0.45] } }
//!   ]
//! }
//! ```
//!
//! `setup` is `"eye-in-hand"` (the default) or `"eye-to-hand"`. Each pose is
//! one of three forms (exactly one):
//! - `{"position_m": [x, y, z], "quaternion_xyzw": [x, y, z, w]}` (ROS order;
//!   normalised, its norm must be within 1 % of 1);
//! - `{"rvec": [rx, ry, rz], "tvec_m": [x, y, z]}` (OpenCV: `rvec` is the
//!   Rodrigues rotation vector, radians);
//! - `{"matrix": [[r00, r01, r02, tx], [r10, ...], [r20, ...], [0, 0, 0, 1]]}`
//!   (row-major homogeneous, the last row optional; the 3 × 3 block must be
//!   a rotation to within 1e-3).
//!
//! Translations are in metres. Unknown fields are errors (a misspelt key
//! must not be silently ignored). JSON has no NaN: non-finite numbers can
//! only reach the solver through the Rust API, where they are refused with
//! [`CalibrationError::NonFinite`].

use crate::error::Error;
use faer::Mat;
use faer::prelude::SolveLstsq;
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Errors of hand-eye calibration.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CalibrationError {
    /// Fewer pose pairs than the problem needs (three stations: two
    /// independent motions).
    #[error("{got} pose pairs, at least {need} are needed")]
    TooFewPairs {
        /// Pairs given.
        got: usize,
        /// Pairs needed.
        need: usize,
    },
    /// A pose with NaN or infinite numbers.
    #[error("pair {pair}: {field} is not finite")]
    NonFinite {
        /// Index of the pair (0-based).
        pair: usize,
        /// `gripper_pose` or `target_pose`.
        field: &'static str,
    },
    /// A pose that is not a rigid transform (bad quaternion or matrix, two
    /// forms at once, ...).
    #[error("pair {pair}: {field}: {reason}")]
    InvalidPose {
        /// Index of the pair (0-based).
        pair: usize,
        /// `gripper_pose` or `target_pose`.
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// The gripper barely rotated between stations (pure translations): the
    /// rotation of `X` is not observable.
    #[error(
        "the gripper motions rotate by at most {max_rotation_deg:.3}° (need {min_deg}°): \
         pure translations do not determine the hand-eye rotation"
    )]
    NoRotation {
        /// The largest rotation among all motions.
        max_rotation_deg: f64,
        /// The required minimum ([`HandEyeOptions::min_rotation_deg`]).
        min_deg: f64,
    },
    /// All rotation axes are (nearly) parallel: a rotation about the common
    /// axis (and a translation along it) is not observable.
    #[error(
        "the rotation axes of the motions are (nearly) parallel (spread {spread_deg:.3}°, \
         need {min_deg}°): rotate the gripper about at least two different axes"
    )]
    ParallelAxes {
        /// The axis spread `atan(√(s₁/s₀))`, degrees.
        spread_deg: f64,
        /// The required minimum ([`HandEyeOptions::min_axis_spread_deg`]).
        min_deg: f64,
    },
    /// `A` and `B` lists of different lengths given to [`solve_ax_xb`].
    #[error("{a} A-motions but {b} B-motions")]
    LengthMismatch {
        /// Number of `A`s.
        a: usize,
        /// Number of `B`s.
        b: usize,
    },
    /// The input file is not valid pairs JSON.
    #[error("pairs JSON: {reason}")]
    Json {
        /// The parser's message with the path of the offending field.
        reason: String,
    },
    /// The input file is for the other mounting.
    #[error("the pairs file is for {got}, this solver is for {expected}")]
    WrongSetup {
        /// The setup this function solves.
        expected: HandEyeSetup,
        /// The setup named in the file.
        got: HandEyeSetup,
    },
    /// The input file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The OS error.
        #[source]
        source: std::io::Error,
    },
    /// The linear algebra failed (an SVD that did not converge).
    #[error("numerical failure: {reason}")]
    Numerical {
        /// What failed.
        reason: String,
    },
}

impl From<CalibrationError> for Error {
    /// Wraps as [`Error::Backend`] with component `calibration`; get it back
    /// with [`Error::downcast_backend`].
    fn from(e: CalibrationError) -> Self {
        Error::backend("calibration", e)
    }
}

/// Where the camera is mounted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum HandEyeSetup {
    /// The camera rides on the gripper; the target is fixed. Solves
    /// camera → gripper.
    #[default]
    EyeInHand,
    /// The camera is fixed; the gripper holds the target. Solves
    /// camera → base.
    EyeToHand,
}

impl std::fmt::Display for HandEyeSetup {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            HandEyeSetup::EyeInHand => "eye-in-hand",
            HandEyeSetup::EyeToHand => "eye-to-hand",
        })
    }
}

/// One calibration station.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PosePair {
    /// Gripper → base (the controller's forward kinematics), metres.
    pub gripper_pose: Isometry3<f64>,
    /// Target → camera (the camera's observation of the target), metres.
    pub target_pose: Isometry3<f64>,
}

/// Thresholds that decide when the data is too degenerate to solve.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct HandEyeOptions {
    /// The largest gripper rotation between two stations must be at least
    /// this (degrees). Default 2°; real calibrations rotate 15–45°.
    pub min_rotation_deg: f64,
    /// The rotation axes must spread by at least this (degrees; see the
    /// module docs). Default 2°.
    pub min_axis_spread_deg: f64,
}

impl Default for HandEyeOptions {
    fn default() -> Self {
        HandEyeOptions {
            min_rotation_deg: 2.0,
            min_axis_spread_deg: 2.0,
        }
    }
}

/// The solution of `AX = XB` and how well it fits.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxXbSolution {
    /// The solved `X`.
    pub x: Isometry3<f64>,
    /// RMS angle between `R_A R_X` and `R_X R_B`, degrees.
    pub rotation_residual_deg: f64,
    /// RMS of `‖R_A t_X + t_A − R_X t_B − t_X‖`, metres.
    pub translation_residual_m: f64,
    /// The axis spread `atan(√(s₁/s₀))` of the motions, degrees.
    pub axis_spread_deg: f64,
    /// Number of motions used.
    pub motions_used: usize,
}

/// Eye-in-hand calibration result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HandEyeResult {
    /// Camera → gripper: maps camera coordinates into the gripper frame.
    pub camera_to_gripper: Isometry3<f64>,
    /// RMS rotation residual over all motions, degrees.
    pub rotation_residual_deg: f64,
    /// RMS translation residual over all motions, metres.
    pub translation_residual_m: f64,
    /// Number of pose pairs (stations) used.
    pub pairs_used: usize,
    /// Number of motions (pairs of stations) used.
    pub motions_used: usize,
    /// The axis spread of the motions, degrees (larger is better conditioned).
    pub axis_spread_deg: f64,
}

/// Eye-to-hand calibration result.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EyeToHandResult {
    /// Camera → base: maps camera coordinates into the robot base frame.
    pub camera_to_base: Isometry3<f64>,
    /// RMS rotation residual over all motions, degrees.
    pub rotation_residual_deg: f64,
    /// RMS translation residual over all motions, metres.
    pub translation_residual_m: f64,
    /// Number of pose pairs (stations) used.
    pub pairs_used: usize,
    /// Number of motions (pairs of stations) used.
    pub motions_used: usize,
    /// The axis spread of the motions, degrees.
    pub axis_spread_deg: f64,
}

fn iso_finite(iso: &Isometry3<f64>) -> bool {
    iso.translation.vector.iter().all(|v| v.is_finite())
        && iso.rotation.coords.iter().all(|v| v.is_finite())
}

/// Solves `A_k X = X B_k` for `X` (Park–Martin rotation, then stacked least
/// squares for the translation; see the module docs).
///
/// Needs at least two motions with non-parallel rotation axes.
pub fn solve_ax_xb(
    a: &[Isometry3<f64>],
    b: &[Isometry3<f64>],
    options: &HandEyeOptions,
) -> Result<AxXbSolution, CalibrationError> {
    if a.len() != b.len() {
        return Err(CalibrationError::LengthMismatch {
            a: a.len(),
            b: b.len(),
        });
    }
    if a.len() < 2 {
        // Two motions are three stations.
        return Err(CalibrationError::TooFewPairs {
            got: a.len() + 1,
            need: 3,
        });
    }
    for (k, (ak, bk)) in a.iter().zip(b).enumerate() {
        if !iso_finite(ak) {
            return Err(CalibrationError::NonFinite {
                pair: k,
                field: "A",
            });
        }
        if !iso_finite(bk) {
            return Err(CalibrationError::NonFinite {
                pair: k,
                field: "B",
            });
        }
    }

    // Rotation: α_k = R_X β_k, Procrustes on M = Σ β αᵀ.
    let mut m = Matrix3::<f64>::zeros();
    let mut max_angle = 0.0f64;
    for (ak, bk) in a.iter().zip(b) {
        let alpha = ak.rotation.scaled_axis();
        let beta = bk.rotation.scaled_axis();
        max_angle = max_angle.max(alpha.norm());
        m += beta * alpha.transpose();
    }
    let max_rotation_deg = max_angle.to_degrees();
    if max_rotation_deg.is_nan() || max_rotation_deg < options.min_rotation_deg {
        return Err(CalibrationError::NoRotation {
            max_rotation_deg,
            min_deg: options.min_rotation_deg,
        });
    }
    let mf = Mat::<f64>::from_fn(3, 3, |i, j| m[(i, j)]);
    let svd = mf.svd().map_err(|e| CalibrationError::Numerical {
        reason: format!("SVD of the rotation correlation: {e:?}"),
    })?;
    let s = svd.S().column_vector();
    let (s0, s1) = (s[0], s[1]);
    let spread_deg = if s0 > 0.0 {
        (s1 / s0).max(0.0).sqrt().atan().to_degrees()
    } else {
        0.0
    };
    if spread_deg.is_nan() || spread_deg < options.min_axis_spread_deg {
        return Err(CalibrationError::ParallelAxes {
            spread_deg,
            min_deg: options.min_axis_spread_deg,
        });
    }
    let u = Matrix3::from_fn(|i, j| svd.U()[(i, j)]);
    let v = Matrix3::from_fn(|i, j| svd.V()[(i, j)]);
    let d = (v * u.transpose()).determinant().signum();
    let r_x = v * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * u.transpose();
    let rot_x = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_eps(
        &r_x,
        1e-12,
        100,
        Rotation3::identity(),
    ));
    let r_x = rot_x.to_rotation_matrix().into_inner();

    // Translation: (R_A − I) t_X = R_X t_B − t_A, stacked.
    let rows = 3 * a.len();
    let mut c = Mat::<f64>::zeros(rows, 3);
    let mut rhs = Mat::<f64>::zeros(rows, 1);
    for (k, (ak, bk)) in a.iter().zip(b).enumerate() {
        let ra = ak.rotation.to_rotation_matrix().into_inner() - Matrix3::identity();
        let r = r_x * bk.translation.vector - ak.translation.vector;
        for i in 0..3 {
            for j in 0..3 {
                c[(3 * k + i, j)] = ra[(i, j)];
            }
            rhs[(3 * k + i, 0)] = r[i];
        }
    }
    let sol = c.qr().solve_lstsq(&rhs);
    let t_x = Vector3::new(sol[(0, 0)], sol[(1, 0)], sol[(2, 0)]);
    if !t_x.iter().all(|v| v.is_finite()) {
        return Err(CalibrationError::Numerical {
            reason: "the translation least-squares solution is not finite".into(),
        });
    }
    let x = Isometry3::from_parts(Translation3::from(t_x), rot_x);

    // Residuals.
    let (mut sum_r, mut sum_t) = (0.0, 0.0);
    for (ak, bk) in a.iter().zip(b) {
        let lhs = ak * x;
        let rhs = x * bk;
        sum_r += lhs.rotation.angle_to(&rhs.rotation).powi(2);
        sum_t += (lhs.translation.vector - rhs.translation.vector).norm_squared();
    }
    let n = a.len() as f64;
    Ok(AxXbSolution {
        x,
        rotation_residual_deg: (sum_r / n).sqrt().to_degrees(),
        translation_residual_m: (sum_t / n).sqrt(),
        axis_spread_deg: spread_deg,
        motions_used: a.len(),
    })
}

fn check_pairs(pairs: &[PosePair]) -> Result<(), CalibrationError> {
    if pairs.len() < 3 {
        return Err(CalibrationError::TooFewPairs {
            got: pairs.len(),
            need: 3,
        });
    }
    for (i, p) in pairs.iter().enumerate() {
        if !iso_finite(&p.gripper_pose) {
            return Err(CalibrationError::NonFinite {
                pair: i,
                field: "gripper_pose",
            });
        }
        if !iso_finite(&p.target_pose) {
            return Err(CalibrationError::NonFinite {
                pair: i,
                field: "target_pose",
            });
        }
    }
    Ok(())
}

/// The motions `(A_ij, B_ij)` for all station pairs `i < j`; `gripper` is
/// `G` for eye-in-hand and `G⁻¹` for eye-to-hand.
fn motions(
    gripper: &[Isometry3<f64>],
    target: &[Isometry3<f64>],
) -> (Vec<Isometry3<f64>>, Vec<Isometry3<f64>>) {
    let n = gripper.len();
    let mut a = Vec::with_capacity(n * (n - 1) / 2);
    let mut b = Vec::with_capacity(n * (n - 1) / 2);
    for i in 0..n {
        for j in i + 1..n {
            a.push(gripper[j].inverse() * gripper[i]);
            b.push(target[j] * target[i].inverse());
        }
    }
    (a, b)
}

/// Eye-in-hand calibration: camera → gripper from at least three stations.
pub fn solve_eye_in_hand(
    pairs: &[PosePair],
    options: &HandEyeOptions,
) -> Result<HandEyeResult, CalibrationError> {
    check_pairs(pairs)?;
    let g: Vec<_> = pairs.iter().map(|p| p.gripper_pose).collect();
    let c: Vec<_> = pairs.iter().map(|p| p.target_pose).collect();
    let (a, b) = motions(&g, &c);
    let s = solve_ax_xb(&a, &b, options)?;
    Ok(HandEyeResult {
        camera_to_gripper: s.x,
        rotation_residual_deg: s.rotation_residual_deg,
        translation_residual_m: s.translation_residual_m,
        pairs_used: pairs.len(),
        motions_used: s.motions_used,
        axis_spread_deg: s.axis_spread_deg,
    })
}

/// Eye-to-hand calibration: camera → base from at least three stations.
pub fn solve_eye_to_hand(
    pairs: &[PosePair],
    options: &HandEyeOptions,
) -> Result<EyeToHandResult, CalibrationError> {
    check_pairs(pairs)?;
    let g: Vec<_> = pairs.iter().map(|p| p.gripper_pose.inverse()).collect();
    let c: Vec<_> = pairs.iter().map(|p| p.target_pose).collect();
    let (a, b) = motions(&g, &c);
    let s = solve_ax_xb(&a, &b, options)?;
    Ok(EyeToHandResult {
        camera_to_base: s.x,
        rotation_residual_deg: s.rotation_residual_deg,
        translation_residual_m: s.translation_residual_m,
        pairs_used: pairs.len(),
        motions_used: s.motions_used,
        axis_spread_deg: s.axis_spread_deg,
    })
}

/// A pose as written in the pairs JSON (see the module docs for the three
/// forms). Serialises as `position_m` + `quaternion_xyzw`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseJson {
    /// Translation, metres (with `quaternion_xyzw`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub position_m: Option<[f64; 3]>,
    /// Rotation as a quaternion `[x, y, z, w]` (with `position_m`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub quaternion_xyzw: Option<[f64; 4]>,
    /// Rodrigues rotation vector, radians (with `tvec_m`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rvec: Option<[f64; 3]>,
    /// Translation, metres (with `rvec`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tvec_m: Option<[f64; 3]>,
    /// Row-major homogeneous matrix, 3 or 4 rows of 4.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub matrix: Option<Vec<Vec<f64>>>,
}

impl From<&Isometry3<f64>> for PoseJson {
    fn from(iso: &Isometry3<f64>) -> Self {
        let t = iso.translation.vector;
        let q = iso.rotation.coords;
        PoseJson {
            position_m: Some([t.x, t.y, t.z]),
            quaternion_xyzw: Some([q.x, q.y, q.z, q.w]),
            ..Default::default()
        }
    }
}

impl PoseJson {
    /// Converts to an isometry, checking the form is complete, unique and rigid.
    pub fn to_isometry(&self) -> Result<Isometry3<f64>, String> {
        let forms = [
            self.position_m.is_some() || self.quaternion_xyzw.is_some(),
            self.rvec.is_some() || self.tvec_m.is_some(),
            self.matrix.is_some(),
        ];
        match forms.iter().filter(|f| **f).count() {
            0 => {
                return Err(
                    "no pose given (position_m + quaternion_xyzw, rvec + tvec_m, or matrix)".into(),
                );
            }
            1 => {}
            _ => return Err("more than one pose form given".into()),
        }
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        if let (Some(p), Some(q)) = (self.position_m, self.quaternion_xyzw) {
            if !finite(&p) || !finite(&q) {
                return Err("non-finite number".into());
            }
            let quat = nalgebra::Quaternion::new(q[3], q[0], q[1], q[2]);
            let norm = quat.norm();
            if (norm - 1.0).abs() > 0.01 {
                return Err(format!("quaternion norm {norm:.4} is not 1"));
            }
            return Ok(Isometry3::from_parts(
                Translation3::new(p[0], p[1], p[2]),
                UnitQuaternion::from_quaternion(quat),
            ));
        }
        if let (Some(r), Some(t)) = (self.rvec, self.tvec_m) {
            if !finite(&r) || !finite(&t) {
                return Err("non-finite number".into());
            }
            return Ok(Isometry3::from_parts(
                Translation3::new(t[0], t[1], t[2]),
                UnitQuaternion::from_scaled_axis(Vector3::new(r[0], r[1], r[2])),
            ));
        }
        if let Some(rows) = &self.matrix {
            if !(rows.len() == 3 || rows.len() == 4) || rows.iter().any(|r| r.len() != 4) {
                return Err("matrix must be 3 or 4 rows of 4 numbers".into());
            }
            if !rows.iter().all(|r| finite(r)) {
                return Err("non-finite number".into());
            }
            if rows.len() == 4 {
                let last = &rows[3];
                if last[..3].iter().any(|v| v.abs() > 1e-9) || (last[3] - 1.0).abs() > 1e-9 {
                    return Err("the last matrix row must be [0, 0, 0, 1]".into());
                }
            }
            let r = Matrix3::from_fn(|i, j| rows[i][j]);
            let ortho = (r.transpose() * r - Matrix3::identity()).abs().max();
            if ortho > 1e-3 || (r.determinant() - 1.0).abs() > 1e-3 {
                return Err("the 3 × 3 block is not a rotation".into());
            }
            let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_eps(
                &r,
                1e-12,
                100,
                Rotation3::identity(),
            ));
            return Ok(Isometry3::from_parts(
                Translation3::new(rows[0][3], rows[1][3], rows[2][3]),
                rot,
            ));
        }
        Err("incomplete pose (position_m needs quaternion_xyzw, rvec needs tvec_m)".into())
    }
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct PairJson {
    gripper_pose: PoseJson,
    target_pose: PoseJson,
}

#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct InputJson {
    #[serde(default)]
    setup: HandEyeSetup,
    pairs: Vec<PairJson>,
}

/// The contents of a pairs JSON file.
#[derive(Debug, Clone, PartialEq)]
pub struct CalibrationInput {
    /// The mounting.
    pub setup: HandEyeSetup,
    /// The stations.
    pub pairs: Vec<PosePair>,
}

impl CalibrationInput {
    /// Parses the pairs JSON (module docs).
    pub fn from_json(text: &str) -> Result<Self, CalibrationError> {
        let de = &mut serde_json::Deserializer::from_str(text);
        let raw: InputJson =
            serde_path_to_error::deserialize(de).map_err(|e| CalibrationError::Json {
                reason: e.to_string(),
            })?;
        let pairs = raw
            .pairs
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let conv = |pose: &PoseJson, field: &'static str| {
                    pose.to_isometry()
                        .map_err(|reason| CalibrationError::InvalidPose {
                            pair: i,
                            field,
                            reason,
                        })
                };
                Ok(PosePair {
                    gripper_pose: conv(&p.gripper_pose, "gripper_pose")?,
                    target_pose: conv(&p.target_pose, "target_pose")?,
                })
            })
            .collect::<Result<_, CalibrationError>>()?;
        Ok(CalibrationInput {
            setup: raw.setup,
            pairs,
        })
    }

    /// Reads and parses a pairs JSON file.
    pub fn from_file(path: impl AsRef<Path>) -> Result<Self, CalibrationError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| CalibrationError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_json(&text)
    }

    /// Writes the pairs JSON (poses as `position_m` + `quaternion_xyzw`).
    pub fn to_json(&self) -> String {
        let raw = InputJson {
            setup: self.setup,
            pairs: self
                .pairs
                .iter()
                .map(|p| PairJson {
                    gripper_pose: (&p.gripper_pose).into(),
                    target_pose: (&p.target_pose).into(),
                })
                .collect(),
        };
        // Serialising plain structs of numbers cannot fail.
        serde_json::to_string_pretty(&raw).unwrap_or_default()
    }
}

/// What `langgrasp calibrate` calls: parses the pairs JSON text and solves
/// the eye-in-hand problem with default [`HandEyeOptions`]. A file whose
/// `setup` is `eye-to-hand` is [`CalibrationError::WrongSetup`] (use
/// [`calibrate_eye_to_hand_json`]).
pub fn calibrate_json(text: &str) -> Result<HandEyeResult, CalibrationError> {
    let input = CalibrationInput::from_json(text)?;
    if input.setup != HandEyeSetup::EyeInHand {
        return Err(CalibrationError::WrongSetup {
            expected: HandEyeSetup::EyeInHand,
            got: input.setup,
        });
    }
    solve_eye_in_hand(&input.pairs, &HandEyeOptions::default())
}

/// [`calibrate_json`] on a file.
pub fn calibrate_file(path: impl AsRef<Path>) -> Result<HandEyeResult, CalibrationError> {
    let input = CalibrationInput::from_file(path)?;
    if input.setup != HandEyeSetup::EyeInHand {
        return Err(CalibrationError::WrongSetup {
            expected: HandEyeSetup::EyeInHand,
            got: input.setup,
        });
    }
    solve_eye_in_hand(&input.pairs, &HandEyeOptions::default())
}

/// The eye-to-hand counterpart of [`calibrate_json`].
pub fn calibrate_eye_to_hand_json(text: &str) -> Result<EyeToHandResult, CalibrationError> {
    let input = CalibrationInput::from_json(text)?;
    if input.setup != HandEyeSetup::EyeToHand {
        return Err(CalibrationError::WrongSetup {
            expected: HandEyeSetup::EyeToHand,
            got: input.setup,
        });
    }
    solve_eye_to_hand(&input.pairs, &HandEyeOptions::default())
}
