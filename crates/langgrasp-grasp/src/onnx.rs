//! `OnnxGraspDetector`: a generic adapter for an exported grasp network
//! (cargo feature `onnx`).
//!
//! # The model interface
//!
//! - **One input**, float32, `[N, 3]` or `[1, N, 3]` (a dynamic batch
//!   dimension is run with 1): the region's points in the camera frame,
//!   metres. `N` is the model's static size, or [`OnnxConfig::num_points`]
//!   when the model leaves it dynamic (if both are given they must agree).
//!   The target points are sampled to `N` with a seeded ChaCha8 generator
//!   (without replacement when there are at least `N`, otherwise all of
//!   them and then repeats: GSNet's padding).
//! - **One output**, float32, `[M, 17]` or `[1, M, 17]`: grasps in the
//!   GraspNet-1Billion layout `[score, width, height, depth, R (3×3,
//!   row-major, columns approach/closing/height), t (3), object_id]`, in the
//!   input's frame (see [`langgrasp_core::grasp`]).
//!
//! Input and output are chosen by name ([`OnnxConfig::input_name`],
//! [`OnnxConfig::output_name`]) or, when unnamed, must be the model's only
//! ones. Anything else is a [`GraspError::Shape`] when the detector is
//! built (or, for dynamic output dimensions, when it runs) — never a panic.
//!
//! # Post-processing
//!
//! Rows below `min_score`, rows that do not decode into a grasp (improper
//! rotation, non-finite values) and grasps wider than the gripper opens are
//! dropped; with target indices, a grasp must hold at least `min_points`
//! region points between its fingers, `min_target_fraction` of them on the
//! target. The rest goes through the same task-aware ranking, swept-gripper
//! collision filter and NMS as [`crate::AntipodalGraspDetector`].
//!
//! # The runtime
//!
//! ONNX Runtime is loaded at run time from [`OnnxConfig::runtime_library`]
//! (`ort::init_from`; e.g. `onnxruntime/capi/libonnxruntime.so.1.31.1` from
//! the PyPI wheel `onnxruntime==1.31.1`). A missing or incompatible library
//! is a [`GraspError::Runtime`]. The library is loaded once per process:
//! later detectors reuse the first library loaded.

use crate::antipodal::Candidate;
use crate::collision::{CollisionChecker, build_tree};
use crate::error::GraspError;
use crate::post::{Finish, finish};
use crate::select::{TaskConfig, checked_intent, target_mask};
use kiddo::SquaredEuclidean;
use langgrasp_core::grasp::GRASPNET_ROW_LEN;
use langgrasp_core::{Error, Grasp, GraspDetector, GraspIntent, Gripper, Localization};
use ort::session::Session;
use ort::value::{Tensor, TensorElementType, ValueType};
use rand::SeedableRng;
use rand::seq::index::sample;
use rand_chacha::ChaCha8Rng;
use std::path::PathBuf;
use std::sync::Mutex;

/// Configuration of [`OnnxGraspDetector`].
#[derive(Debug, Clone, PartialEq)]
pub struct OnnxConfig {
    /// The `.onnx` model file.
    pub model_path: PathBuf,
    /// The ONNX Runtime shared library (`libonnxruntime.so.1.31.1`).
    pub runtime_library: PathBuf,
    /// The input to feed; `None` for the model's only input.
    pub input_name: Option<String>,
    /// The output to read; `None` for the model's only output.
    pub output_name: Option<String>,
    /// Points per inference when the model's `N` is dynamic.
    pub num_points: Option<usize>,
    /// Rows scoring below this are dropped.
    pub min_score: f32,
    /// Gripper geometry for the collision filter and the width check.
    pub gripper: Gripper,
    /// Approach path swept back from the palm, metres.
    pub approach_sweep_m: f32,
    /// Collision clearance, metres.
    pub clearance_m: f32,
    /// Fewest region points between the fingers (with target indices).
    pub min_points: usize,
    /// Least share of those on the target.
    pub min_target_fraction: f32,
    /// NMS distance threshold, metres.
    pub nms_distance_m: f32,
    /// NMS angle threshold, degrees.
    pub nms_angle_deg: f32,
    /// Most grasps returned.
    pub max_grasps: usize,
    /// Task-aware selection.
    pub task: TaskConfig,
    /// Seed of the point sampler.
    pub seed: u64,
    /// ONNX Runtime intra-op threads (0: the runtime's default).
    pub intra_threads: usize,
}

impl OnnxConfig {
    /// A configuration with the defaults for everything but the two paths.
    pub fn new(model_path: impl Into<PathBuf>, runtime_library: impl Into<PathBuf>) -> Self {
        OnnxConfig {
            model_path: model_path.into(),
            runtime_library: runtime_library.into(),
            input_name: None,
            output_name: None,
            num_points: None,
            min_score: 0.0,
            gripper: Gripper::default(),
            approach_sweep_m: 0.07,
            clearance_m: 0.0,
            min_points: 3,
            min_target_fraction: 0.95,
            nms_distance_m: 0.02,
            nms_angle_deg: 30.0,
            max_grasps: 20,
            task: TaskConfig::default(),
            seed: 0,
            intra_threads: 1,
        }
    }

    fn validate(&self) -> Result<(), GraspError> {
        self.gripper
            .validate()
            .map_err(|e| GraspError::config("gripper", e.to_string()))?;
        for (name, v) in [
            ("approach_sweep_m", self.approach_sweep_m),
            ("clearance_m", self.clearance_m),
            ("nms_distance_m", self.nms_distance_m),
            ("nms_angle_deg", self.nms_angle_deg),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(GraspError::config(
                    name,
                    format!("{v} must be finite and non-negative"),
                ));
            }
        }
        if !self.min_score.is_finite() {
            return Err(GraspError::config("min_score", "must be finite"));
        }
        if !(0.0..=1.0).contains(&self.min_target_fraction) {
            return Err(GraspError::config(
                "min_target_fraction",
                "must be in [0, 1]",
            ));
        }
        if self.max_grasps == 0 {
            return Err(GraspError::config("max_grasps", "must be at least 1"));
        }
        if let Some(n) = self.num_points
            && !(1..=10_000_000).contains(&n)
        {
            return Err(GraspError::config(
                "num_points",
                format!("{n} is not in 1..=1e7"),
            ));
        }
        self.task.validate()
    }
}

/// Where the points go and where the grasps come from.
#[derive(Debug, Clone)]
struct Io {
    input: String,
    batched_input: bool,
    num_points: usize,
    output: String,
}

/// A [`GraspDetector`] running an exported grasp network with ONNX Runtime.
pub struct OnnxGraspDetector {
    config: OnnxConfig,
    io: Io,
    session: Mutex<Session>,
}

impl std::fmt::Debug for OnnxGraspDetector {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnnxGraspDetector")
            .field("config", &self.config)
            .field("input", &self.io.input)
            .field("output", &self.io.output)
            .field("num_points", &self.io.num_points)
            .finish()
    }
}

/// ONNX Runtime allows one environment per process: it is made on first
/// use and shared by every detector.
static ENVIRONMENT: Mutex<Option<ort::environment::Environment>> = Mutex::new(None);

fn environment(config: &OnnxConfig) -> Result<ort::environment::Environment, GraspError> {
    let mut slot = ENVIRONMENT.lock().map_err(|_| GraspError::Runtime {
        reason: "environment lock poisoned".into(),
    })?;
    if let Some(env) = slot.as_ref() {
        return Ok(env.clone());
    }
    let runtime = |e: &dyn std::fmt::Display| GraspError::Runtime {
        reason: e.to_string(),
    };
    let env = ort::init_from(&config.runtime_library)
        .map_err(|e| runtime(&e))?
        .with_name("langgrasp-grasp")
        .build()
        .map_err(|e| runtime(&e))?;
    *slot = Some(env.clone());
    Ok(env)
}

fn tensor_dims(vt: &ValueType) -> Option<(TensorElementType, Vec<i64>)> {
    match vt {
        ValueType::Tensor { ty, shape, .. } => Some((*ty, shape.to_vec())),
        _ => None,
    }
}

fn model_err(e: impl std::fmt::Display) -> GraspError {
    GraspError::Model {
        reason: e.to_string(),
    }
}

impl OnnxGraspDetector {
    /// Loads the runtime and the model and checks the model's interface.
    ///
    /// # Errors
    /// [`GraspError::InvalidConfig`] for a bad configuration,
    /// [`GraspError::Runtime`] when the runtime library is missing or cannot
    /// be loaded, [`GraspError::Model`] when the model cannot be loaded,
    /// [`GraspError::Shape`] when its input or output is not the documented
    /// interface.
    pub fn new(config: OnnxConfig) -> Result<Self, GraspError> {
        config.validate()?;
        if !config.runtime_library.is_file() {
            return Err(GraspError::Runtime {
                reason: format!(
                    "{} does not exist (get it from the PyPI wheel onnxruntime==1.31.1)",
                    config.runtime_library.display()
                ),
            });
        }
        if !config.model_path.is_file() {
            return Err(GraspError::Model {
                reason: format!("{} does not exist", config.model_path.display()),
            });
        }
        let env = environment(&config)?;
        let mut builder = Session::builder(&env).map_err(model_err)?;
        if config.intra_threads > 0 {
            builder = builder
                .with_intra_threads(config.intra_threads)
                .map_err(model_err)?;
        }
        let session = builder
            .commit_from_file(&config.model_path)
            .map_err(model_err)?;
        let io = Self::interface(&session, &config)?;
        Ok(OnnxGraspDetector {
            config,
            io,
            session: Mutex::new(session),
        })
    }

    fn interface(session: &Session, cfg: &OnnxConfig) -> Result<Io, GraspError> {
        let pick =
            |outlets: &[ort::value::Outlet], name: &Option<String>, what: &str| {
                let names: Vec<&str> = outlets.iter().map(|o| o.name()).collect();
                match name {
                    Some(n) => outlets.iter().position(|o| o.name() == n).ok_or_else(|| {
                        GraspError::Model {
                            reason: format!("no {what} named '{n}' (the model has {names:?})"),
                        }
                    }),
                    None if outlets.len() == 1 => Ok(0),
                    None => Err(GraspError::Model {
                        reason: format!(
                            "the model has {} {what}s {names:?}: name one",
                            outlets.len()
                        ),
                    }),
                }
            };
        let ii = pick(session.inputs(), &cfg.input_name, "input")?;
        let oi = pick(session.outputs(), &cfg.output_name, "output")?;
        let inp = &session.inputs()[ii];
        let out = &session.outputs()[oi];
        let in_expected = "float32 [N, 3] or [1, N, 3]";
        let (ty, dims) = tensor_dims(inp.dtype()).ok_or_else(|| GraspError::Shape {
            tensor: inp.name().to_string(),
            got: Vec::new(),
            expected: format!("a tensor, {in_expected}"),
        })?;
        let shape_err = |got: &[i64]| GraspError::Shape {
            tensor: inp.name().to_string(),
            got: got.to_vec(),
            expected: in_expected.to_string(),
        };
        if ty != TensorElementType::Float32 {
            return Err(shape_err(&dims));
        }
        let (batched, n_dim) = match dims.as_slice() {
            [n, 3] => (false, *n),
            [b, n, 3] if *b == 1 || *b == -1 => (true, *n),
            _ => return Err(shape_err(&dims)),
        };
        let num_points = match (n_dim, cfg.num_points) {
            (n, Some(c)) if n > 0 && n as usize != c => {
                return Err(GraspError::Shape {
                    tensor: inp.name().to_string(),
                    got: dims.clone(),
                    expected: format!("N = {c} (num_points)"),
                });
            }
            (n, _) if n > 0 => n as usize,
            (_, Some(c)) => c,
            (_, None) => {
                return Err(GraspError::Shape {
                    tensor: inp.name().to_string(),
                    got: dims.clone(),
                    expected: "a static N, or num_points in the configuration".into(),
                });
            }
        };
        let out_expected = format!("float32 [M, {GRASPNET_ROW_LEN}] or [1, M, {GRASPNET_ROW_LEN}]");
        let (oty, odims) = tensor_dims(out.dtype()).ok_or_else(|| GraspError::Shape {
            tensor: out.name().to_string(),
            got: Vec::new(),
            expected: format!("a tensor, {out_expected}"),
        })?;
        let ok_cols = |c: i64| c == GRASPNET_ROW_LEN as i64 || c == -1;
        let ok = oty == TensorElementType::Float32
            && match odims.as_slice() {
                [_, c] => ok_cols(*c),
                [b, _, c] => (*b == 1 || *b == -1) && ok_cols(*c),
                _ => false,
            };
        if !ok {
            return Err(GraspError::Shape {
                tensor: out.name().to_string(),
                got: odims,
                expected: out_expected,
            });
        }
        Ok(Io {
            input: inp.name().to_string(),
            batched_input: batched,
            num_points,
            output: out.name().to_string(),
        })
    }

    /// The number of points fed per inference.
    pub fn num_points(&self) -> usize {
        self.io.num_points
    }

    /// Runs the network on `points` (exactly [`Self::num_points`] of them) and
    /// returns its raw GraspNet rows.
    ///
    /// # Errors
    /// [`GraspError::InvalidInput`] for the wrong number of points,
    /// [`GraspError::Model`] when inference fails, [`GraspError::Shape`]
    /// when the output is not `[M, 17]` / `[1, M, 17]`.
    pub fn infer(&self, points: &[[f32; 3]]) -> Result<Vec<[f32; GRASPNET_ROW_LEN]>, GraspError> {
        let n = self.io.num_points;
        if points.len() != n {
            return Err(GraspError::input(
                "points",
                format!("{} points, the model takes {n}", points.len()),
            ));
        }
        let flat: Vec<f32> = points.iter().flatten().copied().collect();
        let shape: Vec<i64> = if self.io.batched_input {
            vec![1, n as i64, 3]
        } else {
            vec![n as i64, 3]
        };
        let tensor = Tensor::from_array((shape, flat)).map_err(model_err)?;
        let mut session = self
            .session
            .lock()
            .map_err(|_| model_err("session poisoned by an earlier panic"))?;
        let outputs = session
            .run(ort::inputs![self.io.input.as_str() => tensor])
            .map_err(model_err)?;
        let value = outputs
            .get(&self.io.output)
            .ok_or_else(|| GraspError::Model {
                reason: format!("output '{}' missing from the results", self.io.output),
            })?;
        let (shape, data) = value
            .try_extract_tensor::<f32>()
            .map_err(|e| GraspError::Shape {
                tensor: self.io.output.clone(),
                got: Vec::new(),
                expected: format!("a float32 tensor ({e})"),
            })?;
        let dims: Vec<i64> = shape.to_vec();
        let rows = match dims.as_slice() {
            [m, c] | [1, m, c] if *c == GRASPNET_ROW_LEN as i64 && *m >= 0 => *m as usize,
            _ => {
                return Err(GraspError::Shape {
                    tensor: self.io.output.clone(),
                    got: dims,
                    expected: format!("[M, {GRASPNET_ROW_LEN}] or [1, M, {GRASPNET_ROW_LEN}]"),
                });
            }
        };
        if data.len() != rows * GRASPNET_ROW_LEN {
            return Err(GraspError::Shape {
                tensor: self.io.output.clone(),
                got: dims,
                expected: "as many values as the shape says".into(),
            });
        }
        Ok(data
            .chunks_exact(GRASPNET_ROW_LEN)
            .map(|c| {
                let mut r = [0.0f32; GRASPNET_ROW_LEN];
                r.copy_from_slice(c);
                r
            })
            .collect())
    }

    /// Detection with this crate's error type (see [`GraspDetector::detect`]).
    ///
    /// # Errors
    /// As [`Self::infer`], plus [`GraspError::InvalidInput`] for an invalid
    /// cloud, target index or intent.
    pub fn detect_grasps(
        &self,
        loc: &Localization,
        intent: &GraspIntent,
    ) -> Result<Vec<Grasp>, GraspError> {
        let cfg = &self.config;
        let intent = checked_intent(intent)?;
        let mask = target_mask(loc)?;
        let targets: Vec<usize> = (0..mask.len()).filter(|&i| mask[i]).collect();
        if targets.is_empty() {
            return Ok(Vec::new());
        }
        let n = self.io.num_points;
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        let mut chosen: Vec<usize> = if targets.len() >= n {
            sample(&mut rng, targets.len(), n)
                .into_iter()
                .map(|k| targets[k])
                .collect()
        } else {
            targets.clone()
        };
        let mut k = 0;
        while chosen.len() < n {
            chosen.push(chosen[k]);
            k += 1;
        }
        let pts: Vec<[f32; 3]> = chosen
            .iter()
            .map(|&i| {
                let p = loc.region.points[i];
                [p.x, p.y, p.z]
            })
            .collect();
        let rows = self.infer(&pts)?;
        let region_tree = build_tree(&loc.region.points);
        let restrict = loc.target.is_some();
        let mut cands: Vec<Candidate> = Vec::new();
        for row in &rows {
            if row[0].is_nan() || row[0] < cfg.min_score {
                continue;
            }
            let Ok((mut g, _)) = Grasp::from_graspnet(row) else {
                continue;
            };
            if g.width_m > cfg.gripper.max_opening_m || g.width_m <= 0.0 {
                continue;
            }
            if restrict && !self.holds_target(&g, loc, &mask, &region_tree) {
                continue;
            }
            g.height_m = g.height_m.max(0.0);
            cands.push(Candidate {
                quality: g.score,
                grasp: g,
            });
        }
        cands.sort_by(|a, b| b.quality.total_cmp(&a.quality));
        let checker = CollisionChecker::new(
            loc.context_cloud().points.clone(),
            cfg.gripper,
            cfg.approach_sweep_m,
            cfg.clearance_m,
        );
        let fin = Finish {
            gripper: &cfg.gripper,
            sweep_m: cfg.approach_sweep_m,
            nms_distance_m: cfg.nms_distance_m,
            nms_angle_rad: cfg.nms_angle_deg.to_radians(),
            max_grasps: cfg.max_grasps,
            task: &cfg.task,
            support: None,
            bounds: None,
            walls: &[],
            free: None,
        };
        Ok(finish(cands, &fin, &checker, loc, &intent).0)
    }

    /// Whether enough region points between the fingers are target points.
    fn holds_target(
        &self,
        g: &Grasp,
        loc: &Localization,
        mask: &[bool],
        tree: &crate::collision::Tree,
    ) -> bool {
        let region = self
            .config
            .gripper
            .boxes(g.width_m, g.depth_m)
            .closing_region;
        let c = g.pose * region.center;
        let r = region.half_extents.norm();
        let inv = g.pose.inverse();
        let (mut cnt, mut tcnt) = (0usize, 0usize);
        for nb in tree.within_unsorted::<SquaredEuclidean>(&[c.x, c.y, c.z], r * r) {
            let i = nb.item as usize;
            if region.contains(&(inv * loc.region.points[i])) {
                cnt += 1;
                tcnt += usize::from(mask[i]);
            }
        }
        cnt >= self.config.min_points && tcnt as f32 >= self.config.min_target_fraction * cnt as f32
    }
}

impl GraspDetector for OnnxGraspDetector {
    fn name(&self) -> &str {
        "onnx"
    }
    fn detect(
        &self,
        localization: &Localization,
        intent: &GraspIntent,
    ) -> langgrasp_core::Result<Vec<Grasp>> {
        self.detect_grasps(localization, intent)
            .map_err(Error::from)
    }
}
