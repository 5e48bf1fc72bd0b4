//! The paper's experiments, reproduced in the simulated world.
//!
//! - [`localization_experiment`]: Table 4, localization strategies × four
//!   part-level targets, success judged by the simulated arm.
//! - [`e2e_experiment`]: Table 5, end-to-end trials of benchmark
//!   instructions, with per-module accuracy.
//! - Table 3 (intent parsing) is [`langgrasp_llm::harness::evaluate`].

use crate::config::{Config, Strategy};
use crate::session::SimSession;
use langgrasp_core::nalgebra::Point3;
use langgrasp_core::pipeline::StepOutcome;
use langgrasp_core::{
    Action, ArmFailure, Error, GraspDetector, GraspIntent, GraspPurpose, GraspTarget,
    PartSegmenter, Result, SceneKind, SegmentQuery, Stage,
};
use langgrasp_llm::commonsense::CommonsenseParser;
use langgrasp_llm::harness::{BenchCase, Level, run_dialogue, score_plan};
use langgrasp_seg::{ErrorModel, SimSegmenter};
use langgrasp_sim::{NoiseModel, PlaceRecord, SceneSpec, SimCamera, SimWorld, WorldEvent};
use serde::Serialize;
use std::collections::BTreeMap;
use std::sync::Arc;

/// One target of the paper's Table 4.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Table4Target {
    /// The platform.
    pub scene: SceneKind,
    /// The object.
    pub object: &'static str,
    /// The part grasped, when part-level.
    pub part: Option<&'static str>,
}

impl Table4Target {
    /// "screwdriver handle", "apple".
    pub fn label(&self) -> String {
        match self.part {
            Some(p) => format!("{} {p}", self.object),
            None => self.object.to_string(),
        }
    }
}

/// The four targets of Table 4, in the paper's column order.
pub const TABLE4_TARGETS: [Table4Target; 4] = [
    Table4Target {
        scene: SceneKind::Table,
        object: "screwdriver",
        part: Some("handle"),
    },
    Table4Target {
        scene: SceneKind::Table,
        object: "fruit knife",
        part: Some("handle"),
    },
    Table4Target {
        scene: SceneKind::Cabinet,
        object: "basket",
        part: Some("handle"),
    },
    Table4Target {
        scene: SceneKind::Cabinet,
        object: "apple",
        part: None,
    },
];

/// The paper's Table 4 successes out of 10 per target (same column order).
pub const PAPER_TABLE4: [(&str, [u32; 4]); 3] = [
    ("global", [0, 0, 0, 1]),
    ("mask", [1, 0, 3, 4]),
    ("expansion", [8, 6, 7, 8]),
];

/// One row of the Table 4 result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LocalizationRow {
    /// `table` or `cabinet`.
    pub scene: String,
    /// "screwdriver handle".
    pub target: String,
    /// Strategy name.
    pub strategy: String,
    /// Successful trials.
    pub successes: usize,
    /// Trials.
    pub trials: usize,
    /// Failed trials by reason.
    pub failures: BTreeMap<String, usize>,
    /// Trials whose top-1 grasp is force-closure at μ = 0.4 on the true geometry.
    pub force_closure_top1: usize,
}

/// Items per Table 4 scene (the target plus random others).
const TABLE4_ITEMS: usize = 6;

fn world_for(
    kind: SceneKind,
    seed: u64,
    must: &[&str],
    count: Option<usize>,
    config: &Config,
) -> Result<Arc<SimWorld>> {
    // A seed whose random draw cannot be laid out is replaced by a derived one.
    let mut last = None;
    for k in 0..4u64 {
        let spec = SceneSpec {
            kind,
            seed: seed.wrapping_add(k.wrapping_mul(1_000_003)),
            objects: Some(must.iter().map(|s| s.to_string()).collect()),
            count,
        };
        match SimWorld::from_spec(&spec).and_then(|w| w.with_gripper(config.gripper)) {
            Ok(w) => return Ok(Arc::new(w)),
            Err(e) => last = Some(e),
        }
    }
    Err(last
        .map(Error::from)
        .unwrap_or_else(|| Error::invalid("scene", "could not be generated")))
}

fn camera_for(world: &Arc<SimWorld>, config: &Config) -> Result<SimCamera> {
    Ok(SimCamera::new(world.clone())
        .with_resolution(config.sim.width, config.sim.height)?
        .with_noise(config.sim.noise.then(NoiseModel::default)))
}

fn segmenter_for(config: &Config, seed: u64) -> Result<SimSegmenter> {
    if config.sim.segmenter_errors {
        Ok(SimSegmenter::with_errors(ErrorModel::typical(), seed)?)
    } else {
        Ok(SimSegmenter::new())
    }
}

/// Runs Table 4: for each target, `trials` scenes (seeds `seed`, `seed + 1`,
/// …), one noisy frame each, the simulated segmenter's part mask, then every
/// strategy of `strategies` localizes, the detector's top-1 grasp is judged
/// by the simulated arm. `progress(done, total)` is called after each trial.
///
/// `global` is the paper's no-localization baseline: the detector gets the
/// whole scene and nothing tells it which points are the target.
pub fn localization_experiment(
    config: &Config,
    strategies: &[Strategy],
    trials: usize,
    seed: u64,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Vec<LocalizationRow>> {
    let detector = config.detector.build(config.gripper)?;
    let localizers = strategies
        .iter()
        .map(|s| config.localizer.with_strategy(*s).build())
        .collect::<Result<Vec<_>>>()?;
    let mut rows: Vec<LocalizationRow> = Vec::new();
    let total = TABLE4_TARGETS.len() * trials;
    let mut done = 0;
    for target in TABLE4_TARGETS {
        let mut target_rows: Vec<LocalizationRow> = strategies
            .iter()
            .map(|s| LocalizationRow {
                scene: target.scene.as_str().into(),
                target: target.label(),
                strategy: s.as_str().into(),
                successes: 0,
                trials,
                failures: BTreeMap::new(),
                force_closure_top1: 0,
            })
            .collect();
        for t in 0..trials {
            let s = seed.wrapping_add(t as u64);
            let world = world_for(
                target.scene,
                s,
                &[target.object],
                Some(TABLE4_ITEMS),
                config,
            )?;
            let frame = camera_for(&world, config)?.capture_frame()?;
            let query = SegmentQuery {
                object: target.object.into(),
                part: target.part.map(Into::into),
                attributes: vec![],
            };
            let segments = segmenter_for(config, s)?.segment(&frame, &query)?;
            let grasp_target = GraspTarget {
                object: target.object.into(),
                part: target.part.map(Into::into),
            };
            for (row, (strategy, localizer)) in target_rows
                .iter_mut()
                .zip(strategies.iter().zip(&localizers))
            {
                let outcome = (|| -> Result<std::result::Result<bool, String>> {
                    let Some(seg) = segments.iter().find(|s| !s.mask.is_empty()) else {
                        return Ok(Err("not-in-view".into()));
                    };
                    let mut loc = localizer.localize(&frame, &seg.mask)?;
                    if *strategy == Strategy::Global {
                        loc.target = None;
                    }
                    if loc.region.is_empty() || loc.target_len() == 0 {
                        return Ok(Err("empty-region".into()));
                    }
                    let intent = GraspIntent {
                        object: target.object.into(),
                        part: target.part.map(Into::into),
                        purpose: GraspPurpose::Pick,
                        up: frame.up_in_camera(),
                        camera_position: Point3::origin(),
                        user_position: None,
                    };
                    let grasps = detector.detect(&loc, &intent)?;
                    let Some(top) = grasps.first() else {
                        return Ok(Err("no-grasp".into()));
                    };
                    let g_world = top.transformed(&frame.camera_to_world);
                    if world
                        .judge_grasp(&g_world, &grasp_target, 0.4)
                        .force_closure
                    {
                        row.force_closure_top1 += 1;
                    }
                    let j = world.judge_grasp(&g_world, &grasp_target, config.sim.mu);
                    Ok(match j.failure() {
                        None => Ok(true),
                        Some(f) => Err(f.key().to_string()),
                    })
                })()?;
                match outcome {
                    Ok(_) => row.successes += 1,
                    Err(reason) => *row.failures.entry(reason).or_default() += 1,
                }
            }
            done += 1;
            progress(done, total);
        }
        rows.extend(target_rows);
    }
    Ok(rows)
}

/// Table 4 as text: one line per strategy, successes per target, the
/// paper's figures beside ours.
pub fn localization_table(rows: &[LocalizationRow]) -> String {
    let mut out = String::new();
    let heads: Vec<String> = TABLE4_TARGETS
        .iter()
        .map(|t| format!("{} ({})", t.label(), t.scene.as_str()))
        .collect();
    out.push_str(&format!("{:<15}", "strategy"));
    for h in &heads {
        out.push_str(&format!(" | {h:>26}"));
    }
    out.push_str(" | top-1 force-closure (μ=0.4)\n");
    let mut strategies: Vec<&str> = Vec::new();
    for r in rows {
        if !strategies.contains(&r.strategy.as_str()) {
            strategies.push(&r.strategy);
        }
    }
    for s in strategies {
        out.push_str(&format!("{s:<15}"));
        let (mut fc, mut n) = (0, 0);
        for t in &TABLE4_TARGETS {
            let cell = rows
                .iter()
                .find(|r| r.strategy == s && r.target == t.label());
            let ours = cell
                .map(|r| format!("{}/{}", r.successes, r.trials))
                .unwrap_or_default();
            let paper = PAPER_TABLE4
                .iter()
                .find(|(p, _)| *p == s)
                .and_then(|(_, v)| TABLE4_TARGETS.iter().position(|x| x == t).map(|i| v[i]))
                .map(|v| format!(" (paper {v}/10)"))
                .unwrap_or_default();
            if let Some(r) = cell {
                fc += r.force_closure_top1;
                n += r.trials;
            }
            out.push_str(&format!(" | {:>26}", format!("{ours}{paper}")));
        }
        out.push_str(&format!(" | {fc}/{n}\n"));
    }
    out.push_str("\nfailures:\n");
    for r in rows.iter().filter(|r| !r.failures.is_empty()) {
        let f: Vec<String> = r.failures.iter().map(|(k, v)| format!("{k} {v}")).collect();
        out.push_str(&format!(
            "  {:<14} {:<20} {}\n",
            r.strategy,
            r.target,
            f.join(", ")
        ));
    }
    out
}

/// One level of the Table 5 result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct E2eLevel {
    /// Cases of this level run.
    pub cases: usize,
    /// Trials (cases × trials per case).
    pub trials: usize,
    /// Perception and inference: the share of trials whose plan is right
    /// (SU = 1 and every expected part named).
    pub pai: f64,
    /// Point cloud localization: the share of trials whose every localized
    /// region has its target points on the right object.
    pub pcl: f64,
    /// Grasp pose detection: the share of trials whose every grasp held.
    pub gpd: f64,
    /// End-to-end success: right plan, every step done, and the world ends
    /// as asked (items in their destinations, handovers by the right part).
    pub success: f64,
}

/// One trial of Table 5.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct E2eTrial {
    /// Case id.
    pub id: String,
    /// Level.
    pub level: String,
    /// Scene seed.
    pub seed: u64,
    /// Plan right.
    pub pai: bool,
    /// Localization right.
    pub pcl: bool,
    /// Grasps held.
    pub gpd: bool,
    /// End-to-end success.
    pub success: bool,
    /// Why it failed, if it did.
    pub why: Option<String>,
}

/// The Table 5 result.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct E2eReport {
    /// Per level: `simple`, `ordinary`, `complex`.
    pub levels: BTreeMap<String, E2eLevel>,
    /// Every trial.
    pub trials: Vec<E2eTrial>,
}

/// The paper's Table 5 success rates (simple, ordinary, complex).
pub const PAPER_TABLE5_SUCCESS: [f64; 3] = [0.93, 0.87, 0.80];

/// Share of a localization's target points that show `object` in the frame's ground truth.
fn target_purity(det: &langgrasp_core::pipeline::Detection, object: &str) -> f64 {
    let Some(gt) = det.frame.ground_truth.as_ref() else {
        return 0.0;
    };
    let loc = &det.localization;
    let Some(pixels) = loc.region.pixels.as_ref() else {
        return 0.0;
    };
    let idx: Vec<usize> = match &loc.target {
        Some(t) => t.iter().map(|&i| i as usize).collect(),
        None => (0..loc.region.len()).collect(),
    };
    if idx.is_empty() {
        return 0.0;
    }
    let on = idx
        .iter()
        .filter(|&&i| {
            pixels
                .get(i)
                .and_then(|&p| gt.instance_ids.get(p as usize))
                .and_then(|&k| (k as usize).checked_sub(1))
                .and_then(|k| gt.instances.get(k))
                .is_some_and(|inst| inst.object == object)
        })
        .count();
    on as f64 / idx.len() as f64
}

/// Runs Table 5: up to `per_level` cases of each level (in file order),
/// `trials_per_case` simulated scenes each (seeds from `seed`), the offline
/// parser on the case's dialogue, then execution on the simulated arm.
pub fn e2e_experiment(
    config: &Config,
    cases: &[BenchCase],
    per_level: usize,
    trials_per_case: usize,
    seed: u64,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<E2eReport> {
    let mut chosen: Vec<&BenchCase> = Vec::new();
    for level in [Level::Simple, Level::Ordinary, Level::Complex] {
        chosen.extend(cases.iter().filter(|c| c.level == level).take(per_level));
    }
    let total = chosen.len() * trials_per_case;
    let mut trials = Vec::with_capacity(total);
    for (ci, case) in chosen.iter().enumerate() {
        for t in 0..trials_per_case {
            let s = seed.wrapping_add((ci * trials_per_case + t) as u64);
            trials.push(e2e_trial(config, case, s)?);
            progress(trials.len(), total);
        }
    }
    let mut levels = BTreeMap::new();
    for level in [Level::Simple, Level::Ordinary, Level::Complex] {
        let ts: Vec<&E2eTrial> = trials
            .iter()
            .filter(|t| t.level == level.as_str())
            .collect();
        if ts.is_empty() {
            continue;
        }
        let n = ts.len() as f64;
        let frac = |f: &dyn Fn(&E2eTrial) -> bool| ts.iter().filter(|t| f(t)).count() as f64 / n;
        levels.insert(
            level.as_str().to_string(),
            E2eLevel {
                cases: chosen.iter().filter(|c| c.level == level).count(),
                trials: ts.len(),
                pai: frac(&|t| t.pai),
                pcl: frac(&|t| t.pcl),
                gpd: frac(&|t| t.gpd),
                success: frac(&|t| t.success),
            },
        );
    }
    Ok(E2eReport { levels, trials })
}

/// The simulated scene and pipeline of an end-to-end trial at `seed` (what
/// [`e2e_experiment`] runs each case on): the world with `objects` and
/// random others (a seed whose layout fails is replaced by a derived one),
/// the offline parser, and the segmenter's errors seeded with `seed`. For
/// reproducing one trial outside the experiment.
///
/// # Errors
/// When no derived seed lays the scene out, or the pipeline cannot be
/// built from `config`.
pub fn e2e_session(
    config: &Config,
    kind: SceneKind,
    seed: u64,
    objects: &[&str],
) -> Result<SimSession> {
    let world = world_for(kind, seed, objects, None, config)?;
    SimSession::from_world(config, world, seed, SimSession::offline_parser(), None)
}

fn e2e_trial(config: &Config, case: &BenchCase, seed: u64) -> Result<E2eTrial> {
    let objects: Vec<&str> = case.scene.objects.iter().map(String::as_str).collect();
    let mut trial = E2eTrial {
        id: case.id.clone(),
        level: case.level.as_str().into(),
        seed,
        pai: false,
        pcl: false,
        gpd: false,
        success: false,
        why: None,
    };
    let kind = case.scene.kind.unwrap_or(SceneKind::Table);
    let session = e2e_session(config, kind, seed, &objects)?;
    // The case's scripted turns answer the parser's questions.
    let (_, plan) = run_dialogue(&CommonsenseParser::new(), case);
    let score = score_plan(case, plan.as_ref());
    trial.pai = score.su == 1.0 && score.ig.is_none_or(|ig| ig == 1.0);
    let Some(plan) = plan else {
        trial.why = Some("no plan".into());
        return Ok(trial);
    };
    if !trial.pai {
        trial.why = Some(format!("plan: {}", score.why.join("; ")));
        return Ok(trial);
    }
    let report = session.execute(&plan)?;
    let mut pcl_ok = true;
    let mut gpd_ok = true;
    let mut why = None;
    for s in &report.steps {
        match &s.outcome {
            StepOutcome::Done(r) => {
                if let Some(det) = &r.detection
                    && s.step.action != Action::Place
                    && target_purity(det, &s.step.target.object) < 0.8
                {
                    pcl_ok = false;
                    why.get_or_insert_with(|| {
                        format!("step {}: region off the target", s.step.step)
                    });
                }
            }
            StepOutcome::Failed(f) => {
                match f.stage {
                    Stage::Segment | Stage::Localize => pcl_ok = false,
                    Stage::Detect | Stage::Safety => gpd_ok = false,
                    Stage::Arm
                        if s.step.action == Action::Grasp
                            || matches!(
                                f.error,
                                Error::ArmFailed {
                                    failure: ArmFailure::Slipped,
                                    ..
                                }
                            ) =>
                    {
                        gpd_ok = false
                    }
                    _ => {}
                }
                why.get_or_insert_with(|| format!("step {}: {f}", s.step.step));
            }
            _ => {}
        }
    }
    trial.pcl = pcl_ok;
    trial.gpd = pcl_ok && gpd_ok;
    // The world must end as the plan asked: an item's place steps are its
    // last placements, in order (an earlier one, such as the pipeline
    // turning an item round to see a hidden part, was not where it ended).
    let events = session.world.events();
    let mut world_ok = true;
    let placings = |obj: &str| -> Vec<&PlaceRecord> {
        events
            .iter()
            .filter_map(|e| match e {
                WorldEvent::Placed(p) if p.object == obj => Some(p),
                _ => None,
            })
            .collect()
    };
    let place_steps = |obj: &str| {
        plan.steps
            .iter()
            .filter(|s| s.action == Action::Place && s.target.object == obj)
            .count()
    };
    let mut nth_place: std::collections::HashMap<&str, usize> = Default::default();
    for step in plan
        .steps
        .iter()
        .filter(|s| matches!(s.action, Action::Place | Action::Handover))
    {
        let obj = &step.target.object;
        let own = placings(obj);
        let record = (step.action == Action::Place).then(|| {
            let k = nth_place.entry(obj.as_str()).or_default();
            let n = place_steps(obj);
            let at = (own.len() + *k).checked_sub(n);
            *k += 1;
            at.and_then(|i| own.get(i).copied())
        });
        let placed = |f: &dyn Fn(&PlaceRecord) -> bool| record.flatten().is_some_and(f);
        let ok = match (step.action, step.destination.as_ref().map(|d| d.name())) {
            (Action::Handover, _) => events
                .iter()
                .any(|e| matches!(e, WorldEvent::HandedOver(h) if &h.object == obj)),
            (_, Some("table")) => placed(&|p| p.support == "table"),
            (_, Some("cabinet")) => placed(&|p| p.support == "shelf"),
            (_, Some(container)) => {
                placed(&|p| p.inside.as_deref() == Some(container) || p.support == container)
            }
            _ => false,
        };
        if !ok {
            world_ok = false;
            let ended = events.iter().rev().find_map(|e| match e {
                WorldEvent::Placed(p) if &p.object == obj => Some(match &p.inside {
                    Some(c) => format!("in the {c}"),
                    None => format!("on the {}", p.support),
                }),
                _ => None,
            });
            why.get_or_insert_with(|| {
                format!(
                    "{} of {obj} did not end where asked ({})",
                    step.action,
                    ended.as_deref().unwrap_or("not placed")
                )
            });
        }
    }
    trial.success = report.success() && world_ok && trial.pcl && trial.gpd;
    trial.why = if trial.success {
        None
    } else {
        why.or(Some("unknown".into()))
    };
    Ok(trial)
}

/// Table 5 as text with the paper's success rates beside ours.
pub fn e2e_table(report: &E2eReport) -> String {
    let mut out = format!(
        "{:<10} {:>6} {:>7} {:>7} {:>7} {:>9} {:>7}\n",
        "level", "trials", "PaI", "PCL", "GPD", "success", "paper"
    );
    for (i, level) in ["simple", "ordinary", "complex"].iter().enumerate() {
        if let Some(l) = report.levels.get(*level) {
            out.push_str(&format!(
                "{:<10} {:>6} {:>6.0}% {:>6.0}% {:>6.0}% {:>8.0}% {:>6.0}%\n",
                level,
                l.trials,
                l.pai * 100.0,
                l.pcl * 100.0,
                l.gpd * 100.0,
                l.success * 100.0,
                PAPER_TABLE5_SUCCESS[i] * 100.0
            ));
        }
    }
    out
}
