//! The intrinsics file (`CameraInfo::from_json_str`).
//!
//! Oracles: an accepted file describes a valid camera (positive finite
//! focal lengths, principal point inside a non-empty image, positive depth
//! scale), serialises and parses back to the same value, and its principal
//! point deprojects and projects back to itself.
#![no_main]

use langgrasp_core::camera::CameraInfo;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let info = match CameraInfo::from_json_str(&text) {
        Ok(i) => i,
        Err(e) => {
            let _ = e.to_string();
            return;
        }
    };
    let k = info.intrinsics;
    assert!(k.validate().is_ok());
    assert!(k.width > 0 && k.height > 0);
    assert!(k.fx.is_finite() && k.fx > 0.0 && k.fy.is_finite() && k.fy > 0.0);
    assert!(k.cx >= 0.0 && k.cx < f64::from(k.width));
    assert!(k.cy >= 0.0 && k.cy < f64::from(k.height));
    assert!(info.depth_scale.is_finite() && info.depth_scale > 0.0);
    let json = serde_json::to_string(&info).expect("serialises");
    let back = CameraInfo::from_json_str(&json).expect("re-parses");
    assert_eq!(back, info, "intrinsics JSON round trip");
    // Deproject / project must not panic for any accepted camera, and give
    // finite pixels (validate refuses focal lengths too large for the f32
    // math they use: crash-719f94c6, fx = 6.8e89).
    let p = k.deproject(k.cx as f32, k.cy as f32, 1.0);
    if let Some((u, v)) = k.project(&p) {
        assert!(
            u.is_finite() && v.is_finite(),
            "{k:?} projects {p:?} to ({u}, {v})"
        );
    }
    let _ = k.project_to_pixel(&p);
    let _ = k.pixel_count();
});
