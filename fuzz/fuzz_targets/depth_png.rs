//! 16-bit depth PNGs (`DepthImage::from_png_bytes`).
//!
//! Oracles: an accepted image has `width × height` values and encodes and
//! decodes back to itself; every lookup inside the image works and every
//! lookup outside is `None`.
#![no_main]

use langgrasp_core::camera::DepthImage;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(d) = DepthImage::from_png_bytes(data, 0.001) else {
        return;
    };
    let (w, h) = (d.width(), d.height());
    assert!(w > 0 && h > 0);
    assert_eq!(d.data().len(), w as usize * h as usize);
    assert_eq!(d.get(w, 0), None);
    assert_eq!(d.get(0, h), None);
    assert!(d.get(w - 1, h - 1).is_some());
    let valid = d.valid_count();
    assert!(valid <= d.data().len());
    let png = d.to_png_bytes().expect("an accepted depth image encodes");
    let back = DepthImage::from_png_bytes(&png, 0.001).expect("re-decodes");
    assert_eq!(back, d, "depth PNG round trip");
});
