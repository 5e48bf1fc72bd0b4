//! GraspNet-1Billion rows (`Grasp::from_graspnet`).
//!
//! The first byte picks how the rest becomes a row:
//! - even: raw little-endian `f32`s (any length, any bit pattern);
//! - odd: a structured row: a unit quaternion, a perturbation of its
//!   rotation matrix of up to ±2e-3 per entry (around the 1e-3 acceptance
//!   threshold), and raw sizes, translation and id.
//!
//! Oracles: an accepted row gives a finite grasp with non-negative width
//! and height whose rotation is the nearest rotation to the row's matrix
//! (within 1e-2 per entry) with the GraspNet column order, and
//! `to_graspnet` → `from_graspnet` is a fixed point (within 1e-5).
#![no_main]

use langgrasp_core::grasp::{GRASPNET_ROW_LEN, Grasp};
use libfuzzer_sys::fuzz_target;
use nalgebra::{Matrix3, Quaternion, UnitQuaternion};

fn floats(bytes: &[u8]) -> impl Iterator<Item = f32> + '_ {
    bytes
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
}

fn structured(bytes: &[u8]) -> Option<Vec<f32>> {
    let mut it = floats(bytes);
    let mut next = || it.next();
    let q = Quaternion::new(next()?, next()?, next()?, next()?);
    if !q.coords.iter().all(|c| c.is_finite()) || q.norm() < 1e-3 {
        return None;
    }
    let r = UnitQuaternion::from_quaternion(q).to_rotation_matrix();
    let ours = r.matrix();
    // GraspNet columns: (approach, closing, height) = our (z, x, y).
    let gn = Matrix3::from_columns(&[ours.column(2), ours.column(0), ours.column(1)]);
    let mut row = vec![next()?, next()?, next()?, next()?];
    for i in 0..3 {
        for j in 0..3 {
            let raw = next().unwrap_or(0.0);
            let eps = if raw.is_finite() {
                (raw.fract()) * 2e-3
            } else {
                0.0
            };
            row.push(gn[(i, j)] + eps);
        }
    }
    for _ in 0..4 {
        row.push(next().unwrap_or(0.0));
    }
    Some(row)
}

fuzz_target!(|data: &[u8]| {
    let Some((&mode, rest)) = data.split_first() else {
        return;
    };
    let row: Vec<f32> = if mode % 2 == 0 {
        floats(rest).collect()
    } else {
        match structured(rest) {
            Some(r) => r,
            None => return,
        }
    };
    let Ok((g, id)) = Grasp::from_graspnet(&row) else {
        return;
    };
    assert_eq!(row.len(), GRASPNET_ROW_LEN);
    assert_eq!(id.to_bits(), row[16].to_bits());
    assert!(g.validate().is_ok());
    assert!(g.width_m >= 0.0 && g.height_m >= 0.0);
    assert_eq!(
        (g.score, g.width_m, g.height_m, g.depth_m),
        (row[0], row[1], row[2], row[3])
    );
    assert_eq!(g.pose.translation.vector.as_slice(), &row[13..16]);
    let input = Matrix3::from_row_slice(&row[4..13]);
    let decoded = g.graspnet_rotation();
    let diff = (decoded - input).abs().max();
    // Finding of this target (fuzz/regressions/graspnet_row/half_turn_decoded_wrong.bin,
    // fixed in grasp.rs): half turns used to decode to a wrong rotation.
    assert!(
        diff < 1e-2,
        "decoded rotation is {diff} from the row's matrix:\n{input}\n{decoded}"
    );
    let again = g.to_graspnet(id);
    let (g2, id2) = Grasp::from_graspnet(&again).expect("an encoded grasp decodes");
    assert_eq!(id2.to_bits(), id.to_bits());
    // Compare matrices, not `angle_to`: acos near 1 in f32 is far coarser than 1e-5.
    let rot_err = (g2.graspnet_rotation() - decoded).abs().max();
    // fuzz/regressions/graspnet_row/half_turn_round_trip.bin (fixed).
    assert!(rot_err < 1e-5, "round trip rotation differs by {rot_err}");
    assert_eq!(g2.pose.translation, g.pose.translation);
});
