//! The paper's Fig. 1 cases on the embedded default: "hand me the banana",
//! "hand me the hammer" (held by the head, so the handle faces you) and
//! "I need to drive a nail".
//!
//! `cargo run --release --example hand_me_the_hammer`

use langgrasp::config::Config;
use langgrasp::core::pipeline::StepOutcome;
use langgrasp::core::{Dialogue, SceneKind};
use langgrasp::session::SimSession;
use langgrasp::sim::{SceneSpec, WorldEvent};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let objects = ["hammer", "banana", "mug", "pen", "scissors", "apple"];
    for (seed, instruction) in [
        (1, "Hand me the banana."),
        (2, "Hand me the hammer."),
        (3, "I need to drive a nail."),
    ] {
        // A fresh simulated table for each request.
        let spec = SceneSpec::with_objects(SceneKind::Table, seed, objects);
        let session = SimSession::new(&Config::default(), &spec, SimSession::offline_parser())?;
        let mut dialogue = Dialogue::from_user(instruction);
        println!("user: {instruction}");
        let plan = session.converse(&mut dialogue, &mut |q| {
            println!("robot: {q}");
            None
        })?;
        println!("plan: {}", plan.to_json());
        let report = session.execute(&plan)?;
        for s in &report.steps {
            match &s.outcome {
                StepOutcome::Done(r) => {
                    let grasp = r.grasp.as_ref().map(|g| {
                        format!(" (grasp score {:.2}, width {:.3} m)", g.score, g.width_m)
                    });
                    println!(
                        "  step {} {} {}: ok{}",
                        s.step.step,
                        s.step.action,
                        s.step.target.object,
                        grasp.unwrap_or_default()
                    );
                }
                StepOutcome::Failed(f) => {
                    println!("  step {} {}: FAILED at {f}", s.step.step, s.step.action)
                }
                _ => println!("  step {} skipped", s.step.step),
            }
        }
        // What the simulated user received, and which end points at them.
        for e in session.world.events() {
            if let WorldEvent::HandedOver(h) = e {
                println!(
                    "  handed over the {} held by the {}; the {} points at the user",
                    h.object, h.grasped_part, h.part_toward_user
                );
            }
        }
        println!();
    }
    Ok(())
}
