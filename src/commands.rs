//! The implementations of the `langgrasp` subcommands.

use crate::{
    CalibrateArgs, DemoArgs, EvalE2eArgs, EvalIntentArgs, EvalLocalizationArgs, FinetuneArgs,
    RunArgs, SceneArgs,
};
use indicatif::{ProgressBar, ProgressStyle};
use langgrasp::config::{Config, Strategy};
use langgrasp::core::pipeline::{ExecutionReport, StepOutcome};
use langgrasp::core::reference::RecordingArm;
use langgrasp::core::{
    Action, CameraInfo, Dialogue, Grasp, IntentParser, LangGrasp, Mask, PartSegmenter,
    PipelineEvent, Plan, RgbdFrame, SceneContext, TurnReason, catalog,
};
use langgrasp::llm::chat::{ChatConfig, ChatIntentParser};
use langgrasp::llm::commonsense::CommonsenseParser;
use langgrasp::llm::harness;
use langgrasp::pcl::{KernelShape, StructuringElement, dilate};
use langgrasp::session::SimSession;
use langgrasp::sim::{
    MeshFormat, MeshFrame, SceneSpec, SimCamera, SimWorld, WorldEvent, save_frame,
};
use serde_json::json;
use std::io::{BufRead, IsTerminal, Write};
use std::path::Path;
use std::process::ExitCode;
use std::sync::Arc;

type CliResult = Result<ExitCode, Box<dyn std::error::Error>>;

fn progress_bar(total: usize, what: &str) -> ProgressBar {
    let pb = ProgressBar::new(total as u64);
    if let Ok(style) =
        ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} ({elapsed}, eta {eta})")
    {
        pb.set_style(style.progress_chars("=> "));
    }
    pb.set_message(what.to_string());
    pb
}

fn print_event(e: &PipelineEvent) {
    match e {
        PipelineEvent::StepStarted {
            step,
            action,
            target,
        } => {
            let part = target
                .part
                .as_ref()
                .map(|p| format!(" ({p})"))
                .unwrap_or_default();
            eprintln!("  [step {step}] {action} {}{part}", target.object);
        }
        PipelineEvent::Segmented {
            instances,
            part_fallback,
            ..
        } => eprintln!(
            "    segmented: {instances} instance(s){}",
            if *part_fallback {
                ", part not found: using the whole object"
            } else {
                ""
            }
        ),
        PipelineEvent::Localized {
            region_points,
            context_points,
            ..
        } => eprintln!(
            "    localized: {region_points} region points, {context_points} context points"
        ),
        PipelineEvent::GraspsDetected { count, .. } => {
            eprintln!("    grasps: {count} collision-free")
        }
        PipelineEvent::ArmCommand { command, .. } => eprintln!("    arm: {command}"),
        PipelineEvent::TurnedForPart {
            object,
            part,
            yaw_deg,
            why,
            ..
        } => {
            let seen = match why {
                TurnReason::PartNotInView => format!("the {part} was not in view"),
                TurnReason::NotHeldOnPart => format!("no grasp on the {part} held"),
                _ => format!("no grasp on the {part} as it lay"),
            };
            eprintln!("    {seen}: turned the {object} by {yaw_deg:.0}° to look again")
        }
        _ => {}
    }
}

/// Asks the scripted answers first, then the terminal when allowed.
fn answerer(say: &[String], interactive: bool) -> impl FnMut(&str) -> Option<String> + '_ {
    let mut scripted = say.iter();
    move |q: &str| {
        println!("robot: {q}");
        let a = scripted.next().cloned().or_else(|| {
            if !interactive {
                return None;
            }
            print!("you: ");
            std::io::stdout().flush().ok()?;
            let mut line = String::new();
            std::io::stdin().lock().read_line(&mut line).ok()?;
            Some(line.trim().to_string()).filter(|l| !l.is_empty())
        });
        if let Some(a) = &a {
            println!("user: {a}");
        }
        a
    }
}

fn grasp_json(g: &Grasp) -> serde_json::Value {
    let r = g.pose.rotation.to_rotation_matrix();
    let m = r.matrix();
    let t = g.pose.translation.vector;
    json!({
        "position": [t.x, t.y, t.z],
        "rotation": [[m[(0, 0)], m[(0, 1)], m[(0, 2)]], [m[(1, 0)], m[(1, 1)], m[(1, 2)]], [m[(2, 0)], m[(2, 1)], m[(2, 2)]]],
        "width": g.width_m,
        "depth": g.depth_m,
        "score": g.score,
    })
}

fn report_json(report: &ExecutionReport) -> serde_json::Value {
    let steps: Vec<_> = report
        .steps
        .iter()
        .map(|s| {
            let mut v = json!({
                "step": s.step.step,
                "action": s.step.action.as_str(),
                "object": s.step.target.object,
                "part": s.step.target.part,
            });
            match &s.outcome {
                StepOutcome::Done(r) => {
                    v["status"] = json!("done");
                    if let Some(g) = &r.grasp {
                        v["grasp"] = grasp_json(g);
                        v["alternatives"] = json!(
                            r.alternatives
                                .iter()
                                .skip(1)
                                .map(grasp_json)
                                .collect::<Vec<_>>()
                        );
                    }
                    if let Some(d) = &r.detection {
                        v["region_points"] = json!(d.localization.region.len());
                    }
                }
                StepOutcome::Failed(f) => {
                    v["status"] = json!("failed");
                    v["stage"] = json!(f.stage);
                    v["error"] = json!(f.error.to_string());
                }
                _ => v["status"] = json!("skipped"),
            }
            v
        })
        .collect();
    json!({"success": report.success(), "plan": serde_json::to_value(&report.plan).unwrap_or_default(), "steps": steps})
}

fn print_report(report: &ExecutionReport) {
    for s in &report.steps {
        let part = s
            .step
            .target
            .part
            .as_ref()
            .map(|p| format!(" by the {p}"))
            .unwrap_or_default();
        match &s.outcome {
            StepOutcome::Done(r) => {
                let g = r
                    .grasp
                    .as_ref()
                    .map(|g| {
                        format!(
                            ": grasp score {:.2}, opening {:.1} mm",
                            g.score,
                            g.width_m * 1000.0
                        )
                    })
                    .unwrap_or_default();
                println!(
                    "step {} {} {}{part}: done{g}",
                    s.step.step, s.step.action, s.step.target.object
                );
            }
            StepOutcome::Failed(f) => println!(
                "step {} {} {}: FAILED ({f})",
                s.step.step, s.step.action, s.step.target.object
            ),
            _ => println!(
                "step {} {} {}: skipped",
                s.step.step, s.step.action, s.step.target.object
            ),
        }
    }
}

/// Writes `stepN_action_object.png` (overlay) and `.ply` per step that looked at the scene
/// (`…_failed.png` / `.ply` for a failed step, with the grasps it ranked).
fn write_pictures(
    config: &Config,
    report: &ExecutionReport,
    out: &Path,
) -> Result<Vec<String>, Box<dyn std::error::Error>> {
    std::fs::create_dir_all(out)?;
    let shape = match config.localizer.kernel {
        langgrasp::config::KernelArg::Ellipse => KernelShape::Ellipse,
        langgrasp::config::KernelArg::Square => KernelShape::Square,
    };
    let element = StructuringElement::new(shape, config.localizer.kernel_size_px)?;
    let mut written = Vec::new();
    // the hand as it last closed, drawn again where a place or handover
    // releases the item
    let mut held: Option<Grasp> = None;
    for s in &report.steps {
        if let Some(g) = s.result().and_then(|r| r.grasp.as_ref()) {
            held = Some(g.clone());
        }
        // a failed step that had looked is drawn too, with the grasps it
        // ranked (the ones the arm could not hold among them)
        let (det, ranked, arm_pose, tag) = match (s.result(), s.failure()) {
            (Some(r), _) => match &r.detection {
                Some(d) => (d, &r.alternatives, r.arm_pose, ""),
                None => continue,
            },
            (None, Some(f)) => match &f.detection {
                Some(d) => (&**d, &f.grasps, f.arm_pose.as_deref().copied(), "_failed"),
                None => continue,
            },
            _ => continue,
        };
        let release = matches!(s.step.action, Action::Place | Action::Handover);
        let grasps: std::borrow::Cow<[Grasp]> = match (release, arm_pose, &held) {
            (true, Some(pose), Some(h)) => {
                let hand = Grasp {
                    pose: det.frame.camera_to_world.inverse() * pose,
                    ..h.clone()
                };
                std::iter::once(hand)
                    .chain(ranked.iter().cloned())
                    .collect()
            }
            _ => std::borrow::Cow::Borrowed(ranked.as_slice()),
        };
        let grasps = &*grasps;
        let stem = format!(
            "step{}_{}_{}{tag}",
            s.step.step,
            s.step.action,
            s.step.target.object.replace(' ', "_")
        );
        let dilated: Mask = dilate(&det.segment.mask, &element);
        let img = langgrasp::viz::overlay(
            &det.frame.rgb,
            &det.frame.intrinsics,
            Some(&det.segment.mask),
            Some(&dilated),
            grasps,
            &config.gripper,
        );
        let png = out.join(format!("{stem}.png"));
        langgrasp::core::camera::save_rgb_png(&img, &png)?;
        let ply = out.join(format!("{stem}.ply"));
        let mut f = std::io::BufWriter::new(std::fs::File::create(&ply)?);
        let ctx = det.localization.context.as_ref();
        langgrasp::viz::write_scene_ply(
            &mut f,
            &det.localization.region,
            ctx,
            grasps,
            &config.gripper,
        )?;
        written.push(png.display().to_string());
        written.push(ply.display().to_string());
    }
    Ok(written)
}

pub(crate) fn demo(config: &Config, a: DemoArgs) -> CliResult {
    let mut cfg = config.clone();
    if a.no_noise {
        cfg.sim.noise = false;
    }
    let kind: langgrasp::core::SceneKind = a.scene.into();
    let objects = if !a.objects.is_empty() {
        Some(a.objects.clone())
    } else if a.random {
        None
    } else {
        let items: &[&str] = match kind {
            langgrasp::core::SceneKind::Table => {
                &["hammer", "banana", "mug", "pen", "scissors", "apple"]
            }
            _ => &[
                "basket",
                "apple",
                "orange",
                "water bottle",
                "mug",
                "screwdriver",
            ],
        };
        Some(items.iter().map(|s| s.to_string()).collect())
    };
    let spec = SceneSpec {
        kind,
        seed: a.seed,
        objects,
        count: None,
    };
    let session = SimSession::with_observer(
        &cfg,
        &spec,
        SimSession::offline_parser(),
        Some(Box::new(print_event)),
    )?;
    println!(
        "scene: {} ({})",
        session.scene.objects.join(", "),
        spec.kind.as_str()
    );
    println!("user: {}", a.instruction);
    let mut dialogue = Dialogue::from_user(&a.instruction);
    let interactive = !a.non_interactive && std::io::stdin().is_terminal();
    let plan = match session.converse(&mut dialogue, &mut answerer(&a.say, interactive)) {
        Ok(p) => p,
        Err(e) => {
            println!("robot: {e}");
            return Ok(ExitCode::from(2));
        }
    };
    println!("plan:\n{}", plan.to_json_pretty());
    let report = session.execute(&plan)?;
    print_report(&report);
    for e in session.world.events() {
        if let WorldEvent::HandedOver(h) = e {
            println!(
                "handover: the {} held by its {}; its {} points at the user",
                h.object, h.grasped_part, h.part_toward_user
            );
        }
    }
    let files = write_pictures(&cfg, &report, &a.out)?;
    if !files.is_empty() {
        println!("pictures: {}", files.join(", "));
    }
    if let Some(path) = &a.json {
        let mut v = report_json(&report);
        v["dialogue"] = serde_json::to_value(&dialogue)?;
        std::fs::write(path, serde_json::to_string_pretty(&v)?)?;
    }
    Ok(if report.success() {
        println!("done.");
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

fn labels_in_dir(dir: &Path) -> Result<Vec<String>, Box<dyn std::error::Error>> {
    let mut names = Vec::new();
    for entry in std::fs::read_dir(dir)? {
        let name = entry?.file_name().to_string_lossy().to_string();
        let Some(stem) = name.strip_suffix(".png") else {
            continue;
        };
        let object = stem.split('.').next().unwrap_or(stem);
        let object = match object.rsplit_once('_') {
            Some((o, k)) if k.chars().all(|c| c.is_ascii_digit()) => o,
            _ => object,
        };
        let object = object.replace('_', " ");
        if catalog::object(&object).is_some() && !names.contains(&object) {
            names.push(object);
        }
    }
    names.sort();
    Ok(names)
}

fn load_parser(llm: Option<&Path>) -> Result<Box<dyn IntentParser>, Box<dyn std::error::Error>> {
    Ok(match llm {
        Some(p) => {
            let text = std::fs::read_to_string(p)?;
            let cfg: ChatConfig = if text.trim_start().starts_with('{') {
                serde_json::from_str(&text)?
            } else {
                toml::from_str(&text)?
            };
            Box::new(ChatIntentParser::new(cfg)?)
        }
        None => Box::new(CommonsenseParser::new()),
    })
}

pub(crate) fn run(config: &Config, a: RunArgs) -> CliResult {
    let info = CameraInfo::load(&a.intrinsics)?;
    let rgb = langgrasp::core::camera::load_rgb_png(&a.rgb)?;
    let depth = langgrasp::core::DepthImage::load_png(&a.depth, info.depth_scale)?;
    let mut frame = RgbdFrame::new(
        rgb,
        depth,
        info.intrinsics,
        config.camera.camera_to_world()?,
    )?;
    if config.camera.auto_level {
        frame.camera_to_world = langgrasp::realcam::level_from_table(&frame)?;
    }
    let (segmenter, mut objects): (Box<dyn PartSegmenter>, Vec<String>) = match &a.mask_dir {
        Some(dir) => (
            Box::new(langgrasp::seg::MaskFileSegmenter::from_dir(dir.clone())),
            labels_in_dir(dir)?,
        ),
        None if a.color_segmenter => (Box::new(langgrasp::seg::ColorSegmenter::new()), Vec::new()),
        None => {
            return Err("give --mask-dir DIR (masks named by label) or --color-segmenter".into());
        }
    };
    if !a.objects.is_empty() {
        objects = a.objects.clone();
    }
    if objects.is_empty() {
        return Err("no objects known in the scene: name them with --objects".into());
    }
    let arm = Arc::new(RecordingArm::new(config.pipeline.workspace));
    let mut pc = config.pipeline.clone();
    pc.top_k = a.top_k.max(1);
    // a recorded frame cannot show an object turned round
    pc.turn_for_hidden_part = false;
    let lg = LangGrasp::builder()
        .parser(load_parser(a.llm.as_deref())?)
        .segmenter(config.segmenter.wrap(segmenter)?)
        .localizer(config.localizer.build()?)
        .detector(config.detector.build(config.gripper)?)
        .gripper(config.gripper)
        .arm(arm.clone())
        .config(pc)
        .observer(print_event)
        .build()?;
    let scene = SceneContext {
        objects,
        kind: None,
        image: Some(frame.rgb.clone()),
        description: None,
    };
    println!("scene: {}", scene.objects.join(", "));
    println!("user: {}", a.instruction);
    let mut dialogue = Dialogue::from_user(&a.instruction);
    let interactive = std::io::stdin().is_terminal();
    let plan: Plan = match lg.converse(&scene, &mut dialogue, &mut answerer(&a.say, interactive)) {
        Ok(p) => p,
        Err(e) => {
            println!("robot: {e}");
            return Ok(ExitCode::from(2));
        }
    };
    println!("plan:\n{}", plan.to_json_pretty());
    let report = lg.execute(&plan, &scene, &frame)?;
    print_report(&report);
    let v = report_json(&report);
    if let Some(path) = &a.json {
        std::fs::write(path, serde_json::to_string_pretty(&v)?)?;
    }
    if let Some(path) = &a.graspnet {
        let mut rows = Vec::new();
        for s in &report.steps {
            if let Some(r) = s.result() {
                rows.extend(langgrasp::grasp::npy::grasps_to_rows(
                    &r.alternatives,
                    s.step.step as f32,
                ));
            }
        }
        std::fs::write(path, langgrasp::grasp::npy::encode_graspnet_npy(&rows))?;
    }
    if let Some(out) = &a.out {
        write_pictures(config, &report, out)?;
    }
    Ok(if report.success() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

pub(crate) fn eval_intent(_config: &Config, a: EvalIntentArgs) -> CliResult {
    let cases = harness::load_cases(&a.cases)?;
    let parser = load_parser(a.llm.as_deref())?;
    let report = harness::evaluate(parser.as_ref(), &cases);
    println!("{}", report.table());
    if let Some(p) = &a.json {
        report.write_json(p)?;
    }
    Ok(ExitCode::SUCCESS)
}

pub(crate) fn eval_localization(config: &Config, a: EvalLocalizationArgs) -> CliResult {
    let pb = progress_bar(
        langgrasp::eval::TABLE4_TARGETS.len() * a.trials,
        "Table 4 trials",
    );
    let rows = langgrasp::eval::localization_experiment(
        config,
        &Strategy::ALL,
        a.trials,
        a.seed,
        &mut |d, _| pb.set_position(d as u64),
    )?;
    pb.finish_and_clear();
    println!("{}", langgrasp::eval::localization_table(&rows));
    if let Some(p) = &a.json {
        std::fs::write(
            p,
            serde_json::to_string_pretty(
                &json!({ "trials": a.trials, "seed": a.seed, "rows": rows }),
            )?,
        )?;
    }
    Ok(ExitCode::SUCCESS)
}

pub(crate) fn eval_e2e(config: &Config, a: EvalE2eArgs) -> CliResult {
    let cases = harness::load_cases(&a.cases)?;
    let per_level = 15;
    let pb = progress_bar(0, "Table 5 trials");
    let report = langgrasp::eval::e2e_experiment(
        config,
        &cases,
        per_level,
        a.trials_per_case,
        a.seed,
        &mut |d, t| {
            pb.set_length(t as u64);
            pb.set_position(d as u64)
        },
    )?;
    pb.finish_and_clear();
    println!("{}", langgrasp::eval::e2e_table(&report));
    if let Some(p) = &a.json {
        std::fs::write(p, serde_json::to_string_pretty(&report)?)?;
    }
    Ok(ExitCode::SUCCESS)
}

pub(crate) fn scene(config: &Config, a: SceneArgs) -> CliResult {
    let spec = SceneSpec {
        kind: a.kind.into(),
        seed: a.seed,
        objects: (!a.objects.is_empty()).then(|| a.objects.clone()),
        count: None,
    };
    let world = Arc::new(SimWorld::from_spec(&spec)?.with_gripper(config.gripper)?);
    let noise = (config.sim.noise && !a.no_noise).then(langgrasp::sim::NoiseModel::default);
    let camera = SimCamera::new(world.clone())
        .with_resolution(config.sim.width, config.sim.height)?
        .with_noise(noise);
    let frame = camera.capture_frame()?;
    std::fs::create_dir_all(&a.out)?;
    let files = save_frame(&frame, &a.out, "frame")?;
    world.scene().save(a.out.join("scene.json"))?;
    let meshes = world.export_meshes(a.out.join("meshes"), MeshFrame::World, MeshFormat::Ply)?;
    println!(
        "scene: {} ({})",
        world.scene().object_names().join(", "),
        spec.kind.as_str()
    );
    println!(
        "wrote {} {} {} {} and {} meshes to {}",
        files.rgb.display(),
        files.depth.display(),
        files.intrinsics.display(),
        files.pose.display(),
        meshes.len(),
        a.out.display()
    );
    Ok(ExitCode::SUCCESS)
}

pub(crate) fn finetune(a: FinetuneArgs) -> CliResult {
    use langgrasp::llm::finetune::{DatasetBuilder, FinetuneConfig};
    let cases = harness::load_cases(&a.cases)?;
    let mut b = DatasetBuilder::new(FinetuneConfig {
        validation_fraction: a.validation_fraction,
        seed: a.seed,
        include_image: a.images,
    });
    b.add_cases(&cases, &CommonsenseParser::new());
    let ds = b.build();
    std::fs::create_dir_all(&a.out)?;
    ds.write(a.out.join("train.jsonl"), a.out.join("validation.jsonl"))?;
    println!("{}", ds.stats.table());
    println!(
        "wrote {} training and {} validation dialogues to {}",
        ds.train.len(),
        ds.validation.len(),
        a.out.display()
    );
    Ok(ExitCode::SUCCESS)
}

pub(crate) fn calibrate(
    config: &Config,
    a: CalibrateArgs,
    config_path: Option<&Path>,
) -> CliResult {
    let r = langgrasp::core::calibration::calibrate_file(&a.pairs)?;
    let t = r.camera_to_gripper.translation.vector;
    let q = r.camera_to_gripper.rotation;
    println!(
        "camera → gripper: translation [{:.5}, {:.5}, {:.5}] m, rotation xyzw [{:.6}, {:.6}, {:.6}, {:.6}]",
        t.x, t.y, t.z, q.i, q.j, q.k, q.w
    );
    println!(
        "residuals: {:.4}° rotation, {:.2} mm translation over {} motions of {} stations",
        r.rotation_residual_deg,
        r.translation_residual_m * 1000.0,
        r.motions_used,
        r.pairs_used
    );
    if let Some(path) = a.write_config.as_deref().or(config_path) {
        let mut c = if path.exists() {
            Config::load(path)?
        } else {
            config.clone()
        };
        c.camera.camera_to_gripper = Some(langgrasp::config::PoseConfig {
            translation_m: [t.x as f32, t.y as f32, t.z as f32],
            rotation_xyzw: [q.i as f32, q.j as f32, q.k as f32, q.w as f32],
        });
        std::fs::write(path, c.to_toml()?)?;
        println!("wrote camera.camera_to_gripper into {}", path.display());
    }
    Ok(ExitCode::SUCCESS)
}
