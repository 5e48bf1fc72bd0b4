//! The bench scene shared by `localization` and `pointcloud`: read from the
//! folder named by `LANGGRASP_BENCH_SCENE` (`depth.png`, `mask.png`,
//! `intrinsics.json` as written by `localization_peers.py --dump DIR`), or
//! generated (1280×720 table scene, target mask ≈ 3 % of the image).

use langgrasp_core::nalgebra::Isometry3;
use langgrasp_core::{CameraInfo, CameraIntrinsics, DepthImage, Mask, RgbImage, RgbdFrame};
use std::path::Path;

/// A bench frame and its target mask.
pub struct Scene {
    /// The RGB-D frame.
    pub frame: RgbdFrame,
    /// The target mask.
    pub mask: Mask,
}

/// Loads the scene from `LANGGRASP_BENCH_SCENE`, or generates it, then
/// puts the allocator in the state of a camera loop ([`settle_allocator`]).
pub fn scene() -> Scene {
    let s = match std::env::var_os("LANGGRASP_BENCH_SCENE") {
        Some(dir) => load(Path::new(&dir)),
        None => generate(),
    };
    settle_allocator(&s.frame);
    s
}

/// Frees one frame-sized (RGB) buffer, as every capture of a camera loop
/// does, so that the benches time the allocator's steady state rather
/// than whatever the set-up happened to leave.
///
/// Why: glibc's `malloc` serves a request of at least its mmap threshold
/// (128 KiB at start) with a fresh `mmap`, page-faulted in on first touch
/// and unmapped on `free`, until the first `free` of a larger mmapped
/// block raises the threshold to that block's size (and the trim
/// threshold to twice that). A localization's output channels are
/// 100–400 KiB each: in a process that never freed a bigger block they are
/// mmapped and faulted in on every call (about 3× the time, all in page
/// faults), while in a real pipeline the 2.7 MB RGB frame freed by each
/// capture has long raised the threshold and they come from the heap.
/// Which state a bench sees otherwise depends on which benches ran before
/// it; after this call it is always the pipeline's. (Other allocators
/// ignore it; nothing is changed in the library.)
pub fn settle_allocator(frame: &RgbdFrame) {
    let bytes = 3 * frame.intrinsics.pixel_count();
    drop(std::hint::black_box(vec![1u8; bytes]));
}

fn load(dir: &Path) -> Scene {
    let info = CameraInfo::load(dir.join("intrinsics.json")).expect("intrinsics.json");
    let depth = DepthImage::load_png(dir.join("depth.png"), info.depth_scale).expect("depth.png");
    let mask = Mask::load_png(dir.join("mask.png")).expect("mask.png");
    let rgb = shade(&depth);
    let frame = RgbdFrame::new(rgb, depth, info.intrinsics, Isometry3::identity()).expect("frame");
    eprintln!(
        "scene {}: {} mask px ({:.2} %), {} valid depth px",
        dir.display(),
        mask.count(),
        100.0 * mask.count() as f64 / frame.intrinsics.pixel_count() as f64,
        frame.depth.valid_count()
    );
    Scene { frame, mask }
}

/// A colour image derived from depth (the peers' scene has none).
fn shade(depth: &DepthImage) -> RgbImage {
    let w = depth.width() as usize;
    let raw = depth
        .data()
        .iter()
        .enumerate()
        .flat_map(|(i, &d)| [(d >> 2) as u8, (d >> 4) as u8, ((i % w) ^ (i / w)) as u8])
        .collect();
    RgbImage::from_raw(depth.width(), depth.height(), raw).expect("rgb buffer")
}

/// A deterministic 1280×720 table scene in the spirit of the peers' one: a
/// tilted table plane 0.6–0.8 m away, six boxes, about 3 % missing depth,
/// and a target box whose mask (eroded by 3 px) covers about 3 % of the image.
fn generate() -> Scene {
    let k = CameraIntrinsics::new(1280, 720, 644.3, 643.9, 641.2, 362.7).expect("intrinsics");
    let (w, h) = (k.width, k.height);
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let mut rnd = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let boxes: [(u32, u32, u32, u32, f64); 6] = [
        (560, 330, 210, 150, 0.06), // target
        (790, 300, 90, 190, 0.05),
        (900, 120, 220, 130, 0.09),
        (240, 230, 120, 240, 0.04),
        (120, 520, 160, 110, 0.03),
        (1040, 430, 80, 170, 0.06),
    ];
    let mut depth = Vec::with_capacity(k.pixel_count());
    for v in 0..h {
        for u in 0..w {
            let inv_z = 1.0 / 0.8
                + (1.0 / 0.6 - 1.0 / 0.8) * f64::from(v) / f64::from(h - 1)
                + 0.02 * (f64::from(u) - f64::from(w) / 2.0) / f64::from(w);
            let mut z = 1.0 / inv_z;
            for &(u0, v0, bw, bh, height) in &boxes {
                if u >= u0 && u < u0 + bw && v >= v0 && v < v0 + bh {
                    z -= height;
                }
            }
            let noisy = z + 1e-3 * (z / 0.7).powi(2) * (rnd() - 0.5) * 3.4;
            let hole = u < 16 || rnd() < 0.02;
            depth.push(if hole {
                0
            } else {
                (noisy * 1000.0).round() as u16
            });
        }
    }
    let depth = DepthImage::new(w, h, depth, 0.001).expect("depth");
    let (u0, v0, bw, bh, _) = boxes[0];
    let mask = Mask::from_fn(w, h, |u, v| {
        u >= u0 + 3 && u + 3 < u0 + bw && v >= v0 + 3 && v + 3 < v0 + bh
    });
    let rgb = shade(&depth);
    let frame = RgbdFrame::new(rgb, depth, k, Isometry3::identity()).expect("frame");
    eprintln!(
        "generated scene: {} mask px ({:.2} %), {} valid depth px",
        mask.count(),
        100.0 * mask.count() as f64 / k.pixel_count() as f64,
        frame.depth.valid_count()
    );
    Scene { frame, mask }
}
