//! Helpers shared by the integration tests: small hand-made frames.
#![allow(dead_code)]

use langgrasp_core::nalgebra::{Isometry3, Rotation3, Translation3, UnitQuaternion};
use langgrasp_core::{
    CameraIntrinsics, DepthImage, GroundTruth, InstanceLabel, Mask, PartLabel, RgbImage, RgbdFrame,
};

/// A pinhole camera of `w × h` pixels.
pub fn intrinsics(w: u32, h: u32) -> CameraIntrinsics {
    CameraIntrinsics::new(
        w,
        h,
        w as f64,
        w as f64,
        (w as f64 - 1.0) / 2.0,
        (h as f64 - 1.0) / 2.0,
    )
    .unwrap()
}

/// A grey frame with depth 1 m everywhere, camera = world.
pub fn plain_frame(w: u32, h: u32) -> RgbdFrame {
    let rgb = RgbImage::from_pixel(w, h, image::Rgb([128, 128, 128]));
    let depth = DepthImage::new(w, h, vec![1000; (w * h) as usize], 0.001).unwrap();
    RgbdFrame::new(rgb, depth, intrinsics(w, h), Isometry3::identity()).unwrap()
}

/// Camera optical frame (x right, y down, z forward) to a world frame with
/// x forward, y left, z up: a camera looking horizontally.
pub fn level_camera() -> Isometry3<f32> {
    let r = Rotation3::from_matrix_unchecked(langgrasp_core::nalgebra::Matrix3::new(
        0.0, 0.0, 1.0, //
        -1.0, 0.0, 0.0, //
        0.0, -1.0, 0.0,
    ));
    Isometry3::from_parts(
        Translation3::new(0.0, 0.0, 1.0),
        UnitQuaternion::from_rotation_matrix(&r),
    )
}

/// An axis-aligned rectangle mask `[u0, u1) × [v0, v1)`.
pub fn rect(w: u32, h: u32, u0: u32, v0: u32, u1: u32, v1: u32) -> Mask {
    Mask::from_fn(w, h, |u, v| (u0..u1).contains(&u) && (v0..v1).contains(&v))
}

/// A labelled object for [`ground_truth`]: its label, its pixels, and its
/// parts (name, pixels).
pub struct Obj {
    pub label: &'static str,
    pub mask: Mask,
    pub parts: Vec<(&'static str, Mask)>,
}

/// Label maps from objects painted in order (later ones occlude earlier).
pub fn ground_truth(w: u32, h: u32, objs: &[Obj]) -> GroundTruth {
    let n = (w * h) as usize;
    let mut instance_ids = vec![0u16; n];
    let mut part_ids = vec![0u16; n];
    let mut instances = Vec::new();
    let mut parts = Vec::new();
    for (k, o) in objs.iter().enumerate() {
        let id = (k + 1) as u16;
        instances.push(InstanceLabel {
            object: o.label.into(),
        });
        for i in o.mask.indices() {
            instance_ids[i as usize] = id;
            part_ids[i as usize] = 0;
        }
        for (pname, pm) in &o.parts {
            parts.push(PartLabel {
                instance: id,
                part: (*pname).into(),
            });
            let pid = parts.len() as u16;
            for i in pm.indices() {
                if instance_ids[i as usize] == id {
                    part_ids[i as usize] = pid;
                }
            }
        }
    }
    GroundTruth {
        width: w,
        height: h,
        instance_ids,
        part_ids,
        instances,
        parts,
    }
}

/// A unique empty temporary folder for one test.
pub fn temp_dir(tag: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("langgrasp-seg-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}
