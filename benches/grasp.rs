//! Grasp detection speed on synthetic regions, one thread (a one-thread
//! rayon pool: the detector's only parallelism is rayon's), and at GPD's
//! sizes on every core too.
//!
//! Region: the camera-visible surfaces of a 6 × 4 × 10 cm box, a 3 cm
//! handle 15 cm long and an 8 cm apple, sampled on a grid with ±0.5 mm
//! deterministic depth noise. `antipodal_30k_1thread` (about 1 mm apart,
//! the target issue's "30 k points"): `estimate_normals`, the detector
//! estimates them (downsampling and normals included in the time);
//! `with_normals`, the region's normals are given; `with_normals_80_samples`.
//! `gpd_sizes_1thread`, at the sizes of GPD's published CPU timings for its
//! geometric candidate generation (0.12 s for 2 k points and 100 samples;
//! 6.9 s for 36 k points, 5.8 s of it normals): `2k_100_samples` (about
//! 3.8 mm apart, 100 samples) and `36k_estimate_normals` (about 0.9 mm
//! apart, default samples), normals estimated in both; `gpd_sizes_Nthreads`,
//! the same on a pool of every core (GPD's shipped configuration runs its
//! candidate generation on 4 OpenMP threads).
// criterion_group! generates an undocumented public function.
#![allow(missing_docs)]

use criterion::{Criterion, criterion_group, criterion_main};
use langgrasp_core::{GraspDetector, GraspIntent, GraspPurpose, Localization, PointCloud};
use langgrasp_grasp::{AntipodalConfig, AntipodalGraspDetector};
use nalgebra::{Point3, Vector3};
use std::hint::black_box;

fn camera() -> Point3<f32> {
    Point3::new(0.0, -0.45, 0.45)
}

struct Builder {
    pts: Vec<Point3<f32>>,
    normals: Vec<Vector3<f32>>,
    k: u32,
}

impl Builder {
    fn push(&mut self, p: Point3<f32>, n: Vector3<f32>) {
        if n.dot(&(camera() - p)) <= 0.0 {
            return;
        }
        // deterministic ±0.5 mm noise along the viewing ray
        self.k = self.k.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
        let e = (self.k >> 8) as f32 / (1u32 << 24) as f32 - 0.5;
        let ray = (p - camera()).normalize();
        self.pts.push(p + ray * (e * 0.001));
        self.normals.push(n);
    }
}

/// The scene sampled every `step` metres.
fn region(step: f32) -> PointCloud {
    let mut b = Builder {
        pts: Vec::new(),
        normals: Vec::new(),
        k: 1,
    };
    // box 6 x 4 x 10 cm at (-0.08, 0, 0.05)
    let c = Point3::new(-0.08, 0.0, 0.05);
    let h = [0.03f32, 0.02, 0.05];
    let axes = [Vector3::x(), Vector3::y(), Vector3::z()];
    for f in 0..3 {
        let (a, bb) = ((f + 1) % 3, (f + 2) % 3);
        for s in [-1.0f32, 1.0] {
            let na = (2.0 * h[a] / step) as i32;
            let nb = (2.0 * h[bb] / step) as i32;
            for i in 0..=na {
                for j in 0..=nb {
                    let u = -h[a] + 2.0 * h[a] * i as f32 / na as f32;
                    let v = -h[bb] + 2.0 * h[bb] * j as f32 / nb as f32;
                    let p = c + axes[f] * (s * h[f]) + axes[a] * u + axes[bb] * v;
                    b.push(p, axes[f] * s);
                }
            }
        }
    }
    // handle along x at (0.03, 0, 0.015)
    let r = 0.015f32;
    let na = (2.0 * std::f32::consts::PI * r / step) as i32;
    for i in 0..na {
        let t = 2.0 * std::f32::consts::PI * i as f32 / na as f32;
        let n = Vector3::new(0.0, t.cos(), t.sin());
        for j in 0..(0.15 / step) as i32 {
            let p = Point3::new(-0.045 + j as f32 * step + 0.07, 0.0, 0.015) + n * r;
            b.push(p, n);
        }
    }
    // apple at (0.05, 0.08, 0.04)
    let (ac, ar) = (Point3::new(0.05, 0.09, 0.04), 0.04f32);
    let nt = (std::f32::consts::PI * ar / step) as i32;
    for i in 0..=nt {
        let th = std::f32::consts::PI * i as f32 / nt as f32;
        let ring = ((2.0 * std::f32::consts::PI * ar * th.sin() / step) as i32).max(1);
        for k in 0..ring {
            let ph = 2.0 * std::f32::consts::PI * k as f32 / ring as f32;
            let n = Vector3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos());
            b.push(ac + n * ar, n);
        }
    }
    let mut cloud = PointCloud::from_points(b.pts);
    cloud.normals = Some(b.normals);
    cloud
}

fn bench(c: &mut Criterion) {
    let with_normals = region(0.00098);
    let mut bare = with_normals.clone();
    bare.normals = None;
    eprintln!("region: {} points", with_normals.len());
    let intent = GraspIntent {
        object: "apple".into(),
        part: None,
        purpose: GraspPurpose::Pick,
        up: Vector3::z(),
        camera_position: camera(),
        user_position: None,
    };
    let det = AntipodalGraspDetector::new(AntipodalConfig::default()).unwrap();
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let loc_n = Localization::from_region(with_normals);
    let loc_b = Localization::from_region(bare);
    let n = pool.install(|| det.detect(&loc_b, &intent).unwrap().len());
    eprintln!("grasps returned: {n}");
    let mut g = c.benchmark_group("antipodal_30k_1thread");
    g.sample_size(20);
    g.bench_function("estimate_normals", |b| {
        b.iter(|| pool.install(|| black_box(det.detect(&loc_b, &intent).unwrap())))
    });
    g.bench_function("with_normals", |b| {
        b.iter(|| pool.install(|| black_box(det.detect(&loc_n, &intent).unwrap())))
    });
    let fast = AntipodalGraspDetector::new(AntipodalConfig {
        samples: 80,
        ..AntipodalConfig::default()
    })
    .unwrap();
    g.bench_function("with_normals_80_samples", |b| {
        b.iter(|| pool.install(|| black_box(fast.detect(&loc_n, &intent).unwrap())))
    });
    g.finish();

    let bare = |step: f32| {
        let mut r = region(step);
        r.normals = None;
        Localization::from_region(r)
    };
    let (loc_2k, loc_36k) = (bare(0.0038), bare(0.00089));
    eprintln!(
        "GPD sizes: {} and {} points",
        loc_2k.region.len(),
        loc_36k.region.len()
    );
    let gpd_2k = AntipodalGraspDetector::new(AntipodalConfig {
        samples: 100,
        ..AntipodalConfig::default()
    })
    .unwrap();
    // GPD's candidate generation runs `num_threads` OpenMP threads (4 in
    // its shipped `eigen_params.cfg`): the same sizes on every core too
    let all = rayon::ThreadPoolBuilder::new().build().unwrap();
    for (name, pool) in [
        ("gpd_sizes_1thread".to_string(), &pool),
        (
            format!("gpd_sizes_{}threads", all.current_num_threads()),
            &all,
        ),
    ] {
        let mut g = c.benchmark_group(name);
        g.sample_size(20);
        g.bench_function("2k_100_samples", |b| {
            b.iter(|| pool.install(|| black_box(gpd_2k.detect(&loc_2k, &intent).unwrap())))
        });
        g.bench_function("36k_estimate_normals", |b| {
            b.iter(|| pool.install(|| black_box(det.detect(&loc_36k, &intent).unwrap())))
        });
        g.finish();
    }
}

criterion_group!(benches, bench);
criterion_main!(benches);
