//! The embedded default: a simulated world, its camera and arm, and a
//! [`LangGrasp`] pipeline wired to them.
//!
//! ```no_run
//! use langgrasp::{config::Config, session::SimSession};
//! use langgrasp::core::{Dialogue, SceneKind};
//! use langgrasp::sim::SceneSpec;
//!
//! let spec = SceneSpec::with_objects(SceneKind::Table, 7, ["hammer", "mug", "banana", "pen", "apple"]);
//! let session = SimSession::new(&Config::default(), &spec, SimSession::offline_parser())?;
//! let mut dialogue = Dialogue::from_user("I need to drive a nail");
//! let report = session.run(&mut dialogue, &mut |_question| None)?;
//! assert!(report.success());
//! # Ok::<(), langgrasp::core::Error>(())
//! ```

use crate::config::Config;
use langgrasp_core::pipeline::{ExecutionReport, Observer, PlaceTargets};
use langgrasp_core::{
    Dialogue, IntentParser, LangGrasp, PartSegmenter, Plan, Result, SceneContext,
};
use langgrasp_llm::commonsense::CommonsenseParser;
use langgrasp_seg::{ErrorModel, SimSegmenter};
use langgrasp_sim::{NoiseModel, SceneSpec, SimArm, SimCamera, SimWorld};
use std::sync::Arc;

/// A simulated scene with the pipeline wired to it.
pub struct SimSession {
    /// The world (shared by camera and arm).
    pub world: Arc<SimWorld>,
    /// The simulated RealSense.
    pub camera: SimCamera,
    /// The pipeline.
    pub pipeline: LangGrasp,
    /// What the parser is told of the scene.
    pub scene: SceneContext,
}

impl std::fmt::Debug for SimSession {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimSession")
            .field("scene", &self.scene.objects)
            .field("pipeline", &self.pipeline)
            .finish()
    }
}

impl SimSession {
    /// The offline parser (the embedded default).
    pub fn offline_parser() -> Box<dyn IntentParser> {
        Box::new(CommonsenseParser::new())
    }

    /// Builds the world of `spec` and a pipeline over it with `parser`.
    pub fn new(config: &Config, spec: &SceneSpec, parser: Box<dyn IntentParser>) -> Result<Self> {
        Self::with_observer(config, spec, parser, None)
    }

    /// As [`SimSession::new`], reporting every pipeline event to `observer`.
    pub fn with_observer(
        config: &Config,
        spec: &SceneSpec,
        parser: Box<dyn IntentParser>,
        observer: Option<Observer>,
    ) -> Result<Self> {
        let world = Arc::new(SimWorld::from_spec(spec)?.with_gripper(config.gripper)?);
        Self::from_world(config, world, spec.seed, parser, observer)
    }

    /// Wires a pipeline to an existing world; `seed` seeds the simulated
    /// segmenter's errors.
    pub fn from_world(
        config: &Config,
        world: Arc<SimWorld>,
        seed: u64,
        parser: Box<dyn IntentParser>,
        observer: Option<Observer>,
    ) -> Result<Self> {
        let camera = SimCamera::new(world.clone())
            .with_resolution(config.sim.width, config.sim.height)?
            .with_noise(config.sim.noise.then(NoiseModel::default));
        let segmenter: Box<dyn PartSegmenter> = if config.sim.segmenter_errors {
            Box::new(SimSegmenter::with_errors(ErrorModel::typical(), seed)?)
        } else {
            Box::new(SimSegmenter::new())
        };
        let segmenter = config.segmenter.wrap(segmenter)?;
        let places = world.place_targets();
        let mut pipeline_config = config.pipeline.clone();
        pipeline_config.places = PlaceTargets {
            table_m: places.table.into(),
            cabinet_m: places.cabinet.map(Into::into),
            user_m: places.user.into(),
        };
        let mut builder = LangGrasp::builder()
            .parser(parser)
            .segmenter(segmenter)
            .localizer(config.localizer.build()?)
            .detector(config.detector.build(config.gripper)?)
            .gripper(config.gripper)
            .arm(SimArm::new(world.clone()).with_mu(config.sim.mu))
            .config(pipeline_config);
        if let Some(o) = observer {
            builder = builder.observer(o);
        }
        let pipeline = builder.build()?;
        let scene = world.scene_context();
        Ok(SimSession {
            world,
            camera,
            pipeline,
            scene,
        })
    }

    /// Runs the dialogue to a plan (asking `answer` after each question).
    pub fn converse(
        &self,
        dialogue: &mut Dialogue,
        answer: &mut dyn FnMut(&str) -> Option<String>,
    ) -> Result<Plan> {
        self.pipeline.converse(&self.scene, dialogue, answer)
    }

    /// Executes a plan in the world.
    pub fn execute(&self, plan: &Plan) -> Result<ExecutionReport> {
        self.pipeline.execute(plan, &self.scene, &self.camera)
    }

    /// Dialogue, then execution.
    pub fn run(
        &self,
        dialogue: &mut Dialogue,
        answer: &mut dyn FnMut(&str) -> Option<String>,
    ) -> Result<ExecutionReport> {
        let plan = self.converse(dialogue, answer)?;
        self.execute(&plan)
    }
}
