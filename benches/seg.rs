//! Segmenter kernels at camera resolution (1280 × 720).
//!
//! `cargo bench -p langgrasp-seg --bench seg -- --warm-up-time 1 --measurement-time 3`

// `criterion_group!` generates an undocumented public function.
#![allow(missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use langgrasp_core::nalgebra::Isometry3;
use langgrasp_core::{
    CameraIntrinsics, DepthImage, GroundTruth, InstanceLabel, Mask, PartLabel, PartSegmenter,
    RgbImage, RgbdFrame, SegmentQuery,
};
use langgrasp_seg::postprocess::{
    InstanceParams, instances_from_probabilities, sigmoid, upsample_bilinear,
};
use langgrasp_seg::{ColorSegmenter, ErrorModel, SimSegmenter, morph};
use std::hint::black_box;

const W: u32 = 1280;
const H: u32 = 720;

/// A table-top-like frame: a yellow curved blob, a red box, a hammer with
/// two parts, on a teal background; ground truth attached.
fn frame() -> RgbdFrame {
    let k = CameraIntrinsics::realsense_d455_1280x720();
    let mut rgb = RgbImage::from_pixel(W, H, image::Rgb([20, 110, 110]));
    let banana = |u: u32, v: u32| {
        let (x, y) = (u as f32 - 520.0, v as f32 - 150.0);
        let r = (x * x + y * y).sqrt();
        (150.0..190.0).contains(&r) && x > 0.0 && y > 0.0
    };
    let bx = |u: u32, v: u32| (720..920).contains(&u) && (230..620).contains(&v);
    let handle = |u: u32, v: u32| (300..560).contains(&u) && (560..580).contains(&v);
    let head = |u: u32, v: u32| (560..620).contains(&u) && (520..640).contains(&v);
    let n = (W * H) as usize;
    let (mut inst, mut part) = (vec![0u16; n], vec![0u16; n]);
    for v in 0..H {
        for u in 0..W {
            let i = (v * W + u) as usize;
            if banana(u, v) {
                rgb.put_pixel(u, v, image::Rgb([240, 210, 60]));
                inst[i] = 1;
            } else if bx(u, v) {
                rgb.put_pixel(u, v, image::Rgb([200, 30, 30]));
                inst[i] = 2;
            } else if handle(u, v) || head(u, v) {
                rgb.put_pixel(u, v, image::Rgb([40, 40, 40]));
                inst[i] = 3;
                part[i] = if handle(u, v) { 1 } else { 2 };
            }
        }
    }
    let gt = GroundTruth {
        width: W,
        height: H,
        instance_ids: inst,
        part_ids: part,
        instances: ["banana", "cracker box", "hammer"]
            .iter()
            .map(|o| InstanceLabel {
                object: o.to_string(),
            })
            .collect(),
        parts: vec![
            PartLabel {
                instance: 3,
                part: "handle".into(),
            },
            PartLabel {
                instance: 3,
                part: "head".into(),
            },
        ],
    };
    let depth = DepthImage::new(W, H, vec![800; n], 0.001).unwrap();
    RgbdFrame::new(rgb, depth, k, Isometry3::identity())
        .unwrap()
        .with_ground_truth(gt)
        .unwrap()
}

fn benches(c: &mut Criterion) {
    let f = frame();
    let mut g = c.benchmark_group("seg_1280x720");
    g.sample_size(10);

    let color = ColorSegmenter::new();
    let q = SegmentQuery::object("banana");
    g.bench_function("color_segmenter_banana", |b| {
        b.iter(|| black_box(color.segment(&f, &q).unwrap()))
    });

    let sim = SimSegmenter::new();
    let qh = SegmentQuery::part("hammer", "handle");
    g.bench_function("sim_exact_part", |b| {
        b.iter(|| black_box(sim.segment(&f, &qh).unwrap()))
    });
    let noisy = SimSegmenter::with_errors(ErrorModel::typical(), 1).unwrap();
    g.bench_function("sim_typical_errors_object", |b| {
        b.iter(|| black_box(noisy.segment(&f, &q).unwrap()))
    });

    let m = Mask::from_fn(W, H, |u, v| {
        f.ground_truth.as_ref().unwrap().instance_ids[(v * W + u) as usize] != 0
    });
    g.bench_function("edt_full_frame", |b| {
        b.iter(|| black_box(morph::squared_distance_to(&m, false)))
    });

    // CLIPSeg-sized postprocessing: 352 × 352 logits to the frame.
    let logits: Vec<f32> = (0..352 * 352)
        .map(|i| {
            let (x, y) = ((i % 352) as f32, (i / 352) as f32);
            6.0 - ((x - 120.0).powi(2) + (y - 200.0).powi(2)).sqrt() / 8.0
        })
        .collect();
    let params = InstanceParams::default();
    g.bench_function("postprocess_352_to_frame", |b| {
        b.iter(|| {
            let mut up = upsample_bilinear(&logits, 352, 352, W as usize, H as usize);
            up.iter_mut().for_each(|x| *x = sigmoid(*x));
            black_box(instances_from_probabilities(&up, W, H, &params))
        })
    });
    g.finish();
}

criterion_group!(seg, benches);
criterion_main!(seg);
