//! The real-camera path on a recorded frame: the GraspNet example frame (a
//! RealSense D435 looking at a cluttered table), the banana found by the
//! colour segmenter, the camera pose estimated from the table plane, and
//! grasps printed in the camera frame and in GraspNet's layout.
//!
//! The frame is research-only data and is not shipped; pass its folder:
//! `cargo run --release --example real_frames -- ../shared/data/real/graspnet_example`

use langgrasp::config::Config;
use langgrasp::core::nalgebra::Isometry3;
use langgrasp::core::reference::RecordingArm;
use langgrasp::core::{
    CameraInfo, DepthImage, Dialogue, LangGrasp, RgbdFrame, SceneContext, camera,
};
use langgrasp::seg::ColorSegmenter;
use std::path::PathBuf;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let dir = PathBuf::from(
        std::env::args()
            .nth(1)
            .unwrap_or_else(|| "../shared/data/real/graspnet_example".into()),
    );
    if !dir.join("color.png").exists() {
        eprintln!(
            "no frame at {}: pass the folder of color.png, depth.png and intrinsics.json",
            dir.display()
        );
        return Ok(());
    }
    let info = CameraInfo::load(dir.join("intrinsics.json"))?;
    let rgb = camera::load_rgb_png(dir.join("color.png"))?;
    let depth = DepthImage::load_png(dir.join("depth.png"), info.depth_scale)?;
    let mut frame = RgbdFrame::new(rgb, depth, info.intrinsics, Isometry3::identity())?;
    frame.camera_to_world = langgrasp::realcam::level_from_table(&frame)?;
    println!(
        "camera height above the table: {:.3} m",
        frame.camera_to_world.translation.vector.z
    );

    let config = Config::default();
    let arm = std::sync::Arc::new(RecordingArm::new(config.pipeline.workspace));
    let pipeline = LangGrasp::builder()
        .parser(langgrasp::llm::commonsense::CommonsenseParser::new())
        .segmenter(ColorSegmenter::new())
        .localizer(config.localizer.build()?)
        .detector(config.detector.build(config.gripper)?)
        .arm(arm.clone())
        .build()?;
    let scene = SceneContext::from_objects(["banana", "cup", "water bottle"], None);
    let mut dialogue = Dialogue::from_user("Hand me the banana.");
    let report = pipeline.run(&scene, &mut dialogue, &mut |_| None, &frame)?;
    for s in &report.steps {
        if let Some(g) = s.result().and_then(|r| r.grasp.as_ref()) {
            let t = g.center();
            println!(
                "step {}: grasp at ({:.3}, {:.3}, {:.3}) m in the camera frame, opening {:.1} mm, score {:.2}",
                s.step.step,
                t.x,
                t.y,
                t.z,
                g.width_m * 1000.0,
                g.score
            );
            println!("GraspNet row: {:?}", g.to_graspnet(0.0));
        } else if let Some(f) = s.failure() {
            println!("step {}: {f}", s.step.step);
        }
    }
    println!(
        "arm commands recorded (nothing moved): {}",
        arm.commands().len()
    );
    Ok(())
}
