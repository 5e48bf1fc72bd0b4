//! Criterion benches of the localization kernel (issue 3), group
//! `localization`. The frame comes from the folder named by
//! `LANGGRASP_BENCH_SCENE` (`depth.png`, `mask.png`, `intrinsics.json` as
//! written by `shared/baselines/localization_peers.py --dump DIR`) when it
//! is set, else from a generated 1280×720 table scene with a target mask of
//! about 3 % of the image. Public API of langgrasp-core / langgrasp-pcl only.
//!
//! `expansion_ellipse_15` is the `ExpansionLocalizer` end to end with its
//! default settings (region with positions and pixel indices, plus the
//! target indices; colours are opt-in); `expansion_ellipse_15_rgb` the same
//! with `with_colors(true)`; `expansion_ellipse_15_xyz` the same dilation
//! and deprojection with the outputs of the peers' Python paths (positions;
//! the pixel index is always kept).
//!
//! Before timing, `common::scene` frees one frame-sized buffer, as each
//! capture of a camera loop does: with glibc this moves the allocator's
//! mmap threshold above the outputs' size, so they come from the heap as
//! in the pipeline instead of from fresh, page-faulting mappings (see
//! `common::settle_allocator`). Without it, the figures depend on which
//! benches ran first: run alone, `expansion_ellipse_15` was ~3× slower,
//! all in page faults.

#![allow(missing_docs)] // criterion_group! generates undocumented items.

mod common;

use common::scene;
use criterion::{Criterion, criterion_group, criterion_main};
use langgrasp_core::Localizer;
use langgrasp_pcl::{
    DepthRange, ExpansionLocalizer, MaskLocalizer, StructuringElement, deproject_full,
    deproject_runs, dilate, dilate_runs,
};
use std::hint::black_box;
use std::time::Duration;

fn localization(c: &mut Criterion) {
    let s = scene();
    let mut g = c.benchmark_group("localization");
    for k in [5, 15, 31, 61] {
        let se = StructuringElement::square(k).expect("kernel");
        g.bench_function(format!("dilate_square_{k}_full"), |b| {
            b.iter(|| dilate(black_box(&s.mask), &se))
        });
    }
    for k in [15, 31] {
        let se = StructuringElement::ellipse(k).expect("kernel");
        g.bench_function(format!("dilate_ellipse_{k}_full"), |b| {
            b.iter(|| dilate(black_box(&s.mask), &se))
        });
    }
    let se = StructuringElement::ellipse(15).expect("kernel");
    g.bench_function("dilate_ellipse_15_roi", |b| {
        b.iter(|| dilate_runs(black_box(&s.mask), &se))
    });
    let expansion = ExpansionLocalizer::default();
    let n = expansion
        .localize(&s.frame, &s.mask)
        .expect("localize")
        .region
        .len();
    eprintln!("expansion_ellipse_15: {n} points");
    g.bench_function("expansion_ellipse_15", |b| {
        b.iter(|| expansion.localize(black_box(&s.frame), black_box(&s.mask)))
    });
    let coloured = ExpansionLocalizer::default().with_colors(true);
    g.bench_function("expansion_ellipse_15_rgb", |b| {
        b.iter(|| coloured.localize(black_box(&s.frame), black_box(&s.mask)))
    });
    // The same kernel with the peers' outputs (positions, plus the pixel
    // index every deprojection keeps): no colours, no target indices.
    let range = DepthRange::default();
    g.bench_function("expansion_ellipse_15_xyz", |b| {
        b.iter(|| {
            let runs = dilate_runs(black_box(&s.mask), &se);
            deproject_runs(
                &s.frame.depth,
                &s.frame.intrinsics,
                None,
                range,
                &runs,
                None,
            )
        })
    });
    let mask_only = MaskLocalizer::default();
    g.bench_function("mask_only", |b| {
        b.iter(|| mask_only.localize(black_box(&s.frame), black_box(&s.mask)))
    });
    g.bench_function("deproject_full", |b| {
        b.iter(|| deproject_full(black_box(&s.frame.depth), &s.frame.intrinsics, None, range))
    });
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    targets = localization
}
criterion_main!(benches);
