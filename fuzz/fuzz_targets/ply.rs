//! PLY point clouds (`langgrasp_pcl::read_ply_bytes`).
//!
//! Oracles: an accepted cloud has one entry per point in every channel, and
//! writing it as binary PLY and reading it back gives the same bits.
#![no_main]

use langgrasp_pcl::{PlyFormat, read_ply_bytes, write_ply_bytes};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(cloud) = read_ply_bytes(data, "fuzz.ply") else {
        return;
    };
    let n = cloud.len();
    assert!(cloud.normals.as_ref().is_none_or(|v| v.len() == n));
    assert!(cloud.colors.as_ref().is_none_or(|v| v.len() == n));
    assert!(cloud.pixels.as_ref().is_none_or(|v| v.len() == n));
    let bits = |c: &langgrasp_core::PointCloud| -> Vec<u32> {
        c.points
            .iter()
            .flat_map(|p| p.coords.iter().map(|x| x.to_bits()).collect::<Vec<_>>())
            .collect()
    };
    if let Ok(bytes) = write_ply_bytes(&cloud, PlyFormat::BinaryLittleEndian) {
        let back = read_ply_bytes(&bytes, "round-trip.ply").expect("a written PLY reads back");
        assert_eq!(back.len(), n);
        assert_eq!(bits(&back), bits(&cloud), "binary PLY round trip");
        assert_eq!(back.colors, cloud.colors);
        assert_eq!(back.pixels, cloud.pixels);
    }
    if let Ok(bytes) = write_ply_bytes(&cloud, PlyFormat::Ascii) {
        let back = read_ply_bytes(&bytes, "round-trip-ascii.ply").expect("an ASCII PLY reads back");
        assert_eq!(back.len(), n);
    }
});
