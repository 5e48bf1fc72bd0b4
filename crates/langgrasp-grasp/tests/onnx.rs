//! `OnnxGraspDetector` with the real ONNX Runtime and the tiny committed
//! models of `tests/models` (see `make_tiny_grasp_model.py` there).
//!
//! The runtime library comes from `LANGGRASP_ORT_DYLIB` (for example
//! `.../onnxruntime/capi/libonnxruntime.so.1.31.1` from the PyPI wheel
//! `onnxruntime==1.31.1`); tests that need it print a notice and pass when
//! it is unset.
#![cfg(feature = "onnx")]

mod common;

use common::*;
use langgrasp_core::{GraspDetector, Gripper, Localization};
use langgrasp_grasp::{GraspError, OnnxConfig, OnnxGraspDetector};
use nalgebra::{Point3, Vector3};
use std::path::PathBuf;

fn model(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/models")
        .join(name)
}

fn runtime() -> Option<PathBuf> {
    match std::env::var_os("LANGGRASP_ORT_DYLIB") {
        Some(p) => Some(PathBuf::from(p)),
        None => {
            eprintln!("LANGGRASP_ORT_DYLIB is unset: skipping the ONNX Runtime test");
            None
        }
    }
}

#[test]
fn missing_runtime_or_model_is_a_typed_error() {
    let e = OnnxGraspDetector::new(OnnxConfig::new(
        model("tiny_grasp.onnx"),
        "/nonexistent/libonnxruntime.so.1.31.1",
    ))
    .unwrap_err();
    assert!(matches!(e, GraspError::Runtime { .. }), "{e}");
    let Some(rt) = runtime() else { return };
    let e = OnnxGraspDetector::new(OnnxConfig::new(model("missing.onnx"), &rt)).unwrap_err();
    assert!(matches!(e, GraspError::Model { .. }), "{e}");
    // a file that is not a model
    let e = OnnxGraspDetector::new(OnnxConfig::new(model("make_tiny_grasp_model.py"), &rt))
        .unwrap_err();
    assert!(matches!(e, GraspError::Model { .. }), "{e}");
}

#[test]
fn wrong_shapes_are_typed_errors() {
    let Some(rt) = runtime() else { return };
    let e = OnnxGraspDetector::new(OnnxConfig::new(model("tiny_grasp_bad_output.onnx"), &rt))
        .unwrap_err();
    match e {
        GraspError::Shape { tensor, got, .. } => {
            assert_eq!(tensor, "grasps");
            assert_eq!(got, vec![1, 256, 16]);
        }
        other => panic!("{other}"),
    }
    let mut cfg = OnnxConfig::new(model("tiny_grasp.onnx"), &rt);
    cfg.num_points = Some(100);
    assert!(matches!(
        OnnxGraspDetector::new(cfg),
        Err(GraspError::Shape { .. })
    ));
    let mut cfg = OnnxConfig::new(model("tiny_grasp.onnx"), &rt);
    cfg.input_name = Some("xyz".into());
    assert!(matches!(
        OnnxGraspDetector::new(cfg),
        Err(GraspError::Model { .. })
    ));
    let d = OnnxGraspDetector::new(OnnxConfig::new(model("tiny_grasp.onnx"), &rt)).unwrap();
    assert!(matches!(
        d.infer(&[[0.0; 3]; 10]),
        Err(GraspError::InvalidInput { .. })
    ));
}

/// The tiny model proposes one grasp per input point (centred on it,
/// approaching along +z, closing along +x, 5 cm wide). On a thin vertical
/// rod in front of a box, the grasps next to the box are filtered out.
#[test]
fn detects_with_the_real_runtime() {
    let Some(rt) = runtime() else { return };
    let d = OnnxGraspDetector::new(OnnxConfig::new(model("tiny_grasp.onnx"), &rt)).unwrap();
    assert_eq!(d.num_points(), 256);
    // raw inference: rows are the documented function of the points
    let pts: Vec<[f32; 3]> = (0..256).map(|i| [i as f32 * 1e-3, 0.01, 0.5]).collect();
    let rows = d.infer(&pts).unwrap();
    assert_eq!(rows.len(), 256);
    assert!((rows[7][0] - 0.5).abs() < 1e-6);
    assert_eq!(&rows[7][13..16], &pts[7]);

    let mut intent = intent("pen");
    intent.camera_position = Point3::origin();
    intent.up = -Vector3::y();
    let rod = {
        let mut pts = Vec::new();
        for i in 0..60 {
            for k in 0..9 {
                let t = -std::f32::consts::FRAC_PI_2 + std::f32::consts::PI * k as f32 / 8.0;
                pts.push(Point3::new(
                    0.006 * t.sin(),
                    -0.06 + 0.002 * i as f32,
                    0.5 - 0.006 * t.cos(),
                ));
            }
        }
        langgrasp_core::PointCloud::from_points(pts)
    };
    // a block to the right of the rod's lower half: its points sit where
    // the right finger goes
    let slabs: Vec<_> = (0..11)
        .map(|k| plane_x(0.026 + 0.002 * k as f32, (0.0, 0.06), (0.48, 0.52), 0.002))
        .collect();
    let mut ctx = rod.clone();
    for s in &slabs {
        ctx.points.extend_from_slice(&s.points);
    }
    let loc = Localization {
        region: rod.clone(),
        context: Some(ctx.clone()),
        target: None,
    };
    let grasps = d.detect(&loc, &intent).unwrap();
    assert!(!grasps.is_empty());
    let gripper = Gripper::default();
    for g in &grasps {
        assert!(hits(g, &gripper, &ctx.points).is_none());
        assert!(g.approach().dot(&Vector3::z()) > 0.999);
        assert!(g.closing_axis().dot(&Vector3::x()) > 0.999);
        assert!(
            g.center().y < -0.009,
            "grasps beside the block are filtered out"
        );
        assert_eq!(g.target.as_ref().unwrap().object, "pen");
    }
    // NMS: 2 cm / 30°, same orientation everywhere → centres ≥ 2 cm apart
    for i in 0..grasps.len() {
        for j in i + 1..grasps.len() {
            assert!((grasps[i].center() - grasps[j].center()).norm() >= 0.02);
        }
    }
    // deterministic
    assert_eq!(grasps, d.detect(&loc, &intent).unwrap());
}
