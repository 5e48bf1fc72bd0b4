//! Label maps and legends (`langgrasp_seg::MaskFileSegmenter::from_label_map`,
//! `mask_file::load_label_map`, `mask_file::load_legend`).
//!
//! Input: two little-endian bytes give the legend's length; the legend JSON
//! follows, then the label-map PNG. Both are written to a scratch folder
//! and read the way a user's files are.
//!
//! Oracles: an accepted legend has unique non-zero ids; an accepted map has
//! `width × height` ids; a segmenter query on a frame of the map's size
//! returns image-sized masks or a typed error.
#![no_main]

use langgrasp_core::nalgebra::Isometry3;
use langgrasp_core::{
    CameraIntrinsics, DepthImage, PartSegmenter, RgbImage, RgbdFrame, SegmentQuery,
};
use langgrasp_seg::mask_file::{load_label_map, load_legend};
use langgrasp_seg::{MaskFileSegmenter, MissingLabel};
use libfuzzer_sys::fuzz_target;
use std::path::PathBuf;
use std::sync::OnceLock;

/// The folder the two files are written to: in memory (`/dev/shm`) where
/// there is one. On a disk file system the rewrite of the same two files
/// per input costs milliseconds (ext4 flushes a file that is truncated and
/// written again on close), which made this target ~50× slower than the
/// parsing it tests.
fn scratch() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let shm = PathBuf::from("/dev/shm");
        let base = if shm.is_dir() {
            shm
        } else {
            std::env::temp_dir()
        };
        let d = base.join(format!("langgrasp-fuzz-seg-{}", std::process::id()));
        std::fs::create_dir_all(&d).expect("scratch dir");
        d
    })
}

fuzz_target!(|data: &[u8]| {
    if data.len() < 2 {
        return;
    }
    let n = usize::from(u16::from_le_bytes([data[0], data[1]])).min(data.len() - 2);
    let (legend, png) = data[2..].split_at(n);
    let dir = scratch();
    let (legend_path, map_path) = (dir.join("legend.json"), dir.join("labels.png"));
    std::fs::write(&legend_path, legend).expect("write legend");
    std::fs::write(&map_path, png).expect("write map");
    let entries = load_legend(&legend_path);
    if let Ok(entries) = &entries {
        let mut ids: Vec<_> = entries.iter().map(|e| e.id).collect();
        assert!(ids.iter().all(|&i| i != 0));
        ids.sort_unstable();
        ids.dedup();
        assert_eq!(ids.len(), entries.len(), "duplicate ids accepted");
    }
    let Ok((w, h, ids)) = load_label_map(&map_path) else {
        return;
    };
    assert_eq!(ids.len(), w as usize * h as usize);
    if entries.is_err() || w as usize * h as usize > 1 << 16 {
        return;
    }
    let k = CameraIntrinsics::new(w, h, 100.0, 100.0, f64::from(w) / 2.0, f64::from(h) / 2.0)
        .expect("intrinsics");
    let depth = DepthImage::new(w, h, vec![500; ids.len()], 0.001).expect("depth");
    let frame =
        RgbdFrame::new(RgbImage::new(w, h), depth, k, Isometry3::identity()).expect("frame");
    for missing in [MissingLabel::Error, MissingLabel::Empty] {
        let seg =
            MaskFileSegmenter::from_label_map(&map_path, &legend_path).with_missing_label(missing);
        for q in [
            SegmentQuery::object("banana"),
            SegmentQuery::part("hammer", "handle"),
        ] {
            if let Ok(segments) = seg.segment(&frame, &q) {
                for s in segments {
                    assert_eq!((s.mask.width(), s.mask.height()), (w, h));
                }
            }
        }
    }
});
