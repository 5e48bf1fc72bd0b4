//! The `langgrasp` command: the main job on the embedded default (a
//! simulated scene), the real-camera path on recorded frames, the paper's
//! experiments, scene export, fine-tuning data and hand-eye calibration.

use clap::{Args, Parser, Subcommand, ValueEnum};
use std::path::PathBuf;
use std::process::ExitCode;

mod commands;

/// Language-interactive, part-level robot grasping (LangGrasp).
///
/// A person says what they need ("I need to drive a nail"); langgrasp works
/// out which object and which part to hold (the hammer, by its head, so the
/// handle faces the person), finds that part in the RGB-D image, dilates its
/// mask into a region point cloud, detects a collision-free 6-DoF grasp and
/// executes it on an arm.
///
/// Start with `langgrasp demo "I need to drive a nail"`: everything runs on
/// the embedded default (a simulated table scene, the offline parser, the
/// simulated arm) with no GPU, no API key and no download.
#[derive(Parser, Debug)]
#[command(name = "langgrasp", version, about, long_about, max_term_width = 100)]
struct Cli {
    /// A TOML or JSON config (camera, gripper, workspace, localizer,
    /// detector, LLM endpoint). `langgrasp config` prints the defaults.
    #[arg(long, global = true, value_name = "FILE")]
    config: Option<PathBuf>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Run the whole pipeline on a simulated scene (the embedded default).
    ///
    /// Prints the dialogue, the JSON plan and each step's outcome, and
    /// writes an overlay PNG and a PLY per step into --out.
    ///
    /// Examples:
    ///   langgrasp demo "I need to drive a nail"
    ///   langgrasp demo --scene cabinet "Put the food into the basket."
    ///   langgrasp demo "Give me a fruit." --say "The yellow one."
    Demo(DemoArgs),
    /// Run on recorded RGB-D frames from a real camera (files in, grasps out).
    ///
    /// Example:
    ///   langgrasp run --rgb color.png --depth depth.png --intrinsics cam.json
    ///       --mask-dir masks/ "hand me the banana" --json grasps.json --graspnet grasps.npy
    Run(RunArgs),
    /// Reproduce the paper's experiments (Tables 3, 4 and 5).
    #[command(subcommand)]
    Eval(EvalCommand),
    /// Generate a simulated scene and export its frame (PNGs, intrinsics,
    /// label maps, meshes) for use outside the project.
    Scene(SceneArgs),
    /// Build an OpenAI chat fine-tuning JSONL from benchmark cases.
    FinetuneData(FinetuneArgs),
    /// Solve hand-eye calibration (AX = XB) from recorded pose pairs.
    Calibrate(CalibrateArgs),
    /// Print the default config (TOML) with every field.
    Config,
}

#[derive(Args, Debug)]
pub(crate) struct DemoArgs {
    /// What the user says (the first turn).
    pub(crate) instruction: String,
    /// Further user turns, answering the robot's questions in order.
    #[arg(long = "say", value_name = "TEXT")]
    pub(crate) say: Vec<String>,
    /// The platform.
    #[arg(long, value_enum, default_value_t = SceneArg::Table)]
    pub(crate) scene: SceneArg,
    /// Scene seed (the same seed gives the same scene).
    #[arg(long, default_value_t = 7)]
    pub(crate) seed: u64,
    /// The scene's objects (comma separated canonical names). Default: the
    /// paper's Fig. 1 items (table: hammer, banana, mug, pen, scissors,
    /// apple; cabinet: basket, apple, orange, water bottle, mug, screwdriver).
    #[arg(long, value_delimiter = ',')]
    pub(crate) objects: Vec<String>,
    /// Draw 5 to 8 items at random (from the seed) instead of the default items.
    #[arg(long, conflicts_with = "objects")]
    pub(crate) random: bool,
    /// Where the pictures go.
    #[arg(long, default_value = "out")]
    pub(crate) out: PathBuf,
    /// Also write the run as JSON.
    #[arg(long, value_name = "FILE")]
    pub(crate) json: Option<PathBuf>,
    /// Render without depth noise.
    #[arg(long)]
    pub(crate) no_noise: bool,
    /// Never ask on the terminal; unanswered questions end the run.
    #[arg(long)]
    pub(crate) non_interactive: bool,
}

#[derive(Args, Debug)]
pub(crate) struct RunArgs {
    /// What the user says.
    pub(crate) instruction: String,
    /// Colour image (8-bit PNG).
    #[arg(long)]
    pub(crate) rgb: PathBuf,
    /// Depth image (16-bit PNG, units given by the intrinsics' depth_scale).
    #[arg(long)]
    pub(crate) depth: PathBuf,
    /// Intrinsics JSON: {"width","height","fx","fy","cx","cy","depth_scale"}.
    #[arg(long)]
    pub(crate) intrinsics: PathBuf,
    /// Folder of masks named by label (`banana.png`, 255 = inside).
    #[arg(long, value_name = "DIR")]
    pub(crate) mask_dir: Option<PathBuf>,
    /// Use the colour segmenter (HSV ranges per colour) instead of mask files.
    #[arg(long, conflicts_with = "mask_dir")]
    pub(crate) color_segmenter: bool,
    /// The scene's objects (comma separated); defaults to the mask folder's labels.
    #[arg(long, value_delimiter = ',')]
    pub(crate) objects: Vec<String>,
    /// An LLM endpoint config (TOML/JSON, OpenAI-compatible) instead of the offline parser.
    #[arg(long, value_name = "FILE")]
    pub(crate) llm: Option<PathBuf>,
    /// Further user turns, answering questions in order.
    #[arg(long = "say", value_name = "TEXT")]
    pub(crate) say: Vec<String>,
    /// Write the grasps (camera frame) as JSON.
    #[arg(long, value_name = "FILE")]
    pub(crate) json: Option<PathBuf>,
    /// Write the grasps as a GraspNet 17-column .npy array.
    #[arg(long, value_name = "FILE")]
    pub(crate) graspnet: Option<PathBuf>,
    /// Where the pictures go.
    #[arg(long)]
    pub(crate) out: Option<PathBuf>,
    /// How many ranked grasps to report per step.
    #[arg(long, default_value_t = 5)]
    pub(crate) top_k: usize,
}

#[derive(Subcommand, Debug)]
enum EvalCommand {
    /// Table 3: SU / SO / IG (and CQ) of an intent parser on benchmark cases.
    Intent(EvalIntentArgs),
    /// Table 4: localization strategies in the simulator.
    Localization(EvalLocalizationArgs),
    /// Table 5: end-to-end success per level in the simulator.
    E2e(EvalE2eArgs),
}

#[derive(Args, Debug)]
pub(crate) struct EvalIntentArgs {
    /// Cases (.jsonl in the format of spec/intent-benchmark.md).
    #[arg(long, default_value = "../shared/benchmarks/intent/public.jsonl")]
    pub(crate) cases: PathBuf,
    /// Score an OpenAI-compatible endpoint (config file) instead of the offline parser.
    #[arg(long, value_name = "FILE")]
    pub(crate) llm: Option<PathBuf>,
    /// Write per-level and per-case results as JSON.
    #[arg(long, value_name = "FILE")]
    pub(crate) json: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub(crate) struct EvalLocalizationArgs {
    /// Trials per target and strategy (seeds S, S+1, ...).
    #[arg(long, default_value_t = 10)]
    pub(crate) trials: usize,
    /// First seed.
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    /// Write the table as JSON.
    #[arg(long, value_name = "FILE")]
    pub(crate) json: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub(crate) struct EvalE2eArgs {
    /// Cases (.jsonl); 15 per level are drawn.
    #[arg(long, default_value = "../shared/benchmarks/intent/public.jsonl")]
    pub(crate) cases: PathBuf,
    /// Simulated trials per case (each in a new scene).
    #[arg(long, default_value_t = 1)]
    pub(crate) trials_per_case: usize,
    /// First seed.
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    /// Write per-level results as JSON.
    #[arg(long, value_name = "FILE")]
    pub(crate) json: Option<PathBuf>,
}

#[derive(Args, Debug)]
pub(crate) struct SceneArgs {
    /// The platform.
    #[arg(long, value_enum, default_value_t = SceneArg::Table)]
    pub(crate) kind: SceneArg,
    /// Scene seed.
    #[arg(long, default_value_t = 7)]
    pub(crate) seed: u64,
    /// The scene's objects (comma separated); drawn at random otherwise.
    #[arg(long, value_delimiter = ',')]
    pub(crate) objects: Vec<String>,
    /// Output folder.
    #[arg(long, default_value = "scene")]
    pub(crate) out: PathBuf,
    /// Render without depth noise.
    #[arg(long)]
    pub(crate) no_noise: bool,
}

#[derive(Args, Debug)]
pub(crate) struct FinetuneArgs {
    /// Cases whose dialogues are answered by the teacher (the offline parser).
    #[arg(long, default_value = "../shared/benchmarks/intent/public.jsonl")]
    pub(crate) cases: PathBuf,
    /// Output folder (train.jsonl, validation.jsonl, stats.json).
    #[arg(long, default_value = "finetune")]
    pub(crate) out: PathBuf,
    /// Share of dialogues held out for validation.
    #[arg(long, default_value_t = 0.1)]
    pub(crate) validation_fraction: f64,
    /// Split seed.
    #[arg(long, default_value_t = 0)]
    pub(crate) seed: u64,
    /// Attach a rendered scene image to the first user turn.
    #[arg(long)]
    pub(crate) images: bool,
}

#[derive(Args, Debug)]
pub(crate) struct CalibrateArgs {
    /// Recorded pose pairs (JSON).
    #[arg(long)]
    pub(crate) pairs: PathBuf,
    /// Write the camera-to-gripper transform into this config file.
    #[arg(long, value_name = "FILE")]
    pub(crate) write_config: Option<PathBuf>,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum SceneArg {
    Table,
    Cabinet,
}

impl From<SceneArg> for langgrasp::core::SceneKind {
    fn from(s: SceneArg) -> Self {
        match s {
            SceneArg::Table => langgrasp::core::SceneKind::Table,
            SceneArg::Cabinet => langgrasp::core::SceneKind::Cabinet,
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match dispatch(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e}");
            let mut src = std::error::Error::source(&*e);
            while let Some(s) = src {
                eprintln!("  caused by: {s}");
                src = s.source();
            }
            ExitCode::FAILURE
        }
    }
}

type CliResult = Result<ExitCode, Box<dyn std::error::Error>>;

fn dispatch(cli: Cli) -> CliResult {
    let config = match &cli.config {
        Some(p) => langgrasp::config::Config::load(p)?,
        None => langgrasp::config::Config::default(),
    };
    match cli.command {
        Command::Demo(a) => commands::demo(&config, a),
        Command::Run(a) => commands::run(&config, a),
        Command::Eval(EvalCommand::Intent(a)) => commands::eval_intent(&config, a),
        Command::Eval(EvalCommand::Localization(a)) => commands::eval_localization(&config, a),
        Command::Eval(EvalCommand::E2e(a)) => commands::eval_e2e(&config, a),
        Command::Scene(a) => commands::scene(&config, a),
        Command::FinetuneData(a) => commands::finetune(a),
        Command::Calibrate(a) => commands::calibrate(&config, a, cli.config.as_deref()),
        Command::Config => {
            println!("{}", config.to_toml()?);
            Ok(ExitCode::SUCCESS)
        }
    }
}
