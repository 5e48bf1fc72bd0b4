//! A multi-step plan: "put the food into the basket" becomes one grasp /
//! place pair per food item in view, executed on the simulated table.
//!
//! `cargo run --release --example tidy_the_table`

use langgrasp::config::Config;
use langgrasp::core::pipeline::StepOutcome;
use langgrasp::core::{Dialogue, SceneKind};
use langgrasp::session::SimSession;
use langgrasp::sim::{SceneSpec, WorldEvent};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let spec = SceneSpec::with_objects(
        SceneKind::Table,
        11,
        ["basket", "apple", "orange", "fruit knife", "spoon", "bowl"],
    );
    let session = SimSession::new(&Config::default(), &spec, SimSession::offline_parser())?;
    let mut dialogue = Dialogue::from_user("Put the food into the basket.");
    let plan = session.converse(&mut dialogue, &mut |_| None)?;
    println!("plan ({} steps): {}", plan.steps.len(), plan.task);
    for s in &plan.steps {
        let dest = s
            .destination
            .as_ref()
            .map(|d| format!(" -> {}", d.name()))
            .unwrap_or_default();
        println!("  {}. {} {}{dest}", s.step, s.action, s.target.object);
    }
    let report = session.execute(&plan)?;
    for s in &report.steps {
        let status = match &s.outcome {
            StepOutcome::Done(_) => "done".to_string(),
            StepOutcome::Failed(f) => format!("failed: {f}"),
            _ => "skipped".to_string(),
        };
        println!(
            "step {} {} {}: {status}",
            s.step.step, s.step.action, s.step.target.object
        );
    }
    // Where everything ended up in the simulated world.
    for e in session.world.events() {
        if let WorldEvent::Placed(p) = e {
            println!(
                "{} now rests on the {}{}",
                p.object,
                p.support,
                p.inside
                    .map(|c| format!(", inside the {c}"))
                    .unwrap_or_default()
            );
        }
    }
    Ok(())
}
