//! Criterion benches of the point-cloud tools (issue 3), group
//! `pointcloud`, on the region the peers' Open3D rows use: the bench scene's
//! mask dilated by a 15 × 15 square and deprojected (about 30 k points), and
//! its 5 mm voxel downsampling, positions only (as the peers' Open3D cloud). Row names say which input (`raw` / `voxel`)
//! and map to `localization_peers.py`'s `e.o3d_*` rows. Public API only.

#![allow(missing_docs)] // criterion_group! generates undocumented items.

mod common;

use common::scene;
use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use langgrasp_core::nalgebra::Point3;
use langgrasp_core::{Localizer, PointCloud};
use langgrasp_pcl::{
    ExpansionLocalizer, RansacParams, StructuringElement, estimate_normals,
    estimate_normals_radius, euclidean_clusters, fit_plane_ransac, remove_statistical_outliers,
    voxel_downsample,
};
use std::hint::black_box;
use std::time::Duration;

fn pointcloud(c: &mut Criterion) {
    let s = scene();
    let se = StructuringElement::square(15).expect("kernel");
    // Positions only, like the peers' Open3D cloud (`create_from_depth_image`).
    let raw = PointCloud::from_points(
        ExpansionLocalizer::new(se)
            .localize(&s.frame, &s.mask)
            .expect("localize")
            .region
            .points,
    );
    let vox = voxel_downsample(&raw, 0.005).expect("voxel");
    eprintln!(
        "pointcloud: raw region {} points, 5 mm voxel {} points",
        raw.len(),
        vox.len()
    );
    let eye = Point3::origin();
    let mut g = c.benchmark_group("pointcloud");
    g.bench_function("voxel_5mm_raw", |b| {
        b.iter(|| voxel_downsample(black_box(&raw), 0.005))
    });
    for (tag, cloud) in [("raw", &raw), ("voxel", &vox)] {
        g.bench_function(format!("normals_r1cm_nn30_{tag}"), |b| {
            b.iter_batched_ref(
                || cloud.clone(),
                |c| estimate_normals_radius(c, 0.01, 30, eye),
                BatchSize::LargeInput,
            )
        });
        g.bench_function(format!("normals_knn30_{tag}"), |b| {
            b.iter_batched_ref(
                || cloud.clone(),
                |c| estimate_normals(c, 30, eye),
                BatchSize::LargeInput,
            )
        });
        g.bench_function(format!("outliers_20_2_{tag}"), |b| {
            b.iter(|| remove_statistical_outliers(black_box(cloud), 20, 2.0))
        });
        let params = RansacParams::default();
        g.bench_function(format!("plane_5mm_1000_{tag}"), |b| {
            b.iter(|| fit_plane_ransac(black_box(cloud), &params))
        });
        g.bench_function(format!("clusters_1cm_{tag}"), |b| {
            b.iter(|| euclidean_clusters(black_box(cloud), 0.01, 10, usize::MAX))
        });
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3))
        .sample_size(20);
    targets = pointcloud
}
criterion_main!(benches);
