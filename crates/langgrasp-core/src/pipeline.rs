//! The LangGrasp pipeline: dialogue → plan → (segment → localize → detect →
//! arm) per step.
//!
//! ```text
//!   user ─┐                        ┌─ detect:   capture → segment → localize
//!         ▼                        │
//!   IntentParser ── Plan ── validate ── grasp:    … → detect grasps → safety → arm
//!         ▲   (questions)          │
//!         └── answers              ├─ place:    locate destination → safety → arm
//!                                  └─ handover: orient free part to user → safety → arm
//! ```
//!
//! The pipeline never panics; every failure is a [`StepFailure`] typed by
//! [`Stage`], and no pose reaches the arm unless it came from the grasp
//! detector (or was derived from a detected grasp and a validated
//! destination) and passed the [`Workspace`] check.

use crate::arm::{ArmBackend, ArmCommand, ArmFailure, ArmReport, Motion, Workspace};
use crate::camera::RgbdFrame;
use crate::capture::FrameSource;
use crate::catalog::Place;
use crate::detect::{GraspDetector, GraspIntent, GraspPurpose};
use crate::dialogue::{Dialogue, ParserReply, SceneContext};
use crate::error::{Error, Result, Stage};
use crate::grasp::{Grasp, GraspTarget};
use crate::gripper::Gripper;
use crate::intent::IntentParser;
use crate::localize::{Localization, Localizer};
use crate::placing::{HeightMap, PlaceArea, plan_release};
use crate::plan::{Action, Destination, Plan, Step, Target};
use crate::segment::{PartSegmenter, Segment, SegmentQuery};
use nalgebra::{Isometry3, Point2, Point3, Translation3, UnitQuaternion, Vector2, Vector3};
use serde::{Deserialize, Serialize};

/// Where the named places of a plan are, in the world frame (metres).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlaceTargets {
    /// Where items put on the `table` go (a free spot on the table top).
    pub table_m: [f32; 3],
    /// Where items put in the `cabinet` go (a free spot on a shelf), if any.
    pub cabinet_m: Option<[f32; 3]>,
    /// Where the user's hand is for a handover.
    pub user_m: [f32; 3],
}

impl Default for PlaceTargets {
    fn default() -> Self {
        PlaceTargets {
            table_m: [0.35, -0.25, 0.0],
            cabinet_m: None,
            user_m: [0.45, 0.45, 0.25],
        }
    }
}

/// Settings of the pipeline.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PipelineConfig {
    /// Most clarifying questions before giving up.
    pub max_questions: usize,
    /// How many ranked grasps to keep in a step's report.
    pub top_k: usize,
    /// Lift height after a grasp.
    pub lift_m: f32,
    /// Height above a destination surface at which a held item is released.
    pub place_clearance_m: f32,
    /// Speed and force of every motion.
    pub motion: Motion,
    /// The pipeline's own workspace (checked before anything is sent; the
    /// arm checks its own as well).
    pub workspace: Workspace,
    /// Where named places are.
    pub places: PlaceTargets,
    /// Fall back from a part to the whole object when the part is not found.
    pub part_fallback: bool,
    /// Most grasps tried for one grasp step: a grasp the arm reports as
    /// slipped, missed or on the wrong part is retried with the next-ranked
    /// safe grasp (collisions are never retried).
    pub max_grasp_attempts: usize,
    /// When a grasp step names a part that is not in view (a mug's handle
    /// turned away from the camera, or hidden behind its own body), first
    /// pick the whole object up, set it down near where it stood (within
    /// 15 cm) turned a quarter, three eighths or half a turn about the
    /// vertical, whichever the seen space leaves room for, and look again.
    /// Off, or when no turn fits, the step goes on with `part_fallback`.
    /// The same turn is made when the part is in view but the detector
    /// finds no grasp on it as the object lies (a handle seen edge-on, a few
    /// points of it, or a neighbour in the hand's way), or every grasp tried
    /// on it closed without holding it: without it the step would fail
    /// there. At most `max_part_turns` turns a step.
    pub turn_for_hidden_part: bool,
    /// Most turns (see `turn_for_hidden_part`) one grasp step makes: a part
    /// in view after a turn but still not graspable, or not held, gets
    /// another look after a further one (a part still not in view after a
    /// turn is not turned again: the whole object is grasped). Each turn
    /// for a part in view only follows a failure that would otherwise end
    /// the step. 0 turns nothing.
    pub max_part_turns: usize,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        PipelineConfig {
            max_questions: 3,
            top_k: 5,
            lift_m: 0.10,
            place_clearance_m: 0.02,
            motion: Motion::default(),
            workspace: Workspace::default(),
            places: PlaceTargets::default(),
            part_fallback: true,
            max_grasp_attempts: 3,
            turn_for_hidden_part: true,
            max_part_turns: 2,
        }
    }
}

/// Why the pipeline turned an object before grasping it by a part (see
/// [`PipelineConfig::turn_for_hidden_part`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum TurnReason {
    /// The part was not in view: only the rest of the object was found.
    PartNotInView,
    /// The part was in view, but the detector found no collision-free grasp
    /// on it as the object lay (too little of it seen, or the hand had no
    /// room there).
    NoGraspOnPart,
    /// Grasps on the part were tried and none held it: each slipped,
    /// closed on nothing or on another part.
    NotHeldOnPart,
}

/// Something the pipeline did, for progress displays and logs.
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum PipelineEvent {
    /// The parser asked a question.
    Question(String),
    /// The user answered.
    Answer(String),
    /// The parser declined.
    Declined(String),
    /// A validated plan.
    Plan(Plan),
    /// A step started.
    StepStarted {
        /// Step number.
        step: u32,
        /// Its action.
        action: Action,
        /// Its target.
        target: Target,
    },
    /// Segmentation found instances.
    Segmented {
        /// Step number.
        step: u32,
        /// Instances found.
        instances: usize,
        /// Whether the mask is the whole object instead of the part.
        part_fallback: bool,
    },
    /// Localization produced a region.
    Localized {
        /// Step number.
        step: u32,
        /// Region points.
        region_points: usize,
        /// Context points.
        context_points: usize,
    },
    /// Grasp detection finished.
    GraspsDetected {
        /// Step number.
        step: u32,
        /// Grasps found.
        count: usize,
    },
    /// The part asked for was not in view, or could not be held as the
    /// object lay (see [`TurnReason`]): the object was picked up and set
    /// down turned about the vertical, to look at it again.
    TurnedForPart {
        /// Step number.
        step: u32,
        /// The object turned.
        object: String,
        /// The part looked for.
        part: String,
        /// The turn, degrees counter-clockwise seen from above.
        yaw_deg: f32,
        /// Why it was turned.
        why: TurnReason,
    },
    /// A command is being sent to the arm.
    ArmCommand {
        /// Step number.
        step: u32,
        /// The command's name.
        command: &'static str,
    },
    /// A step finished.
    StepFinished {
        /// Step number.
        step: u32,
        /// Whether it succeeded.
        ok: bool,
    },
}

/// What the pipeline localized for a step.
#[derive(Debug, Clone)]
pub struct Detection {
    /// The chosen instance mask.
    pub segment: Segment,
    /// Region and context clouds (camera frame).
    pub localization: Localization,
    /// The frame it was found in.
    pub frame: RgbdFrame,
}

/// What a step produced.
#[derive(Debug, Clone, Default)]
pub struct StepResult {
    /// The detection (detect and grasp steps; place steps into a container).
    pub detection: Option<Detection>,
    /// The executed grasp, camera frame (grasp steps).
    pub grasp: Option<Grasp>,
    /// The top-k ranked grasps, camera frame (the executed one first).
    pub alternatives: Vec<Grasp>,
    /// The world-frame pose sent to the arm (grasp centre for grasps,
    /// release pose for place / handover).
    pub arm_pose: Option<Isometry3<f32>>,
    /// The arm's report.
    pub arm: Option<ArmReport>,
}

/// Why a step failed.
#[derive(Debug)]
pub struct StepFailure {
    /// Which stage.
    pub stage: Stage,
    /// The error.
    pub error: Error,
    /// What the step had localized before it failed (a grasp the arm could
    /// not hold), for pictures of the failure; `None` when it failed
    /// before (or without) looking.
    pub detection: Option<Box<Detection>>,
    /// The grasps it had ranked, best first (the executed ones among them).
    pub grasps: Vec<Grasp>,
    /// The world-frame pose sent (or about to be sent) to the arm when the
    /// arm or the safety check refused it: the release pose of a place or
    /// handover, for pictures of the failure (boxed: a failure stays small).
    pub arm_pose: Option<Box<Isometry3<f32>>>,
}

impl std::fmt::Display for StepFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.stage, self.error)
    }
}

/// The outcome of one step.
#[derive(Debug)]
#[non_exhaustive]
pub enum StepOutcome {
    /// It succeeded.
    Done(Box<StepResult>),
    /// It failed; later steps are skipped.
    Failed(StepFailure),
    /// Not run because an earlier step failed.
    Skipped,
}

/// One step's report.
#[derive(Debug)]
pub struct StepReport {
    /// The plan step.
    pub step: Step,
    /// What happened.
    pub outcome: StepOutcome,
}

impl StepReport {
    /// The result, if the step succeeded.
    pub fn result(&self) -> Option<&StepResult> {
        match &self.outcome {
            StepOutcome::Done(r) => Some(r),
            _ => None,
        }
    }
    /// The failure, if the step failed.
    pub fn failure(&self) -> Option<&StepFailure> {
        match &self.outcome {
            StepOutcome::Failed(f) => Some(f),
            _ => None,
        }
    }
}

/// The report of executing a plan.
#[derive(Debug)]
pub struct ExecutionReport {
    /// The plan executed.
    pub plan: Plan,
    /// One report per plan step, in order.
    pub steps: Vec<StepReport>,
}

impl ExecutionReport {
    /// Whether every step succeeded.
    pub fn success(&self) -> bool {
        self.steps
            .iter()
            .all(|s| matches!(s.outcome, StepOutcome::Done(_)))
    }
    /// The first failure.
    pub fn first_failure(&self) -> Option<(&Step, &StepFailure)> {
        self.steps
            .iter()
            .find_map(|s| s.failure().map(|f| (&s.step, f)))
    }
}

/// A callback for every [`PipelineEvent`].
pub type Observer = Box<dyn Fn(&PipelineEvent) + Send + Sync>;

/// The composed pipeline. Build it with [`LangGrasp::builder`].
pub struct LangGrasp {
    parser: Box<dyn IntentParser>,
    segmenter: Box<dyn PartSegmenter>,
    localizer: Box<dyn Localizer>,
    detector: Box<dyn GraspDetector>,
    arm: Box<dyn ArmBackend>,
    config: PipelineConfig,
    gripper: Gripper,
    observer: Option<Observer>,
    /// Where this run's place steps left items (the camera may not see
    /// them there, a table spot off to the side of a cabinet).
    placed: std::sync::Mutex<Vec<PlacedItem>>,
}

/// An item this run put down: its footprint and top (world frame).
#[derive(Debug, Clone)]
struct PlacedItem {
    object: String,
    footprint: Vec<Point2<f32>>,
    top_z: f32,
}

impl std::fmt::Debug for LangGrasp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("LangGrasp")
            .field("parser", &self.parser.name())
            .field("segmenter", &self.segmenter.name())
            .field("localizer", &self.localizer.name())
            .field("detector", &self.detector.name())
            .field("arm", &self.arm.name())
            .field("config", &self.config)
            .finish()
    }
}

/// Builder of [`LangGrasp`]; every component is required.
#[derive(Default)]
pub struct LangGraspBuilder {
    parser: Option<Box<dyn IntentParser>>,
    segmenter: Option<Box<dyn PartSegmenter>>,
    localizer: Option<Box<dyn Localizer>>,
    detector: Option<Box<dyn GraspDetector>>,
    arm: Option<Box<dyn ArmBackend>>,
    config: PipelineConfig,
    gripper: Gripper,
    observer: Option<Observer>,
}

impl LangGraspBuilder {
    /// The gripper's geometry (default [`Gripper::default`]): the pipeline
    /// uses it to keep the gripper clear of what is above a grasp when
    /// lifting, and of what is under a release.
    pub fn gripper(mut self, g: Gripper) -> Self {
        self.gripper = g;
        self
    }
    /// The intent parser.
    pub fn parser(mut self, p: impl IntentParser + 'static) -> Self {
        self.parser = Some(Box::new(p));
        self
    }
    /// The part segmenter.
    pub fn segmenter(mut self, s: impl PartSegmenter + 'static) -> Self {
        self.segmenter = Some(Box::new(s));
        self
    }
    /// The localizer.
    pub fn localizer(mut self, l: impl Localizer + 'static) -> Self {
        self.localizer = Some(Box::new(l));
        self
    }
    /// The grasp detector.
    pub fn detector(mut self, d: impl GraspDetector + 'static) -> Self {
        self.detector = Some(Box::new(d));
        self
    }
    /// The arm.
    pub fn arm(mut self, a: impl ArmBackend + 'static) -> Self {
        self.arm = Some(Box::new(a));
        self
    }
    /// The settings.
    pub fn config(mut self, c: PipelineConfig) -> Self {
        self.config = c;
        self
    }
    /// A callback for every [`PipelineEvent`].
    pub fn observer(mut self, f: impl Fn(&PipelineEvent) + Send + Sync + 'static) -> Self {
        self.observer = Some(Box::new(f));
        self
    }
    /// Builds the pipeline; fails when a component is missing or the
    /// workspace is malformed.
    pub fn build(self) -> Result<LangGrasp> {
        self.config.workspace.validate()?;
        Ok(LangGrasp {
            parser: self
                .parser
                .ok_or(Error::MissingComponent("intent parser"))?,
            segmenter: self.segmenter.ok_or(Error::MissingComponent("segmenter"))?,
            localizer: self.localizer.ok_or(Error::MissingComponent("localizer"))?,
            detector: self
                .detector
                .ok_or(Error::MissingComponent("grasp detector"))?,
            arm: self.arm.ok_or(Error::MissingComponent("arm"))?,
            config: self.config,
            gripper: self.gripper,
            observer: self.observer,
            placed: std::sync::Mutex::default(),
        })
    }
}

/// What the gripper holds between steps.
#[derive(Debug, Clone)]
struct Held {
    object: String,
    /// World-frame grasp.
    grasp_world: Grasp,
    /// World-frame centroid of the whole object when grasped.
    object_centroid_world: Point3<f32>,
    /// Height of the object's centroid above its lowest point.
    centroid_height_m: f32,
    /// What was seen of the object's shape, for choosing a free release spot.
    shape: Option<crate::placing::ItemShape>,
}

/// What a grasp is for: the part the arm is told it is meant for (`None`:
/// anywhere on the object), the step after it, and optionally which of the
/// safe grasps may be tried, judged by how they would hold the item.
struct Aim<'a> {
    part: Option<String>,
    purpose: GraspPurpose,
    only: Option<&'a dyn Fn(&Held) -> bool>,
}

/// Whether a grasp step that failed as `f` could go on after turning the
/// object: no grasp found on the part, or every grasp tried on it closed
/// without holding it (what a gripper's width feedback shows).
fn turn_reason(f: &StepFailure) -> Option<TurnReason> {
    match (&f.stage, &f.error) {
        (Stage::Detect, Error::NoGrasp { .. }) => Some(TurnReason::NoGraspOnPart),
        (
            Stage::Arm,
            Error::ArmFailed {
                failure:
                    ArmFailure::Slipped | ArmFailure::MissedTarget | ArmFailure::WrongPart { .. },
                ..
            },
        ) => Some(TurnReason::NotHeldOnPart),
        _ => None,
    }
}

fn fail(stage: Stage, error: Error) -> StepFailure {
    StepFailure {
        stage,
        error,
        detection: None,
        grasps: Vec::new(),
        arm_pose: None,
    }
}

impl LangGrasp {
    /// Starts a builder.
    pub fn builder() -> LangGraspBuilder {
        LangGraspBuilder::default()
    }

    /// The settings.
    pub fn config(&self) -> &PipelineConfig {
        &self.config
    }

    fn emit(&self, e: PipelineEvent) {
        if let Some(o) = &self.observer {
            o(&e);
        }
    }

    /// Runs the dialogue until the parser gives a valid plan: after each
    /// question, `answer` is asked for the user's reply (`None` = no answer).
    /// The dialogue is extended with every turn. Declines and unanswered
    /// questions are errors; so is a plan that fails validation.
    pub fn converse(
        &self,
        scene: &SceneContext,
        dialogue: &mut Dialogue,
        answer: &mut dyn FnMut(&str) -> Option<String>,
    ) -> Result<Plan> {
        let mut questions = 0usize;
        loop {
            let reply = self.parser.parse(scene, dialogue)?;
            dialogue.push_reply(&reply);
            match reply {
                ParserReply::Plan(plan) => {
                    plan.validate(&scene.objects, scene.kind)?;
                    self.emit(PipelineEvent::Plan(plan.clone()));
                    return Ok(plan);
                }
                ParserReply::Question(q) => {
                    self.emit(PipelineEvent::Question(q.clone()));
                    questions += 1;
                    if questions > self.config.max_questions {
                        return Err(Error::TooManyQuestions { rounds: questions });
                    }
                    match answer(&q) {
                        Some(a) if !a.trim().is_empty() => {
                            self.emit(PipelineEvent::Answer(a.clone()));
                            dialogue.push_user(a);
                        }
                        _ => return Err(Error::Unanswered { question: q }),
                    }
                }
                ParserReply::Decline(m) => {
                    self.emit(PipelineEvent::Declined(m.clone()));
                    return Err(Error::Declined { reason: m });
                }
            }
        }
    }

    /// Validates `plan` against `scene` and executes it step by step,
    /// capturing a new frame from `camera` whenever a step looks at the
    /// scene. Stops at the first failed step (the rest are `Skipped`); a
    /// plan that fails validation executes nothing.
    pub fn execute(
        &self,
        plan: &Plan,
        scene: &SceneContext,
        camera: &dyn FrameSource,
    ) -> Result<ExecutionReport> {
        plan.validate(&scene.objects, scene.kind)?;
        let mut reports = Vec::with_capacity(plan.steps.len());
        let mut held: Option<Held> = None;
        self.placed_items().clear();
        let mut failed = false;
        for (i, step) in plan.steps.iter().enumerate() {
            if failed {
                reports.push(StepReport {
                    step: step.clone(),
                    outcome: StepOutcome::Skipped,
                });
                continue;
            }
            self.emit(PipelineEvent::StepStarted {
                step: step.step,
                action: step.action,
                target: step.target.clone(),
            });
            let next = plan.steps[i + 1..]
                .iter()
                .find(|s| s.action != Action::Detect);
            let outcome = match self.run_step(step, next, camera, &mut held) {
                Ok(r) => StepOutcome::Done(Box::new(r)),
                Err(f) => {
                    failed = true;
                    if f.stage == Stage::Arm {
                        // Leave the arm still and safe after a failed motion.
                        let _ = self.arm.stop();
                    }
                    StepOutcome::Failed(f)
                }
            };
            self.emit(PipelineEvent::StepFinished {
                step: step.step,
                ok: matches!(outcome, StepOutcome::Done(_)),
            });
            reports.push(StepReport {
                step: step.clone(),
                outcome,
            });
        }
        Ok(ExecutionReport {
            plan: plan.clone(),
            steps: reports,
        })
    }

    /// [`converse`](Self::converse) then [`execute`](Self::execute).
    pub fn run(
        &self,
        scene: &SceneContext,
        dialogue: &mut Dialogue,
        answer: &mut dyn FnMut(&str) -> Option<String>,
        camera: &dyn FrameSource,
    ) -> Result<ExecutionReport> {
        let plan = self.converse(scene, dialogue, answer)?;
        self.execute(&plan, scene, camera)
    }

    fn run_step(
        &self,
        step: &Step,
        next: Option<&Step>,
        camera: &dyn FrameSource,
        held: &mut Option<Held>,
    ) -> std::result::Result<StepResult, StepFailure> {
        match step.action {
            Action::Detect => {
                let frame = camera.capture().map_err(|e| fail(Stage::Capture, e))?;
                let det = self.locate(step.step, &frame, &step.target)?;
                Ok(StepResult {
                    detection: Some(det),
                    ..Default::default()
                })
            }
            Action::Grasp => self.grasp_step(step, next, camera, held),
            Action::Place | Action::Handover => self.release_step(step, camera, held),
        }
    }

    /// Segments (with part fallback) and localizes a target in `frame`.
    fn locate(
        &self,
        step: u32,
        frame: &RgbdFrame,
        target: &Target,
    ) -> std::result::Result<Detection, StepFailure> {
        let query = SegmentQuery {
            object: target.object.clone(),
            part: target.part.clone(),
            attributes: target.attributes.clone().unwrap_or_default(),
        };
        let mut segments = self
            .segmenter
            .segment(frame, &query)
            .map_err(|e| fail(Stage::Segment, e))?;
        let mut fallback = false;
        if segments.is_empty() && query.part.is_some() && self.config.part_fallback {
            segments = self
                .segmenter
                .segment(frame, &query.whole_object())
                .map_err(|e| fail(Stage::Segment, e))?;
            fallback = true;
        }
        let count = segments.len();
        let Some(mut segment) = segments.into_iter().find(|s| !s.mask.is_empty()) else {
            return Err(fail(
                Stage::Segment,
                Error::NotInView {
                    object: target.object.clone(),
                    part: target.part.clone(),
                },
            ));
        };
        segment.part_fallback |= fallback;
        self.emit(PipelineEvent::Segmented {
            step,
            instances: count,
            part_fallback: segment.part_fallback,
        });
        let localization = self
            .localizer
            .localize(frame, &segment.mask)
            .map_err(|e| fail(Stage::Localize, e))?;
        self.emit(PipelineEvent::Localized {
            step,
            region_points: localization.region.len(),
            context_points: localization.context_cloud().len(),
        });
        if localization.region.is_empty() || localization.target_len() == 0 {
            return Err(fail(
                Stage::Localize,
                Error::EmptyRegion {
                    object: target.object.clone(),
                    reason: "no valid depth inside the mask".into(),
                },
            ));
        }
        Ok(Detection {
            segment,
            localization,
            frame: frame.clone(),
        })
    }

    fn grasp_step(
        &self,
        step: &Step,
        next: Option<&Step>,
        camera: &dyn FrameSource,
        held: &mut Option<Held>,
    ) -> std::result::Result<StepResult, StepFailure> {
        let mut frame = camera.capture().map_err(|e| fail(Stage::Capture, e))?;
        let mut det = self.locate(step.step, &frame, &step.target)?;
        let may_turn = step.target.part.is_some()
            && self.config.turn_for_hidden_part
            && self.config.max_part_turns > 0;
        let mut turns = 0usize;
        if may_turn
            && det.segment.part_fallback
            && self.turn_for_part(step, &frame, &det, held, TurnReason::PartNotInView)?
        {
            // a fresh look at the turned object (if the part is still not in
            // view, the whole object is grasped)
            turns += 1;
            frame = camera.capture().map_err(|e| fail(Stage::Capture, e))?;
            det = self.locate(step.step, &frame, &step.target)?;
        }
        let purpose = match next.map(|s| s.action) {
            Some(Action::Handover) => GraspPurpose::Handover,
            Some(Action::Place) => GraspPurpose::Place,
            _ => GraspPurpose::Pick,
        };
        let aim = || Aim {
            part: step.target.part.clone(),
            purpose,
            only: None,
        };
        let grasped = loop {
            let found_part = !det.segment.part_fallback;
            let result = self.grasp_seen(step, aim(), frame, det, held);
            // the part in view but no grasp on it as the object lies, or
            // none that held: the whole object turned, and a fresh look
            let retry = match &result {
                Err(f) if may_turn && turns < self.config.max_part_turns && found_part => {
                    turn_reason(f)
                }
                _ => None,
            };
            let (why, f) = match (retry, result) {
                (Some(why), Err(f)) => (why, f),
                (_, other) => break other,
            };
            let Some(seen) = f.detection.as_deref() else {
                return Err(f);
            };
            let whole = Target {
                part: None,
                ..step.target.clone()
            };
            // (after grasps that closed on the item, a fresh look: they may
            // have nudged it)
            let seen_frame = match why {
                TurnReason::NoGraspOnPart => seen.frame.clone(),
                _ => camera.capture().map_err(|e| fail(Stage::Capture, e))?,
            };
            let Ok(whole_det) = self.locate(step.step, &seen_frame, &whole) else {
                return Err(f);
            };
            if !self.turn_for_part(step, &seen_frame, &whole_det, held, why)? {
                return Err(f);
            }
            turns += 1;
            frame = camera.capture().map_err(|e| fail(Stage::Capture, e))?;
            det = self.locate(step.step, &frame, &step.target)?;
        };
        grasped?.ok_or_else(|| {
            fail(
                Stage::Detect,
                Error::NoGrasp {
                    reason: "no grasp was tried".into(),
                },
            )
        })
    }

    /// Detects grasps on what `det` found in `frame`, executes the best safe
    /// one as `aim` says (retrying the next ones after a slip) and holds the
    /// item. `Ok(None)`, with nothing sent to the arm, when `aim.only`
    /// accepts none of the safe grasps.
    fn grasp_seen(
        &self,
        step: &Step,
        aim: Aim<'_>,
        frame: RgbdFrame,
        det: Detection,
        held: &mut Option<Held>,
    ) -> std::result::Result<Option<StepResult>, StepFailure> {
        let Aim {
            part,
            purpose,
            only,
        } = aim;
        let cam_to_world = frame.camera_to_world;
        let world_to_cam = cam_to_world.inverse();
        let user = Point3::from(self.config.places.user_m);
        let intent = GraspIntent {
            object: step.target.object.clone(),
            part: if det.segment.part_fallback {
                None
            } else {
                step.target.part.clone()
            },
            purpose,
            up: frame.up_in_camera(),
            camera_position: Point3::origin(),
            user_position: Some(world_to_cam * user),
        };
        // a failure from here on carries what was seen and ranked
        let seen = |f: StepFailure, ranked: &[Grasp]| StepFailure {
            detection: Some(Box::new(det.clone())),
            grasps: ranked.to_vec(),
            ..f
        };
        let mut grasps = self
            .detector
            .detect(&det.localization, &intent)
            .map_err(|e| seen(fail(Stage::Detect, e), &[]))?;
        self.emit(PipelineEvent::GraspsDetected {
            step: step.step,
            count: grasps.len(),
        });
        if grasps.is_empty() {
            let mut reason = format!("no collision-free grasp on '{}'", step.target.object);
            if let Some(why) = self.detector.explain_empty(&det.localization, &intent) {
                reason.push_str(&format!(" ({why})"));
            }
            return Err(seen(fail(Stage::Detect, Error::NoGrasp { reason }), &[]));
        }
        let target = GraspTarget {
            object: step.target.object.clone(),
            part,
        };
        for g in &mut grasps {
            g.target = Some(target.clone());
        }
        // Remember the whole object's extent for placing / handing over.
        let (centroid_world, centroid_height_m, shape) =
            self.object_extent(&frame, &step.target, &det);
        // The first ranked grasp that passes the safety layer is executed.
        let arm_ws = self.arm.workspace();
        let mut first_violation = None;
        let mut safe = Vec::new();
        for (i, g) in grasps.iter().enumerate() {
            let gw = g.transformed(&cam_to_world);
            let lift_m = self.free_lift(&frame, &gw, shape.as_ref());
            let cmd = ArmCommand::Grasp {
                grasp: gw.clone(),
                lift_m,
                motion: self.config.motion,
            };
            match self
                .config
                .workspace
                .check_command(&cmd)
                .and_then(|_| arm_ws.check_command(&cmd))
            {
                Ok(()) => safe.push((i, gw, cmd)),
                Err(v) => {
                    first_violation.get_or_insert(v);
                }
            }
        }
        if safe.is_empty() {
            let v = first_violation
                .map(Error::Safety)
                .unwrap_or(Error::NoGrasp {
                    reason: "no grasp passed the safety check".into(),
                });
            return Err(seen(fail(Stage::Safety, v), &grasps));
        }
        // Execute the best safe grasp; a grasp that closed without holding
        // the item (slipped, missed, wrong part: what a gripper's width
        // feedback shows) is retried with the next one. Collisions are not.
        let attempts = self.config.max_grasp_attempts.max(1);
        let holding = |gw: &Grasp| Held {
            object: step.target.object.clone(),
            grasp_world: gw.clone(),
            object_centroid_world: centroid_world,
            centroid_height_m,
            shape: shape.clone(),
        };
        let tried: Vec<_> = safe
            .into_iter()
            .filter(|(_, gw, _)| only.is_none_or(|ok| ok(&holding(gw))))
            .take(attempts)
            .collect();
        if tried.is_empty() {
            return Ok(None);
        }
        let mut last_failure = None;
        let mut executed = None;
        for (i, gw, cmd) in tried {
            self.emit(PipelineEvent::ArmCommand {
                step: step.step,
                command: cmd.name(),
            });
            match self.arm.execute(&cmd) {
                Ok(report) => {
                    executed = Some((i, gw, report));
                    break;
                }
                Err(Error::ArmFailed {
                    action,
                    failure:
                        failure @ (ArmFailure::Slipped
                        | ArmFailure::MissedTarget
                        | ArmFailure::WrongPart { .. }),
                }) => {
                    last_failure = Some(Error::ArmFailed { action, failure });
                }
                Err(e @ Error::Safety(_)) => return Err(seen(fail(Stage::Safety, e), &grasps)),
                Err(e) => return Err(seen(fail(Stage::Arm, e), &grasps)),
            }
        }
        let Some((idx, grasp_world, report)) = executed else {
            let e = last_failure.unwrap_or(Error::NoGrasp {
                reason: "no grasp attempt was made".into(),
            });
            return Err(seen(fail(Stage::Arm, e), &grasps));
        };
        // picked up again: no longer where this run put it
        self.placed_items()
            .retain(|p| p.object != step.target.object);
        *held = Some(holding(&grasp_world));
        let chosen_grasp = grasps[idx].clone();
        let mut alternatives = vec![chosen_grasp.clone()];
        alternatives.extend(
            grasps
                .into_iter()
                .enumerate()
                .filter(|(i, _)| *i != idx)
                .map(|(_, g)| g)
                .take(self.config.top_k.saturating_sub(1)),
        );
        Ok(Some(StepResult {
            detection: Some(det),
            grasp: Some(chosen_grasp),
            alternatives,
            arm_pose: Some(grasp_world.pose),
            arm: Some(report),
        }))
    }

    /// The part asked for in `step` cannot be grasped as the object lies in
    /// `frame` (`why`: not in view, no grasp on it, or none that held), where
    /// `det` found the whole object: picks the object up and sets it down near
    /// where it stood, turned about the vertical through its centre by one of
    /// [`TURN_YAWS`](crate::placing::TURN_YAWS) (the item and the gripper
    /// kept above what is seen around it, the item allowed to shift by
    /// [`TURN_SHIFT_M`]). Only grasps with which a turn fits are tried, so
    /// nothing moves when none does. `true` when the object was moved (the
    /// frame is then out of date); a failed grasp or release fails the step.
    fn turn_for_part(
        &self,
        step: &Step,
        frame: &RgbdFrame,
        det: &Detection,
        held: &mut Option<Held>,
        why: TurnReason,
    ) -> std::result::Result<bool, StepFailure> {
        let mut whole = det.clone();
        whole.segment.part_fallback = true;
        let (_, _, shape) = self.object_extent(frame, &step.target, &whole);
        let Some(shape) = shape else {
            return Ok(false);
        };
        // the space seen around the item, less the item itself
        let mut around = frame.clone();
        erase_item(&mut around, &shape);
        // the part not in view is behind what was seen, within the item's
        // catalogue length: it swings round with the turn
        let eye = frame.camera_to_world.translation.vector.xy();
        let length_m =
            crate::catalog::object(&step.target.object).map(|o| o.size_m[0].max(o.size_m[1]));
        let reaching = match ((shape.centre.coords - eye).try_normalize(1e-6), length_m) {
            (Some(away), Some(l)) => shape.clone().hidden_behind(away, l),
            _ => shape.clone(),
        };
        let spot = Point3::new(shape.centre.x, shape.centre.y, shape.bottom_z);
        let area = PlaceArea::around(&spot, TURN_SHIFT_M)
            .on_surface(SURFACE_MAX_RISE_M)
            .turned_by(&crate::placing::TURN_YAWS);
        // (one map for every grasp tried: it depends on the item alone)
        let map = release_map(
            &reaching,
            &around,
            &area,
            &self.placed_items(),
            Some(&shape),
        );
        let turn_of = |h: &Held| {
            plan_release_in(
                h,
                &reaching,
                &map,
                &area,
                self.config.place_clearance_m,
                &self.gripper,
            )
        };
        // only grasps a turn fits with are tried (anywhere on the item:
        // this grasp only moves it)
        let fits = |h: &Held| turn_of(h).is_some();
        let aim = Aim {
            part: None,
            purpose: GraspPurpose::Place,
            only: Some(&fits),
        };
        let grasped = self.grasp_seen(step, aim, frame.clone(), whole, held)?;
        let (Some(_), Some(h)) = (grasped, held.clone()) else {
            return Ok(false);
        };
        // (the grasp held is one a turn fits with; should the plan come out
        // otherwise, the item goes back where it stood)
        let planned = turn_of(&h);
        let clearance = Translation3::new(0.0, 0.0, self.config.place_clearance_m);
        let pose = planned.unwrap_or(clearance * h.grasp_world.pose);
        let cmd = ArmCommand::Place {
            pose,
            depth_m: h.grasp_world.depth_m,
            motion: self.config.motion,
        };
        self.config
            .workspace
            .check_command(&cmd)
            .and_then(|_| self.arm.workspace().check_command(&cmd))
            .map_err(|v| fail(Stage::Safety, Error::Safety(v)))?;
        self.emit(PipelineEvent::ArmCommand {
            step: step.step,
            command: cmd.name(),
        });
        self.arm.execute(&cmd).map_err(|e| match e {
            Error::Safety(_) => fail(Stage::Safety, e),
            other => fail(Stage::Arm, other),
        })?;
        *held = None;
        if planned.is_some() {
            let turn = pose.rotation * h.grasp_world.pose.rotation.inverse();
            self.emit(PipelineEvent::TurnedForPart {
                step: step.step,
                object: step.target.object.clone(),
                part: step.target.part.clone().unwrap_or_default(),
                yaw_deg: turn.euler_angles().2.to_degrees(),
                why,
            });
        }
        Ok(true)
    }

    /// How far to lift after grasp `gw` (world frame): `lift_m`, or less
    /// when the space above the item and the gripper was not seen free (a
    /// shelf over it; see [`crate::placing::free_lift_m`]), but at least
    /// [`MIN_LIFT_M`].
    fn free_lift(
        &self,
        frame: &RgbdFrame,
        gw: &Grasp,
        shape: Option<&crate::placing::ItemShape>,
    ) -> f32 {
        let b = self
            .gripper
            .boxes(gw.width_m.min(self.gripper.max_opening_m), gw.depth_m);
        let (mut lo, mut hi) = (
            Vector2::repeat(f32::INFINITY),
            Vector2::repeat(f32::NEG_INFINITY),
        );
        let mut top = f32::NEG_INFINITY;
        for bx in [b.left_finger, b.right_finger, b.palm] {
            for sx in [-1.0f32, 1.0] {
                for sy in [-1.0f32, 1.0] {
                    for sz in [-1.0f32, 1.0] {
                        let c = bx.center
                            + Vector3::new(
                                sx * bx.half_extents.x,
                                sy * bx.half_extents.y,
                                sz * bx.half_extents.z,
                            );
                        let w = gw.pose * c;
                        lo = lo.inf(&w.xy().coords);
                        hi = hi.sup(&w.xy().coords);
                        top = top.max(w.z);
                    }
                }
            }
        }
        if let Some(s) = shape {
            for p in &s.footprint {
                lo = lo.inf(&p.coords);
                hi = hi.sup(&p.coords);
            }
            top = top.max(s.top_z);
        }
        let free = crate::placing::free_lift_m(
            frame,
            lo.into(),
            hi.into(),
            top,
            self.config.lift_m,
            LIFT_MARGIN_M,
        );
        // At least enough to take the item off what it stands on.
        free.max(MIN_LIFT_M.min(self.config.lift_m))
    }

    /// World centroid of the whole object, its height above the surface it
    /// stands on, and its seen shape (from the part's region when the whole
    /// object is not found).
    fn object_extent(
        &self,
        frame: &RgbdFrame,
        target: &Target,
        det: &Detection,
    ) -> (Point3<f32>, f32, Option<crate::placing::ItemShape>) {
        let cam_to_world = &frame.camera_to_world;
        let whole = if target.part.is_some() && !det.segment.part_fallback {
            self.segmenter
                .segment(frame, &SegmentQuery::object(target.object.clone()))
                .ok()
                .and_then(|s| s.into_iter().find(|s| !s.mask.is_empty()))
                .and_then(|s| self.localizer.localize(frame, &s.mask).ok())
        } else {
            None
        };
        let loc = whole.as_ref().unwrap_or(&det.localization);
        let pts = target_points_world(loc, cam_to_world);
        if pts.is_empty() {
            return (Point3::from(cam_to_world.translation.vector), 0.0, None);
        }
        let n = pts.len() as f32;
        let c = Point3::from(pts.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / n);
        let min_z = pts.iter().map(|p| p.z).fold(f32::INFINITY, f32::min);
        let support_z = support_height(loc, &pts, cam_to_world);
        let bottom = support_z.map_or(min_z, |s| s.min(min_z));
        // a long item seen shorter than it is (an end hidden, a part missed)
        // is taken to go on at both ends
        // (its longest typical dimension: a water bottle's is its height,
        // its length once it lies down)
        let entry = crate::catalog::object(&target.object);
        let length_m = entry.map(|o| o.size_m.iter().copied().fold(0.0f32, f32::max));
        // (at the end the camera saw stop, it does not: only ends out of
        // view go on)
        let shape =
            crate::placing::ItemShape::from_points(&pts, support_z).map(|s| match length_m {
                Some(l) => {
                    let z = 0.5 * (s.bottom_z + s.top_z);
                    s.reaching_where(l, |end, out| {
                        hidden_beyond(frame, &Point3::new(end.x, end.y, z), &out)
                    })
                }
                None => s,
            });
        // the camera saw the item's near side: it goes on behind what was
        // seen, away from the camera, to at least its catalogue width (an
        // apple's back half, set down against a basket's far wall)
        let width_m = entry.map(|o| o.size_m[0].min(o.size_m[1]));
        let eye = cam_to_world.translation.vector.xy();
        let shape = shape.map(
            |s| match (width_m, (s.centre.coords - eye).try_normalize(1e-6)) {
                (Some(w), Some(away)) => s.hidden_behind(away, w),
                _ => s,
            },
        );
        (c, (c.z - bottom).max(0.0), shape)
    }

    /// The first handover pose, from the usual one toward the user, at
    /// which the held item's footprint and the gripper are above everything
    /// seen in `frame` (and this run's placed items) by
    /// [`HANDOVER_CLEARANCE_M`], else the one with the most room; `None`
    /// without a shape or a finite gap anywhere.
    fn clear_handover_pose(
        &self,
        h: &Held,
        frame: &RgbdFrame,
        user: &Point3<f32>,
    ) -> Option<Isometry3<f32>> {
        let shape = h.shape.as_ref()?;
        let g = &h.grasp_world;
        let hand = gripper_samples(&self.gripper, g);
        let steps = ((HANDOVER_STANDOFF_M - HANDOVER_MIN_STANDOFF_M) / HANDOVER_STANDOFF_STEP_M)
            .round() as usize;
        let candidates: Vec<Isometry3<f32>> = (0..=steps)
            .map(|i| {
                handover_pose(
                    h,
                    user,
                    HANDOVER_STANDOFF_M - i as f32 * HANDOVER_STANDOFF_STEP_M,
                )
            })
            .collect();
        let reach = shape
            .footprint
            .iter()
            .map(|p| (p - g.center().xy()).norm())
            .fold(0.0f32, f32::max)
            + self.gripper.max_opening_m;
        let (lo, hi) = crate::placing::xy_bounds(
            candidates
                .iter()
                .map(|c| Point2::from(c.translation.vector.xy())),
        );
        let (lo, hi) = (
            Point2::from(lo) - Vector2::repeat(reach),
            Point2::from(hi) + Vector2::repeat(reach),
        );
        let floor = shape.bottom_z.min(user.z) - 0.05;
        let mut map = HeightMap::from_frame(frame, lo, hi, floor, user.z + 1.0, PLACE_CELL_M);
        map.fill_unseen(HANDOVER_BLIND_CELLS);
        // what the camera did not see of the item itself
        map.dilate(HANDOVER_MARGIN_CELLS);
        stamp_placed(&mut map, &self.placed_items());
        // the least gap between the item or the gripper and what is under
        // them; the first candidate with the clearance wins, else the
        // roomiest
        let gap = |pose: &Isometry3<f32>| {
            let moved = pose * g.pose.inverse();
            let item = shape.moved_footprint(&moved).map(|q| q.z - map.at(&q.xy()));
            let grip = hand.iter().map(|q| {
                let w = pose * q;
                w.z - map.at(&w.xy())
            });
            item.chain(grip).fold(f32::INFINITY, f32::min)
        };
        let gaps: Vec<f32> = candidates.iter().map(gap).collect();
        let pick = gaps
            .iter()
            .position(|d| *d >= HANDOVER_CLEARANCE_M)
            .or_else(|| {
                (0..gaps.len())
                    .filter(|&i| gaps[i].is_finite())
                    .max_by(|&a, &b| gaps[a].total_cmp(&gaps[b]))
            })?;
        candidates.into_iter().nth(pick)
    }

    /// This run's placed items (a poisoned lock still holds them).
    fn placed_items(&self) -> std::sync::MutexGuard<'_, Vec<PlacedItem>> {
        self.placed
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }

    /// World (x, y) of the seen points of `object`'s handle, when the
    /// catalogue gives it one and the destination is not the handle
    /// itself; empty when the segmenter does not find it.
    fn handle_footprint(
        &self,
        frame: &RgbdFrame,
        object: &str,
        part: Option<&str>,
    ) -> Vec<Point2<f32>> {
        let has_handle = crate::catalog::object(object).is_some_and(|o| o.has_part("handle"));
        if !has_handle || part == Some("handle") {
            return Vec::new();
        }
        let Ok(found) = self
            .segmenter
            .segment(frame, &SegmentQuery::part(object, "handle"))
        else {
            return Vec::new();
        };
        let Some(seg) = found
            .into_iter()
            .find(|s| !s.mask.is_empty() && !s.part_fallback)
        else {
            return Vec::new();
        };
        let k = &frame.intrinsics;
        let w = seg.mask.width();
        seg.mask
            .indices()
            .filter_map(|i| {
                let (u, v) = (i % w, i / w);
                let z = frame.depth.depth_m(u, v)?;
                let p = k.deproject(u as f32, v as f32, z);
                Some((frame.camera_to_world * p).xy())
            })
            .collect()
    }

    fn release_step(
        &self,
        step: &Step,
        camera: &dyn FrameSource,
        held: &mut Option<Held>,
    ) -> std::result::Result<StepResult, StepFailure> {
        let Some(h) = held.clone() else {
            return Err(fail(
                Stage::Validate,
                Error::InvalidState {
                    step: step.step,
                    reason: format!("nothing is held for the {}", step.action),
                },
            ));
        };
        if h.object != step.target.object {
            return Err(fail(
                Stage::Validate,
                Error::InvalidState {
                    step: step.step,
                    reason: format!("holding '{}', not '{}'", h.object, step.target.object),
                },
            ));
        }
        let depth_m = h.grasp_world.depth_m;
        let mut detection = None;
        let mut place_frame = None;
        let (cmd, pose) = match (step.action, &step.destination) {
            (Action::Handover, _) => {
                let user = Point3::from(self.config.places.user_m);
                // a fresh look: the item must come clear of what is around
                // it (a shelf above, the cabinet's walls)
                let pose = camera
                    .capture()
                    .ok()
                    .and_then(|f| self.clear_handover_pose(&h, &f, &user))
                    .unwrap_or_else(|| handover_pose(&h, &user, HANDOVER_STANDOFF_M));
                (
                    ArmCommand::Handover {
                        pose,
                        depth_m,
                        user_position: user,
                        motion: self.config.motion,
                    },
                    pose,
                )
            }
            (Action::Place, Some(dest)) => {
                let (spot, area) = match dest {
                    Destination::Place {
                        place: Place::Table,
                    } => {
                        let spot = Point3::from(self.config.places.table_m);
                        (
                            spot,
                            PlaceArea::around(&spot, SURFACE_PLACE_HALF_M)
                                .on_surface(SURFACE_MAX_RISE_M),
                        )
                    }
                    Destination::Place {
                        place: Place::Cabinet,
                    } => match self.config.places.cabinet_m {
                        Some(c) => {
                            let spot = Point3::from(c);
                            (
                                spot,
                                PlaceArea::around(&spot, SURFACE_PLACE_HALF_M)
                                    .on_surface(SURFACE_MAX_RISE_M),
                            )
                        }
                        None => {
                            return Err(fail(
                                Stage::Validate,
                                Error::invalid(
                                    "places.cabinet_m",
                                    "no cabinet place is configured",
                                ),
                            ));
                        }
                    },
                    Destination::Place { place: Place::User } => {
                        return Err(fail(
                            Stage::Validate,
                            Error::invalid("destination", "user is for handovers"),
                        ));
                    }
                    Destination::Object { object, part } => {
                        let frame = camera.capture().map_err(|e| fail(Stage::Capture, e))?;
                        let target = Target {
                            object: object.clone(),
                            part: part.clone(),
                            attributes: None,
                        };
                        let det = self.locate(step.step, &frame, &target)?;
                        let spot = container_spot(&det, &frame.camera_to_world);
                        let pts = target_points_world(&det.localization, &frame.camera_to_world);
                        detection = Some(det);
                        let mut area = PlaceArea::container(&pts, CONTAINER_INSET_M)
                            .unwrap_or_else(|| PlaceArea::around(&spot, 0.0));
                        // leave the container's handle free for a later grasp
                        area.keep_clear = self.handle_footprint(&frame, object, part.as_deref());
                        area.keep_clear_m = HANDLE_KEEP_CLEAR_M;
                        place_frame = Some(frame);
                        (spot, area)
                    }
                };
                let frame = match place_frame.take() {
                    Some(f) => Some(f),
                    // A fresh look at the table or shelf, to find a free spot;
                    // without a frame the configured spot is used as it is.
                    None => camera.capture().ok(),
                };
                let planned = frame.as_ref().and_then(|f| {
                    plan_release_on(
                        &h,
                        f,
                        &area,
                        self.config.place_clearance_m,
                        &self.gripper,
                        &self.placed_items(),
                    )
                });
                let pose =
                    planned.unwrap_or_else(|| place_pose(&h, &spot, self.config.place_clearance_m));
                (
                    ArmCommand::Place {
                        pose,
                        depth_m,
                        motion: self.config.motion,
                    },
                    pose,
                )
            }
            (Action::Place, None) => {
                return Err(fail(
                    Stage::Validate,
                    Error::invalid("destination", "a place step needs one"),
                ));
            }
            _ => {
                return Err(fail(
                    Stage::Validate,
                    Error::InvalidState {
                        step: step.step,
                        reason: "not a release step".into(),
                    },
                ));
            }
        };
        // a failure from here on carries what was seen of the destination
        // and where the item was to go
        let seen = |f: StepFailure| StepFailure {
            detection: detection.clone().map(Box::new),
            arm_pose: Some(Box::new(pose)),
            ..f
        };
        self.config
            .workspace
            .check_command(&cmd)
            .and_then(|_| self.arm.workspace().check_command(&cmd))
            .map_err(|v| seen(fail(Stage::Safety, Error::Safety(v))))?;
        self.emit(PipelineEvent::ArmCommand {
            step: step.step,
            command: cmd.name(),
        });
        let report = self.arm.execute(&cmd).map_err(|e| match e {
            Error::Safety(_) => seen(fail(Stage::Safety, e)),
            other => seen(fail(Stage::Arm, other)),
        })?;
        if step.action == Action::Place
            && let Some(shape) = &h.shape
        {
            // remember where it went: the item moved as the gripper did
            let moved = pose * h.grasp_world.pose.inverse();
            let bottom = moved * Point3::new(shape.centre.x, shape.centre.y, shape.bottom_z);
            self.placed_items().push(PlacedItem {
                object: h.object.clone(),
                footprint: shape.moved_footprint(&moved).map(|q| q.xy()).collect(),
                top_z: bottom.z + (shape.top_z - shape.bottom_z),
            });
        }
        *held = None;
        Ok(StepResult {
            detection,
            grasp: None,
            alternatives: Vec::new(),
            arm_pose: Some(pose),
            arm: Some(report),
        })
    }
}

/// How far short of the user's hand an item is held out, metres; nearer
/// (down to [`HANDOVER_MIN_STANDOFF_M`]) when that spot is not clear of
/// what the camera sees.
const HANDOVER_STANDOFF_M: f32 = 0.2;
/// Nearest an item is held to the user's hand, metres.
const HANDOVER_MIN_STANDOFF_M: f32 = 0.05;
/// Step between the standoffs tried, metres.
const HANDOVER_STANDOFF_STEP_M: f32 = 0.05;
/// Least gap between a handed-over item (and the gripper) and what is seen
/// under it, metres.
const HANDOVER_CLEARANCE_M: f32 = 0.02;

/// Cells (of `PLACE_CELL_M`) over which what the camera saw standing is
/// taken to go on into a blind spot beside it, for turning an item round.
const TURN_BLIND_CELLS: usize = 3;
/// Cells (of `PLACE_CELL_M`) over which what the camera saw standing is
/// taken to go on into a blind spot beside it, for the handover check.
const HANDOVER_BLIND_CELLS: usize = 8;

/// Cells of margin kept around what is seen, for the handover check.
const HANDOVER_MARGIN_CELLS: usize = 2;

/// Least distance between a released item and its container's handle:
/// two fingers around the handle, with their clearance, metres.
const HANDLE_KEEP_CLEAR_M: f32 = 0.035;

/// Half-side of the square searched for a free spot around a configured
/// table or shelf place, metres.
const SURFACE_PLACE_HALF_M: f32 = 0.18;

/// Highest an item put on a table or shelf place may rest above it
/// (noise in what the camera saw of the surface), metres: higher is on
/// something else, such as a board of the cabinet beside the table spot.
const SURFACE_MAX_RISE_M: f32 = 0.008;
/// How far inside a container's seen outline the held item's centre must
/// stay, metres.
const CONTAINER_INSET_M: f32 = 0.02;
/// Height above a destination's floor up to which seen points count as
/// obstacles (higher ones are a shelf above, not in the way of a drop).
const PLACE_REACH_M: f32 = 0.25;
/// Least lift after a grasp, metres: the item must leave its support even
/// where nothing above it was seen free.
const MIN_LIFT_M: f32 = 0.005;
/// Clearance kept under what is above a lifted item, metres.
const LIFT_MARGIN_M: f32 = 0.01;
/// Cell size of the release height map, metres.
const PLACE_CELL_M: f32 = 0.01;
/// How far an item turned round may shift from where it stood to find
/// room, metres (the release cost grows with the distance: the nearest
/// spot that fits wins).
const TURN_SHIFT_M: f32 = 0.15;
/// What of the item is left in the frame when its own points are erased:
/// points up to this height above the surface it stands on (the surface
/// around its foot), metres.
const ERASE_ABOVE_M: f32 = 0.005;

/// Raises `map` under every item this run put down to its top.
fn stamp_placed(map: &mut HeightMap, placed: &[PlacedItem]) {
    for item in placed {
        for p in &item.footprint {
            map.raise(p, item.top_z);
        }
    }
}

/// Corners, edge and face centres of the fingers and the palm of `gripper`
/// opened for `g` (grasp frame): what must stay clear of what is seen.
fn gripper_samples(gripper: &Gripper, g: &Grasp) -> Vec<Point3<f32>> {
    let boxes = gripper.boxes(g.width_m, g.depth_m);
    let mut out = Vec::with_capacity(81);
    for b in [&boxes.left_finger, &boxes.right_finger, &boxes.palm] {
        let e = b.half_extents;
        for i in [-1.0f32, 0.0, 1.0] {
            for j in [-1.0f32, 0.0, 1.0] {
                for k in [-1.0f32, 0.0, 1.0] {
                    out.push(b.center + Vector3::new(i * e.x, j * e.y, k * e.z));
                }
            }
        }
    }
    out
}

/// Plans a release of the held item `h` over `area`, looking at `frame`
/// (see [`crate::placing`]). `None` when nothing is known of the item's
/// shape or no spot was found: the caller falls back to the area's centre.
fn plan_release_on(
    h: &Held,
    frame: &RgbdFrame,
    area: &PlaceArea,
    clearance_m: f32,
    gripper: &Gripper,
    placed: &[PlacedItem],
) -> Option<Isometry3<f32>> {
    let shape = h.shape.as_ref()?;
    let map = release_map(shape, frame, area, placed, None);
    plan_release_in(h, shape, &map, area, clearance_m, gripper)
}

/// Whether the camera could not see past the end `end` (world frame) of a
/// long item, along the horizontal unit direction `out`: of the points
/// [`END_PROBE_STEP_M`], 2× and 3× that beyond it, most lie behind a surface
/// seen nearer on their rays (a neighbour in front of that end) or where
/// there is no reading; past an end the camera saw stop, it sees the
/// surface under the item, at or beyond each point.
fn hidden_beyond(frame: &RgbdFrame, end: &Point3<f32>, out: &Vector2<f32>) -> bool {
    let world_to_cam = frame.camera_to_world.inverse();
    let hidden = (1..=3)
        .filter(|&k| {
            let p = end + Vector3::new(out.x, out.y, 0.0) * (k as f32 * END_PROBE_STEP_M);
            frame.seen_nearer(&(world_to_cam * p), END_PROBE_TOLERANCE_M) != Some(false)
        })
        .count();
    hidden >= 2
}

/// Spacing of the points probed past a long item's seen end, metres.
const END_PROBE_STEP_M: f32 = 0.01;
/// How much nearer than a probed point a seen surface must be to hide it,
/// metres.
const END_PROBE_TOLERANCE_M: f32 = 0.01;

/// The height map a release of an item shaped `shape` over `area` is
/// planned on: what `frame` shows around the area (as far as the item
/// reaches, and 5 cm more), with this run's placed items stamped in. For an
/// item `standing` in the area (to be turned round where it is), what
/// stands next to a blind spot is taken to go on into it (its own shadow,
/// a neighbour's), and where it stands now nothing else does.
fn release_map(
    shape: &crate::placing::ItemShape,
    frame: &RgbdFrame,
    area: &PlaceArea,
    placed: &[PlacedItem],
    standing: Option<&crate::placing::ItemShape>,
) -> HeightMap {
    let reach = shape
        .footprint
        .iter()
        .map(|p| (p - shape.centre).norm())
        .fold(0.0f32, f32::max)
        + 0.05;
    let lo = area.lo - Vector2::repeat(reach);
    let hi = area.hi + Vector2::repeat(reach);
    let mut map = HeightMap::from_frame(
        frame,
        lo,
        hi,
        area.floor_z - 0.01,
        area.floor_z + PLACE_REACH_M,
        PLACE_CELL_M,
    );
    // around an area the camera looks at (a container it found), what it
    // never looked at is not free; a configured place out of view (the
    // table seen from the cabinet) is planned blind, on the placed items
    let centre = Point3::new(area.centre.x, area.centre.y, area.floor_z);
    if frame
        .intrinsics
        .project_to_pixel(&(frame.camera_to_world.inverse() * centre))
        .is_some()
    {
        map.block_out_of_view(frame, area.floor_z, area.floor_z + PLACE_REACH_M);
    }
    stamp_placed(&mut map, placed);
    if let Some(item) = standing {
        map.fill_unseen(TURN_BLIND_CELLS);
        map.clear_inside(&item.outline());
    }
    map
}

/// The release over `area` on `map` of the item shaped `shape` held as
/// `h` holds it: its fingertips, fingers and palm kept above what is seen,
/// like the item.
fn plan_release_in(
    h: &Held,
    shape: &crate::placing::ItemShape,
    map: &HeightMap,
    area: &PlaceArea,
    clearance_m: f32,
    gripper: &Gripper,
) -> Option<Isometry3<f32>> {
    let g = &h.grasp_world;
    let half = 0.5 * g.width_m;
    let mut tips: Vec<Point3<f32>> = [-half, half]
        .iter()
        .map(|s| g.center() + g.closing_axis() * *s + g.approach() * g.depth_m)
        .collect();
    // and the fingers and palm, kept above what is seen just as the tips
    // are (a wall or a tall neighbour beside the spot)
    tips.extend(gripper_samples(gripper, g).iter().map(|q| g.pose * q));
    plan_release(shape, &g.pose, &tips, area, map, clearance_m, PLACE_CELL_M)
        .map(|r| r.gripper_pose)
}

/// Erases from `frame`'s depth the points of the item seen as `shape`:
/// those over its footprint (on a [`PLACE_CELL_M`] grid, grown by one
/// cell), more than [`ERASE_ABOVE_M`] above the surface it stands on and
/// no higher than its top (with a cell to spare). What was behind it stays
/// unseen.
fn erase_item(frame: &mut RgbdFrame, shape: &crate::placing::ItemShape) {
    let cell = PLACE_CELL_M;
    let (lo, hi) = crate::placing::xy_bounds(shape.footprint.iter().copied());
    let lo = Point2::from(lo) - Vector2::repeat(2.0 * cell);
    let hi = Point2::from(hi) + Vector2::repeat(2.0 * cell);
    if !(lo.x.is_finite() && lo.y.is_finite() && hi.x.is_finite() && hi.y.is_finite()) {
        return;
    }
    let nx = (((hi.x - lo.x) / cell).ceil() as usize + 1).min(4096);
    let ny = (((hi.y - lo.y) / cell).ceil() as usize + 1).min(4096);
    let at = |p: &Point2<f32>| {
        let (x, y) = (((p.x - lo.x) / cell).floor(), ((p.y - lo.y) / cell).floor());
        (x >= 0.0 && y >= 0.0 && (x as usize) < nx && (y as usize) < ny)
            .then(|| y as usize * nx + x as usize)
    };
    let mut on = vec![false; nx * ny];
    for p in &shape.footprint {
        if let Some(k) = at(p) {
            let (x, y) = (k % nx, k / nx);
            for yy in y.saturating_sub(1)..(y + 2).min(ny) {
                for xx in x.saturating_sub(1)..(x + 2).min(nx) {
                    on[yy * nx + xx] = true;
                }
            }
        }
    }
    let (z_lo, z_hi) = (shape.bottom_z + ERASE_ABOVE_M, shape.top_z + cell);
    let k = frame.intrinsics;
    let to_world = frame.camera_to_world;
    let depth = &mut frame.depth;
    let scale = depth.scale_m_per_unit();
    let w = depth.width() as usize;
    for (i, raw) in depth.data_mut().iter_mut().enumerate() {
        if *raw == 0 {
            continue;
        }
        let (u, v) = ((i % w) as f32, (i / w) as f32);
        let p = to_world * k.deproject(u, v, f32::from(*raw) * scale);
        if p.z > z_lo && p.z <= z_hi && at(&p.xy()).is_some_and(|c| on[c]) {
            *raw = 0;
        }
    }
}

/// Height of the surface under the object seen as `pts` (world frame).
///
/// The candidates are the localization's points off the target (the
/// region's other points and the context cloud) that lie within
/// [`SUPPORT_MARGIN_M`] of the object's horizontal bounding box, no higher
/// than 5 mm above its lowest seen point and no more than 10 cm below it.
/// Their heights are binned by [`SUPPORT_BIN_M`]; the support is the median
/// of the fullest bin and its two neighbours. The fullest bin, not the
/// median of all: when the object's foot is hidden (a mug in front of a
/// vase), the points next to it are mostly the tops of what hides it, and
/// the shelf shows further out as one flat band of heights. `None` when
/// fewer than 10 points are in it.
fn support_height(
    loc: &Localization,
    pts: &[Point3<f32>],
    cam_to_world: &Isometry3<f32>,
) -> Option<f32> {
    let target = loc.target.as_ref()?;
    let (lo, hi) = crate::placing::xy_bounds(pts.iter().map(|p| p.xy()));
    let min_z = pts.iter().map(|p| p.z).fold(f32::INFINITY, f32::min);
    if !min_z.is_finite() {
        return None;
    }
    let margin = Vector2::repeat(SUPPORT_MARGIN_M);
    let (lo, hi) = (lo - margin, hi + margin);
    let mut on_target = vec![false; loc.region.points.len()];
    for &i in target {
        if let Some(t) = on_target.get_mut(i as usize) {
            *t = true;
        }
    }
    let region_off_target = loc
        .region
        .points
        .iter()
        .zip(&on_target)
        .filter(|(_, t)| !**t)
        .map(|(p, _)| p);
    let context = loc.context.iter().flat_map(|c| c.points.iter());
    let (z_lo, z_hi) = (min_z - 0.10, min_z + 0.005);
    let zs: Vec<f32> = region_off_target
        .chain(context)
        .map(|p| cam_to_world * p)
        .filter(|p| {
            p.x >= lo.x && p.x <= hi.x && p.y >= lo.y && p.y <= hi.y && p.z <= z_hi && p.z > z_lo
        })
        .map(|p| p.z)
        .filter(|z| z.is_finite())
        .collect();
    let bins = ((z_hi - z_lo) / SUPPORT_BIN_M).ceil() as usize + 1;
    let bin = |z: f32| (((z - z_lo) / SUPPORT_BIN_M) as usize).min(bins - 1);
    let mut count = vec![0usize; bins];
    for &z in &zs {
        count[bin(z)] += 1;
    }
    // the fullest bin with its neighbours (the lower bin on a tie)
    let band = |k: usize| {
        count[k.saturating_sub(1)..(k + 2).min(bins)]
            .iter()
            .sum::<usize>()
    };
    let best = (0..bins).max_by(|&a, &b| band(a).cmp(&band(b)).then(b.cmp(&a)))?;
    let mut near: Vec<f32> = zs
        .into_iter()
        .filter(|&z| bin(z).abs_diff(best) <= 1)
        .collect();
    if near.len() < 10 {
        return None;
    }
    let mid = near.len() / 2;
    let (_, m, _) = near.select_nth_unstable_by(mid, f32::total_cmp);
    Some(*m)
}

/// How far around an object's horizontal bounding box the surface it stands
/// on is looked for, metres.
const SUPPORT_MARGIN_M: f32 = 0.05;
/// Height bins of that search, metres.
const SUPPORT_BIN_M: f32 = 0.004;

/// The target points of a localization, in the world frame.
fn target_points_world(loc: &Localization, cam_to_world: &Isometry3<f32>) -> Vec<Point3<f32>> {
    match &loc.target {
        Some(idx) => idx
            .iter()
            .filter_map(|&i| loc.region.points.get(i as usize))
            .map(|p| cam_to_world * p)
            .collect(),
        None => loc.region.points.iter().map(|p| cam_to_world * p).collect(),
    }
}

/// The spot above a container to drop an item into: the centre of its
/// target points, at the height of its top.
fn container_spot(det: &Detection, cam_to_world: &Isometry3<f32>) -> Point3<f32> {
    let loc = &det.localization;
    let pts = target_points_world(loc, cam_to_world);
    let n = pts.len().max(1) as f32;
    let c = pts.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / n;
    let top = pts.iter().map(|p| p.z).fold(f32::NEG_INFINITY, f32::max);
    Point3::new(c.x, c.y, if top.is_finite() { top } else { c.z })
}

/// The gripper pose that puts the held item's centroid `clearance_m` plus
/// its own half-height above `spot`, keeping the grasp orientation.
fn place_pose(h: &Held, spot: &Point3<f32>, clearance_m: f32) -> Isometry3<f32> {
    let offset = h.grasp_world.center() - h.object_centroid_world;
    let centroid_goal = spot + Vector3::z() * (h.centroid_height_m + clearance_m);
    Isometry3::from_parts(
        Translation3::from((centroid_goal + offset).coords),
        h.grasp_world.pose.rotation,
    )
}

/// The gripper pose at the handover point: the held item is turned about
/// the vertical so that its free end (from the grasp toward the item's
/// centroid) points at the user, and lifted to the user's hand height.
fn handover_pose(h: &Held, user: &Point3<f32>, standoff_m: f32) -> Isometry3<f32> {
    let g = h.grasp_world.center();
    let free = h.object_centroid_world - g;
    let free_xy = Vector3::new(free.x, free.y, 0.0);
    let to_user = Vector3::new(user.x - g.x, user.y - g.y, 0.0);
    let yaw = if free_xy.norm() > 1e-4 && to_user.norm() > 1e-4 {
        let a = free_xy.y.atan2(free_xy.x);
        let b = to_user.y.atan2(to_user.x);
        b - a
    } else {
        0.0
    };
    let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
    // Hold the item `standoff_m` short of the user's hand, on the line to
    // them.
    let dir = to_user.try_normalize(1e-6).unwrap_or_else(Vector3::x);
    let reach = (to_user.norm() - standoff_m).max(0.0);
    let goal = Point3::new(g.x, g.y, user.z) + dir * reach;
    Isometry3::from_parts(
        Translation3::from(goal.coords),
        rot * h.grasp_world.pose.rotation,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::PointCloud;

    /// A vase 8 cm across whose lowest 3 cm are hidden (seen from z = 0.05),
    /// on a shelf at z = 0.02; in front of it the top of a lying screwdriver
    /// (z = 0.049) fills the region next to its outline, and the shelf shows
    /// in the context further out.
    fn hidden_foot(with_shelf: bool) -> (Localization, Vec<Point3<f32>>) {
        let mut region = Vec::new();
        let mut target = Vec::new();
        for i in 0..20 {
            for j in 0..10 {
                let a = i as f32 / 20.0 * std::f32::consts::TAU;
                target.push(region.len() as u32);
                region.push(Point3::new(
                    0.04 * a.cos(),
                    0.04 * a.sin(),
                    0.05 + 0.01 * j as f32,
                ));
            }
        }
        for i in 0..40 {
            region.push(Point3::new(-0.06 + 0.003 * i as f32, -0.055, 0.049));
        }
        let mut context = Vec::new();
        if with_shelf {
            for i in 0..12 {
                for j in 0..12 {
                    let (x, y) = (-0.09 + 0.016 * i as f32, -0.09 + 0.016 * j as f32);
                    if x.hypot(y) > 0.06 {
                        context.push(Point3::new(x, y, 0.02));
                    }
                }
            }
        }
        let pts: Vec<Point3<f32>> = target.iter().map(|&i| region[i as usize]).collect();
        let loc = Localization {
            region: PointCloud::from_points(region),
            context: Some(PointCloud::from_points(context)),
            target: Some(target),
        };
        (loc, pts)
    }

    /// Seen from 1 m above the table (at z = 0.01 m), straight down, a
    /// rod's end 1 cm short of a 4 cm block is hidden past it (the block's
    /// top is seen nearer than the points probed there); its other end, with
    /// the table beyond, is not.
    #[test]
    fn an_end_next_to_a_taller_neighbour_is_hidden_past_it() {
        let frame = crate::placing::tests::frame_of(|x, _| {
            if (0.05..0.10).contains(&x) {
                0.05
            } else {
                0.01
            }
        });
        let z = 0.016;
        let hidden = |x: f32, out: f32| {
            hidden_beyond(&frame, &Point3::new(x, 0.0, z), &Vector2::new(out, 0.0))
        };
        assert!(hidden(0.04, 1.0));
        assert!(!hidden(-0.04, -1.0));
        // past the block, the table is seen again
        assert!(!hidden(0.11, 1.0));
    }

    #[test]
    fn the_support_is_the_shelf_not_what_hides_the_foot() {
        let (loc, pts) = hidden_foot(true);
        let z = support_height(&loc, &pts, &Isometry3::identity()).unwrap();
        assert!((z - 0.02).abs() < 1e-3, "support at {z}");
        // with only the screwdriver seen, that is all there is to go by
        let (loc, pts) = hidden_foot(false);
        let z = support_height(&loc, &pts, &Isometry3::identity()).unwrap();
        assert!((z - 0.049).abs() < 1e-3, "support at {z}");
        // nothing beside it: unknown
        let none = Localization {
            region: PointCloud::from_points(pts.clone()),
            context: None,
            target: Some((0..pts.len() as u32).collect()),
        };
        assert_eq!(support_height(&none, &pts, &Isometry3::identity()), None);
    }
}
