//! GraspNet `.npy` arrays (`langgrasp_grasp::decode_graspnet_npy`).
//!
//! Oracles: accepted rows encode and decode back to the same bits, and
//! converting them to grasps never panics (bad rotations are errors).
#![no_main]

use langgrasp_grasp::npy::{decode_graspnet_npy, encode_graspnet_npy, rows_to_grasps};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let Ok(rows) = decode_graspnet_npy(data) else {
        return;
    };
    let again = decode_graspnet_npy(&encode_graspnet_npy(&rows)).expect("encoded rows decode");
    assert_eq!(again.len(), rows.len());
    for (a, b) in rows.iter().zip(&again) {
        assert!(
            a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()),
            "npy round trip"
        );
    }
    if let Ok(grasps) = rows_to_grasps(&rows) {
        assert_eq!(grasps.len(), rows.len());
        for (g, _) in &grasps {
            assert!(g.validate().is_ok());
        }
    }
});
