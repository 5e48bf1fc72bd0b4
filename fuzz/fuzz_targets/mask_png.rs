//! Mask PNGs (`Mask::from_png_bytes`).
//!
//! Oracles: an accepted mask holds only 0/1, `count` agrees with
//! `indices`, the bounding box is tight (it holds every inside pixel and
//! each of its edges touches one), and the mask encodes and decodes back
//! to itself.
#![no_main]

use langgrasp_core::mask::Mask;
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(m) = Mask::from_png_bytes(data) else {
        return;
    };
    let (w, h) = (m.width(), m.height());
    assert_eq!(m.data().len(), w as usize * h as usize);
    assert!(m.data().iter().all(|&b| b <= 1));
    let n = m.count();
    assert_eq!(n, m.indices().count());
    assert_eq!(m.is_empty(), n == 0);
    match m.bbox() {
        None => assert_eq!(n, 0),
        Some(b) => {
            assert!(b.u_min < b.u_max && b.v_min < b.v_max);
            assert!(b.u_max <= w && b.v_max <= h);
            let mut touches = [false; 4];
            for i in m.indices() {
                let (u, v) = (i % w, i / w);
                assert!(u >= b.u_min && u < b.u_max && v >= b.v_min && v < b.v_max);
                touches[0] |= u == b.u_min;
                touches[1] |= u + 1 == b.u_max;
                touches[2] |= v == b.v_min;
                touches[3] |= v + 1 == b.v_max;
            }
            assert!(touches.iter().all(|&t| t), "bounding box not tight: {b:?}");
        }
    }
    let png = m.to_png_bytes().expect("an accepted mask encodes");
    let back = Mask::from_png_bytes(&png).expect("re-decodes");
    assert_eq!(back, m, "mask PNG round trip");
    assert_eq!(m.iou(&back).ok(), Some(1.0));
});
