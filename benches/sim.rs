//! Criterion benches of the simulator: one 1280×720 frame with labels and
//! noise, and one grasp judgement.
// criterion's macros generate undocumented functions.
#![allow(missing_docs)]
use criterion::{Criterion, criterion_group, criterion_main};
use langgrasp_core::{FrameSource, Grasp, GraspTarget, SceneKind};
use langgrasp_sim::{Scene, SceneObject, SceneSpec, SimCamera, SimWorld};
use nalgebra::{Isometry3, Point3, Vector3};
use std::hint::black_box;
use std::sync::Arc;

fn render(c: &mut Criterion) {
    let spec = SceneSpec {
        count: Some(8),
        ..SceneSpec::new(SceneKind::Table, 42)
    };
    let world = Arc::new(SimWorld::from_spec(&spec).expect("scene"));
    let cam = SimCamera::new(world);
    c.bench_function("render_1280x720_labels_noise", |b| {
        b.iter(|| black_box(cam.capture().expect("frame")))
    });
}

fn judge(c: &mut Criterion) {
    let mut scene = Scene::generate(&SceneSpec::new(SceneKind::Table, 42)).expect("scene");
    scene.objects.retain(|o| o.name != "mug");
    scene.objects.retain(|o| {
        let p = o.pose.translation.vector;
        (p.x - 0.3).abs() > 0.15 || p.y.abs() > 0.15
    });
    scene.objects.push(SceneObject {
        name: "mug".into(),
        pose: Isometry3::translation(0.3, 0.0, 0.0),
    });
    let world = SimWorld::new(scene).expect("world");
    let g = Grasp::from_axes(
        Point3::new(0.3, 0.0, 0.08),
        -Vector3::z(),
        Vector3::y(),
        0.084,
        0.02,
        0.02,
    )
    .expect("grasp");
    let t = GraspTarget {
        object: "mug".into(),
        part: Some("body".into()),
    };
    assert!(world.judge_grasp(&g, &t, 0.5).is_success());
    c.bench_function("judge_grasp", |b| {
        b.iter(|| black_box(world.judge_grasp(&g, &t, 0.5)))
    });
}

criterion_group!(benches, render, judge);
criterion_main!(benches);
