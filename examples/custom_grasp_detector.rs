//! Implementing `GraspDetector` in one file and plugging it into the
//! pipeline: a deliberately simple top-down detector that grasps the target
//! points' centroid across their narrowest horizontal extent. Swap in your
//! own network here.
//!
//! `cargo run --release --example custom_grasp_detector`

use langgrasp::config::Config;
use langgrasp::core::nalgebra::{Matrix3, SymmetricEigen, Vector3};
use langgrasp::core::{
    Dialogue, Grasp, GraspDetector, GraspIntent, LangGrasp, Localization, Result, SceneKind,
};
use langgrasp::seg::SimSegmenter;
use langgrasp::sim::{SceneSpec, SimArm, SimCamera, SimWorld};
use std::sync::Arc;

/// Grasps from above, closing across the target's narrowest horizontal axis.
struct TopDown;

impl GraspDetector for TopDown {
    fn name(&self) -> &str {
        "top-down"
    }

    fn detect(&self, loc: &Localization, intent: &GraspIntent) -> Result<Vec<Grasp>> {
        // Only the points on the requested object / part.
        let pts: Vec<_> = (0..loc.region.len())
            .filter(|&i| loc.is_target(i))
            .map(|i| loc.region.points[i])
            .collect();
        if pts.len() < 10 {
            return Ok(vec![]); // an explicit "no grasp"
        }
        let n = pts.len() as f32;
        let c = pts.iter().fold(Vector3::zeros(), |s, p| s + p.coords) / n;
        // Horizontal covariance (project out the up direction).
        let up = intent.up.normalize();
        let mut cov = Matrix3::zeros();
        for p in &pts {
            let d = p.coords - c;
            let d = d - up * d.dot(&up);
            cov += d * d.transpose();
        }
        let eig = SymmetricEigen::new(cov / n);
        // The eigenvector with the smallest non-vertical spread is the closing axis.
        let mut order: Vec<usize> = (0..3)
            .filter(|&i| eig.eigenvectors.column(i).dot(&up).abs() < 0.5)
            .collect();
        order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
        let Some(&i) = order.first() else {
            return Ok(vec![]);
        };
        let closing: Vector3<f32> = eig.eigenvectors.column(i).into_owned();
        let width: f32 = pts
            .iter()
            .map(|p| (p.coords - c).dot(&closing).abs())
            .fold(0.0, f32::max)
            * 2.0
            + 0.01;
        if width > 0.085 {
            return Ok(vec![]);
        }
        let top = pts
            .iter()
            .map(|p| p.coords.dot(&up))
            .fold(f32::MIN, f32::max);
        let center = c + up * (top - c.dot(&up) - 0.01);
        let g = Grasp::from_axes(center.into(), -up, closing, width, 0.02, 0.02)?;
        Ok(vec![Grasp { score: 1.0, ..g }])
    }
}

fn main() -> std::result::Result<(), Box<dyn std::error::Error>> {
    let config = Config::default();
    let spec = SceneSpec::with_objects(
        SceneKind::Table,
        5,
        ["banana", "mug", "pen", "apple", "sponge"],
    );
    let world = Arc::new(SimWorld::from_spec(&spec)?);
    let camera = SimCamera::new(world.clone());
    let pipeline = LangGrasp::builder()
        .parser(langgrasp::llm::commonsense::CommonsenseParser::new())
        .segmenter(SimSegmenter::new())
        .localizer(config.localizer.build()?)
        .detector(TopDown) // <- yours
        .arm(SimArm::new(world.clone()))
        .build()?;
    let scene = world.scene_context();
    let mut dialogue = Dialogue::from_user("Pick up the sponge.");
    let report = pipeline.run(&scene, &mut dialogue, &mut |_| None, &camera)?;
    match report.first_failure() {
        None => println!("the top-down detector picked up the sponge"),
        Some((step, f)) => println!("step {} failed: {f}", step.step),
    }
    Ok(())
}
