//! The one config file every `langgrasp` command takes (TOML or JSON).
//!
//! Every field has a default that works; a file only needs the fields it
//! changes. `langgrasp config` prints the whole default config.
//!
//! ```toml
//! [localizer]
//! strategy = "scene-context" # global | mask | expansion | box | scene-context
//! kernel = "ellipse"       # ellipse | square
//! kernel_size_px = 15
//!
//! [detector]
//! samples = 160
//! friction_coef = 0.4
//!
//! [pipeline.workspace]
//! min_m = [-0.8, -0.8, 0.0]
//! max_m = [0.8, 0.8, 1.2]
//!
//! [llm]                    # only for --llm / eval intent --llm
//! base_url = "http://localhost:11434/v1"
//! model = "llama3.1"
//! ```

use langgrasp_core::nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use langgrasp_core::{Error, Gripper, Localizer, PartSegmenter, PipelineConfig, Result};
use langgrasp_grasp::{AntipodalConfig, AntipodalGraspDetector, TaskConfig};
use langgrasp_pcl::{
    BoxLocalizer, DepthRange, ExpansionLocalizer, GlobalLocalizer, KernelShape, MaskLocalizer,
    SceneContextLocalizer, StructuringElement,
};
use langgrasp_seg::{ExclusionConfig, PartByExclusion};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The whole config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// The gripper geometry (used by the detector, the simulator and the pictures).
    pub gripper: Gripper,
    /// 2-D segmentation, whatever the segmenter.
    pub segmenter: SegmenterConfig,
    /// Point cloud localization.
    pub localizer: LocalizerConfig,
    /// The antipodal grasp detector.
    pub detector: DetectorConfig,
    /// The pipeline: dialogue limits, motion, workspace, named places.
    pub pipeline: PipelineConfig,
    /// The camera's pose for recorded frames (`langgrasp run`).
    pub camera: CameraConfig,
    /// The simulated world (`demo`, `eval`, `scene`).
    pub sim: SimConfig,
    /// An OpenAI-compatible LLM endpoint (used with `--llm`).
    pub llm: Option<langgrasp_llm::chat::ChatConfig>,
}

/// What is done around any segmenter.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SegmenterConfig {
    /// When a part is not found (or found only off its object), take it as
    /// the object less its other parts (`langgrasp_seg::PartByExclusion`)
    /// before falling back to the whole object (`pipeline.part_fallback`).
    pub part_by_exclusion: bool,
    /// The margin, opening and sizes of that subtraction, and whether a
    /// found part is checked to lie on its object.
    pub exclusion: ExclusionConfig,
}

impl Default for SegmenterConfig {
    fn default() -> Self {
        SegmenterConfig {
            part_by_exclusion: true,
            exclusion: ExclusionConfig::default(),
        }
    }
}

impl SegmenterConfig {
    /// `segmenter` with what this config adds around it.
    pub fn wrap(&self, segmenter: Box<dyn PartSegmenter>) -> Result<Box<dyn PartSegmenter>> {
        if !self.part_by_exclusion {
            return Ok(segmenter);
        }
        self.exclusion.validate()?;
        Ok(Box::new(PartByExclusion::new(
            segmenter,
            self.exclusion.clone(),
        )))
    }
}

/// Which localization strategy, with its parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LocalizerConfig {
    /// `global`, `mask`, `expansion` (the paper's), `box` or
    /// `scene-context` (the default: the paper's expansion region for grasp
    /// sampling, the whole scene around it for collision checks).
    pub strategy: Strategy,
    /// Shape of the dilation kernel.
    pub kernel: KernelArg,
    /// Odd kernel size in pixels (the paper's code uses 15).
    pub kernel_size_px: u32,
    /// Margin of the `box` strategy, metres.
    pub box_margin_m: f32,
    /// How far around the region the `scene-context` strategy keeps scene
    /// points for collision checks, metres (and everything in front of the
    /// region toward the camera, at any radius).
    pub context_radius_m: f32,
    /// Nearest accepted depth, metres.
    pub near_m: f32,
    /// Farthest accepted depth, metres.
    pub far_m: f32,
}

impl Default for LocalizerConfig {
    fn default() -> Self {
        LocalizerConfig {
            strategy: Strategy::SceneContext,
            kernel: KernelArg::Ellipse,
            kernel_size_px: 15,
            box_margin_m: 0.02,
            context_radius_m: 0.10,
            near_m: 0.1,
            far_m: 3.0,
        }
    }
}

/// The localization strategies of the paper's Table 4, and ours.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Strategy {
    /// The whole scene (no localization).
    Global,
    /// The mask's pixels only.
    Mask,
    /// The dilated mask (the paper).
    Expansion,
    /// The mask points' 3-D box plus a margin.
    Box,
    /// The dilated mask for sampling, the scene around it for collisions.
    SceneContext,
}

impl Strategy {
    /// All strategies, in table order.
    pub const ALL: [Strategy; 5] = [
        Strategy::Global,
        Strategy::Mask,
        Strategy::Expansion,
        Strategy::Box,
        Strategy::SceneContext,
    ];
    /// The name used in tables and JSON.
    pub fn as_str(&self) -> &'static str {
        match self {
            Strategy::Global => "global",
            Strategy::Mask => "mask",
            Strategy::Expansion => "expansion",
            Strategy::Box => "box",
            Strategy::SceneContext => "scene-context",
        }
    }
}

/// Dilation kernel shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum KernelArg {
    /// OpenCV's `MORPH_ELLIPSE`.
    Ellipse,
    /// OpenCV's `MORPH_RECT`.
    Square,
}

impl LocalizerConfig {
    /// This config with another strategy.
    pub fn with_strategy(&self, strategy: Strategy) -> Self {
        LocalizerConfig {
            strategy,
            ..self.clone()
        }
    }

    /// Builds the localizer.
    pub fn build(&self) -> Result<Box<dyn Localizer>> {
        if self.kernel_size_px == 0 || self.kernel_size_px.is_multiple_of(2) {
            return Err(Error::invalid(
                "localizer.kernel_size_px",
                format!("{} must be odd", self.kernel_size_px),
            ));
        }
        if !(self.near_m >= 0.0 && self.far_m > self.near_m) {
            return Err(Error::invalid(
                "localizer.near_m/far_m",
                "need 0 <= near_m < far_m",
            ));
        }
        let range = DepthRange {
            near_m: self.near_m,
            far_m: self.far_m,
        };
        let shape = match self.kernel {
            KernelArg::Ellipse => KernelShape::Ellipse,
            KernelArg::Square => KernelShape::Square,
        };
        let element = StructuringElement::new(shape, self.kernel_size_px).map_err(Error::from)?;
        Ok(match self.strategy {
            Strategy::Global => Box::new(GlobalLocalizer {
                range,
                with_colors: false,
            }),
            Strategy::Mask => Box::new(MaskLocalizer {
                range,
                with_colors: false,
            }),
            Strategy::Expansion => Box::new(ExpansionLocalizer {
                element,
                range,
                with_colors: false,
            }),
            Strategy::Box => Box::new(BoxLocalizer {
                margin_m: self.box_margin_m,
                range,
                with_colors: false,
            }),
            Strategy::SceneContext => Box::new(SceneContextLocalizer {
                element,
                range,
                context_radius_m: self.context_radius_m,
                with_colors: false,
            }),
        })
    }
}

/// The settings of the antipodal detector users most often change (the
/// rest keep the detector's defaults).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DetectorConfig {
    /// Candidate centres sampled on the target.
    pub samples: usize,
    /// Friction coefficient μ of the antipodal test.
    pub friction_coef: f32,
    /// Voxel edge for downsampling, metres.
    pub voxel_m: f32,
    /// Most grasps returned.
    pub max_grasps: usize,
    /// Sampling seed (the detector is deterministic for a seed).
    pub seed: u64,
    /// How much a handover grasp leans toward approaching from the side
    /// away from the user, in `[0, 1]` (0: quality alone; the item is
    /// turned to the user at delivery either way).
    pub handover_weight: f32,
    /// Look for walls beside the target (a cabinet's boards, seen in
    /// strips around it) and keep the gripper out of them where the
    /// camera saw no free space.
    pub walls: bool,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        let d = AntipodalConfig::default();
        DetectorConfig {
            samples: d.samples,
            friction_coef: d.friction_coef,
            voxel_m: d.voxel_m,
            max_grasps: d.max_grasps,
            seed: d.seed,
            handover_weight: d.task.handover_weight,
            walls: d.walls,
        }
    }
}

impl DetectorConfig {
    /// Builds the detector for this gripper.
    pub fn build(&self, gripper: Gripper) -> Result<AntipodalGraspDetector> {
        let cfg = AntipodalConfig {
            gripper,
            samples: self.samples,
            friction_coef: self.friction_coef,
            voxel_m: self.voxel_m,
            max_grasps: self.max_grasps,
            seed: self.seed,
            task: TaskConfig {
                handover_weight: self.handover_weight,
                ..TaskConfig::default()
            },
            walls: self.walls,
            ..AntipodalConfig::default()
        };
        AntipodalGraspDetector::new(cfg).map_err(Into::into)
    }
}

/// Where the real camera is: the camera-to-world transform (world = robot
/// base, `z` up). Calibrate it with `langgrasp calibrate`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    /// Estimate the camera pose from the table plane of each recorded frame
    /// (see [`crate::realcam::level_from_table`]) instead of the fixed pose below.
    pub auto_level: bool,
    /// Camera position in the world, metres.
    pub translation_m: [f32; 3],
    /// Camera orientation as a quaternion `[x, y, z, w]`.
    pub rotation_xyzw: [f32; 4],
    /// Hand-eye calibration of a wrist camera (written by `langgrasp calibrate`).
    pub camera_to_gripper: Option<PoseConfig>,
}

/// A rigid transform in a config file.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseConfig {
    /// Translation, metres.
    pub translation_m: [f32; 3],
    /// Rotation as a quaternion `[x, y, z, w]`.
    pub rotation_xyzw: [f32; 4],
}

impl Default for CameraConfig {
    /// A camera 0.6 m above the world origin looking straight down (image
    /// top toward world `+y`).
    fn default() -> Self {
        CameraConfig {
            auto_level: true,
            translation_m: [0.0, 0.0, 0.6],
            rotation_xyzw: [1.0, 0.0, 0.0, 0.0],
            camera_to_gripper: None,
        }
    }
}

impl CameraConfig {
    /// The camera-to-world transform.
    pub fn camera_to_world(&self) -> Result<Isometry3<f32>> {
        let [x, y, z, w] = self.rotation_xyzw;
        let q = Quaternion::new(w, x, y, z);
        if !q
            .coords
            .iter()
            .chain(&self.translation_m)
            .all(|v| v.is_finite())
            || q.norm() < 1e-6
        {
            return Err(Error::invalid("camera", "non-finite or zero rotation"));
        }
        Ok(Isometry3::from_parts(
            Translation3::from(self.translation_m),
            UnitQuaternion::from_quaternion(q),
        ))
    }
}

/// The simulated world.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Rendered image width (the D455's 1280 by default).
    pub width: u32,
    /// Rendered image height.
    pub height: u32,
    /// Whether the depth has the stereo noise model.
    pub noise: bool,
    /// Whether the simulated segmenter makes a real segmenter's errors.
    pub segmenter_errors: bool,
    /// Friction coefficient the simulated arm judges grasps with.
    pub mu: f32,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            width: 1280,
            height: 720,
            noise: true,
            segmenter_errors: true,
            mu: 0.5,
        }
    }
}

impl Config {
    /// Parses TOML (or JSON when the text starts with `{`).
    pub fn parse(text: &str) -> Result<Config> {
        let trimmed = text.trim_start();
        if trimmed.starts_with('{') {
            serde_json::from_str(text).map_err(|e| Error::Json {
                what: "config".into(),
                reason: e.to_string(),
            })
        } else {
            toml::from_str(text).map_err(|e| Error::Json {
                what: "config".into(),
                reason: e.to_string(),
            })
        }
    }

    /// Reads a config file (TOML, or JSON by its `.json` extension or content).
    pub fn load(path: impl AsRef<Path>) -> Result<Config> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::parse(&text).map_err(|e| match e {
            Error::Json { reason, .. } => Error::Json {
                what: path.display().to_string(),
                reason,
            },
            other => other,
        })
    }

    /// The config as TOML.
    pub fn to_toml(&self) -> Result<String> {
        toml::to_string_pretty(self).map_err(|e| Error::Json {
            what: "config".into(),
            reason: e.to_string(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_round_trips_and_partial_files_work() {
        let c = Config::default();
        let text = c.to_toml().unwrap();
        assert_eq!(Config::parse(&text).unwrap(), c);
        let p = Config::parse("[localizer]\nstrategy = \"box\"\nbox_margin_m = 0.03\n").unwrap();
        assert_eq!(p.localizer.strategy, Strategy::Box);
        assert_eq!(p.detector, DetectorConfig::default());
        assert!(Config::parse("[localizer]\nstrategy = \"magic\"\n").is_err());
        assert!(Config::parse("[localiser]\n").is_err(), "typos are caught");
        let j = Config::parse(r#"{"localizer": {"kernel_size_px": 31}}"#).unwrap();
        assert_eq!(j.localizer.kernel_size_px, 31);
        assert!(
            j.localizer
                .with_strategy(Strategy::Expansion)
                .build()
                .is_ok()
        );
        let even = LocalizerConfig {
            kernel_size_px: 14,
            ..LocalizerConfig::default()
        };
        assert!(even.build().is_err());
    }

    #[test]
    fn the_segmenter_is_wrapped_unless_told_not_to() {
        let sim = || -> Box<dyn PartSegmenter> { Box::new(langgrasp_seg::SimSegmenter::new()) };
        let c = Config::default();
        assert_eq!(
            c.segmenter.wrap(sim()).unwrap().name(),
            "part-by-exclusion(sim)"
        );
        let off = Config::parse("[segmenter]\npart_by_exclusion = false\n").unwrap();
        assert_eq!(off.segmenter.wrap(sim()).unwrap().name(), "sim");
        let margin = Config::parse("[segmenter.exclusion]\nmargin_px = 6.0\n").unwrap();
        assert_eq!(margin.segmenter.exclusion.margin_px, 6.0);
        assert_eq!(margin.segmenter.exclusion.min_area_px, 30);
        let bad = Config::parse("[segmenter.exclusion]\nmin_overlap = 2.0\n").unwrap();
        assert!(bad.segmenter.wrap(sim()).is_err());
    }

    #[test]
    fn the_default_camera_looks_down() {
        let t = CameraConfig::default().camera_to_world().unwrap();
        let forward = t.rotation * langgrasp_core::nalgebra::Vector3::z();
        assert!((forward.z + 1.0).abs() < 1e-6);
    }
}
