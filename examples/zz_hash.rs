#![allow(missing_docs)]
use langgrasp_core::{GraspDetector, GraspIntent, GraspPurpose, Localization, PointCloud};
use langgrasp_grasp::{AntipodalConfig, AntipodalGraspDetector};
use nalgebra::{Point3, Vector3};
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

fn main() {
    if std::env::args().nth(1).as_deref() == Some("time") {
        let intent = GraspIntent {
            object: "apple".into(),
            part: None,
            purpose: GraspPurpose::Pick,
            up: Vector3::z(),
            camera_position: camera(),
            user_position: None,
        };
        let small = std::env::args().nth(2).as_deref() == Some("2k");
        let mut r = region(if small { 0.0038 } else { 0.00098 });
        let given = std::env::args().nth(2).as_deref() == Some("given");
        if !given {
            r.normals = None;
        }
        let loc = Localization::from_region(r);
        let det = AntipodalGraspDetector::new(AntipodalConfig {
            samples: if small { 100 } else { 160 },
            ..AntipodalConfig::default()
        })
        .unwrap();
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        let mut ts = Vec::new();
        let iters: usize = std::env::var("ITERS")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(60);
        for _ in 0..iters {
            let t = std::time::Instant::now();
            pool.install(|| std::hint::black_box(det.detect(&loc, &intent).unwrap()));
            ts.push(t.elapsed().as_secs_f64() * 1e3);
        }
        ts.sort_by(f64::total_cmp);
        println!(
            "min {:.2} p25 {:.2} median {:.2} ms",
            ts[0],
            ts[ts.len() / 4],
            ts[ts.len() / 2]
        );
        return;
    }
    let intent = GraspIntent {
        object: "apple".into(),
        part: None,
        purpose: GraspPurpose::Pick,
        up: Vector3::z(),
        camera_position: camera(),
        user_position: None,
    };
    for (step, normals, samples) in [
        (0.00098f32, false, 160usize),
        (0.00098, true, 160),
        (0.00098, true, 80),
        (0.0038, false, 100),
        (0.00089, false, 160),
        (0.002, false, 400),
    ] {
        let mut r = region(step);
        if !normals {
            r.normals = None;
        }
        let det = AntipodalGraspDetector::new(AntipodalConfig {
            samples,
            ..AntipodalConfig::default()
        })
        .unwrap();
        let g = det.detect(&Localization::from_region(r), &intent).unwrap();
        let h: f64 = g
            .iter()
            .enumerate()
            .map(|(i, g)| {
                (i as f64 + 1.0)
                    * (g.score as f64
                        + g.width_m as f64 * 3.0
                        + g.pose.translation.vector.sum() as f64
                        + g.pose.rotation.coords.sum() as f64)
            })
            .sum();
        println!("{step} {normals} {samples}: n {} hash {h:.7}", g.len());
    }
}
