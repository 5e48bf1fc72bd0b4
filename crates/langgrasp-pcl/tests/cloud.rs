//! Normals, voxel grid, outlier removal, RANSAC plane and clustering.

use langgrasp_core::nalgebra::{Point3, Vector3};
use langgrasp_core::{Error, PointCloud};
use langgrasp_pcl::{
    PclError, RansacParams, estimate_normals, estimate_normals_radius, euclidean_clusters,
    fit_plane_least_squares, fit_plane_ransac, remove_statistical_outliers, voxel_downsample,
};
use proptest::prelude::*;
use std::collections::HashMap;

struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }
}

/// A noisy grid on the plane z = 1 + 0.2 x − 0.1 y (1 cm spacing).
fn tilted_plane(n: usize, noise: f32) -> PointCloud {
    let mut r = Lcg(7);
    let mut pts = Vec::new();
    for i in 0..n {
        for j in 0..n {
            let (x, y) = (i as f32 * 0.01 - 0.2, j as f32 * 0.01 - 0.2);
            let z = 1.0 + 0.2 * x - 0.1 * y + noise * (r.next() - 0.5);
            pts.push(Point3::new(x, y, z));
        }
    }
    PointCloud::from_points(pts)
}

#[test]
fn normals_of_a_plane_face_the_camera() {
    let true_n = Vector3::new(0.2, -0.1, -1.0).normalize();
    for radius in [false, true] {
        let mut c = tilted_plane(30, 0.0);
        if radius {
            estimate_normals_radius(&mut c, 0.025, 30, Point3::origin()).unwrap();
        } else {
            estimate_normals(&mut c, 12, Point3::origin()).unwrap();
        }
        let ns = c.normals.as_ref().unwrap();
        assert_eq!(ns.len(), c.len());
        for (p, n) in c.points.iter().zip(ns) {
            assert!((n.norm() - 1.0).abs() < 1e-4);
            assert!(n.dot(&true_n) > 0.999, "{n} at {p}");
            assert!(n.dot(&(Point3::origin() - p)) > 0.0);
        }
    }
}

#[test]
fn normals_of_a_sphere_point_at_the_viewpoint_inside() {
    // Points on a sphere of radius 0.2 m around c; viewpoint at the centre.
    let c = Point3::new(0.1, -0.05, 1.0);
    let mut pts = Vec::new();
    for i in 0..40 {
        for j in 0..80 {
            let th = std::f32::consts::PI * (i as f32 + 0.5) / 40.0;
            let ph = 2.0 * std::f32::consts::PI * j as f32 / 80.0;
            pts.push(c + 0.2 * Vector3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos()));
        }
    }
    let mut cloud = PointCloud::from_points(pts);
    estimate_normals(&mut cloud, 10, c).unwrap();
    let ns = cloud.normals.unwrap();
    let good = cloud
        .points
        .iter()
        .zip(&ns)
        .filter(|(p, n)| n.dot(&(c - *p).normalize()) > 0.98)
        .count();
    assert!(
        good as f32 > 0.97 * ns.len() as f32,
        "{good} of {}",
        ns.len()
    );
}

#[test]
fn normals_bad_input() {
    let mut c = tilted_plane(5, 0.0);
    assert!(matches!(
        estimate_normals(&mut c, 2, Point3::origin()),
        Err(PclError::InvalidParameter { name: "k", .. })
    ));
    assert!(estimate_normals(&mut c, 5, Point3::new(f32::NAN, 0.0, 0.0)).is_err());
    assert!(estimate_normals_radius(&mut c, 0.0, 10, Point3::origin()).is_err());
    assert!(estimate_normals_radius(&mut c, 0.1, 1, Point3::origin()).is_err());
    let mut empty = PointCloud::new();
    estimate_normals(&mut empty, 8, Point3::origin()).unwrap();
    assert_eq!(empty.normals, Some(vec![]));
    let mut nan = PointCloud::from_points(vec![Point3::new(f32::NAN, 0.0, 1.0)]);
    assert!(matches!(
        estimate_normals(&mut nan, 8, Point3::origin()),
        Err(PclError::InvalidCloud { .. })
    ));
    // Two points: degenerate neighbourhoods fall back to the viewing direction.
    let mut two =
        PointCloud::from_points(vec![Point3::new(0.0, 0.0, 1.0), Point3::new(0.0, 0.0, 1.0)]);
    estimate_normals(&mut two, 8, Point3::origin()).unwrap();
    assert_eq!(two.normals.unwrap()[0], -Vector3::z());
    // Converts into the core error, downcastable.
    let e: Error = PclError::InvalidCloud { reason: "x".into() }.into();
    assert!(e.downcast_backend::<PclError>().is_some());
}

#[test]
fn voxel_grid_centroids_and_channels() {
    // 10 × 10 points at 1 mm in x, y: a 5 mm grid anchored at the minimum
    // gives 4 voxels of 25 points.
    let mut pts = Vec::new();
    let mut colors = Vec::new();
    let mut pixels = Vec::new();
    for i in 0..10 {
        for j in 0..10 {
            pts.push(Point3::new(i as f32 * 0.001, j as f32 * 0.001, 0.5));
            colors.push([(i * 10) as u8, 0, 255]);
            pixels.push((i * 10 + j) as u32);
        }
    }
    let mut c = PointCloud::from_points(pts);
    c.colors = Some(colors);
    c.pixels = Some(pixels);
    c.normals = Some(vec![Vector3::new(0.0, 0.6, 0.8); 100]);
    let d = voxel_downsample(&c, 0.005).unwrap();
    d.validate().unwrap();
    assert_eq!(d.len(), 4);
    let mut got: Vec<(i32, i32)> = d
        .points
        .iter()
        .map(|p| ((p.x * 1e4).round() as i32, (p.y * 1e4).round() as i32))
        .collect();
    got.sort();
    assert_eq!(got, vec![(20, 20), (20, 70), (70, 20), (70, 70)]);
    // First voxel in first-point order is the one at (2 mm, 2 mm).
    assert!((d.points[0].x - 0.002).abs() < 1e-6);
    assert_eq!(d.colors.as_ref().unwrap()[0], [20, 0, 255]);
    // The pixel nearest the centroid (2, 2) is index 22.
    assert_eq!(d.pixels.as_ref().unwrap()[0], 22);
    assert!((d.normals.as_ref().unwrap()[0] - Vector3::new(0.0, 0.6, 0.8)).norm() < 1e-6);
}

#[test]
fn voxel_bad_input_and_empty() {
    let c = tilted_plane(4, 0.0);
    for v in [0.0, -1.0, f32::NAN, f32::INFINITY, 1e-30] {
        assert!(
            matches!(
                voxel_downsample(&c, v),
                Err(PclError::InvalidParameter { .. })
            ),
            "{v}"
        );
    }
    let mut e = PointCloud::new();
    e.colors = Some(vec![]);
    let d = voxel_downsample(&e, 0.01).unwrap();
    assert!(d.is_empty() && d.colors == Some(vec![]));
}

/// The voxel definition computed directly: every occupied voxel (grid
/// anchored at the cloud's minimum) with the centroid of its points.
fn voxel_reference(c: &PointCloud, v: f32) -> HashMap<[i64; 3], Point3<f32>> {
    let (lo, _) = c.bounds().unwrap();
    let mut map: HashMap<[i64; 3], (Vector3<f64>, usize)> = HashMap::new();
    for p in &c.points {
        let key =
            [0, 1, 2].map(|i| ((f64::from(p[i]) - f64::from(lo[i])) / f64::from(v)).floor() as i64);
        let e = map.entry(key).or_insert((Vector3::zeros(), 0));
        e.0 += p.coords.cast::<f64>();
        e.1 += 1;
    }
    map.into_iter()
        .map(|(k, (s, n))| (k, Point3::from((s / n as f64).cast::<f32>())))
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 1000, ..ProptestConfig::default() })]

    /// One point per occupied voxel: the output has exactly as many points
    /// as there are occupied voxels, and they pair off one to one with the
    /// voxels (each output point is the centroid of a different occupied
    /// voxel, to 1e-5 m). The spreads exercise the dense-grid path (small
    /// clouds) and the hash paths (clouds spanning many cells).
    #[test]
    fn voxel_keeps_one_point_per_occupied_voxel(seed in any::<u64>(), n in 1usize..400, spread in prop::sample::select(vec![0.05f32, 3.0, 400.0]), v in 0.004f32..0.05) {
        let mut r = Lcg(seed);
        let pts: Vec<Point3<f32>> = (0..n)
            .map(|_| Point3::new(r.next() * spread, r.next() * spread, r.next() * 0.1))
            .collect();
        let c = PointCloud::from_points(pts);
        let got = voxel_downsample(&c, v).unwrap().points;
        let want: Vec<([i64; 3], Point3<f32>)> = voxel_reference(&c, v).into_iter().collect();
        prop_assert_eq!(got.len(), want.len(), "points vs occupied voxels");
        let mut taken = vec![false; want.len()];
        for p in &got {
            let (i, d) = want
                .iter()
                .enumerate()
                .map(|(i, (_, q))| (i, (p - q).norm()))
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .unwrap();
            prop_assert!(d < 1e-5, "{p:?} is {d} m from the nearest voxel centroid");
            prop_assert!(!taken[i], "two points for voxel {:?}", want[i].0);
            taken[i] = true;
        }
    }
}

#[test]
fn outliers_are_removed() {
    let mut c = tilted_plane(30, 0.001);
    let n_plane = c.len();
    c.points.push(Point3::new(0.0, 0.0, 1.5));
    c.points.push(Point3::new(0.3, 0.3, 0.4));
    c.pixels = Some((0..c.len() as u32).collect());
    let (kept, idx) = remove_statistical_outliers(&c, 20, 2.0).unwrap();
    assert!(!idx.contains(&n_plane) && !idx.contains(&(n_plane + 1)));
    assert!(idx.len() > n_plane * 95 / 100);
    assert_eq!(kept.len(), idx.len());
    assert_eq!(kept.pixels.as_ref().unwrap()[5], idx[5] as u32);
    assert!(idx.windows(2).all(|w| w[0] < w[1]));
    assert!(remove_statistical_outliers(&c, 1, 2.0).is_err());
    assert!(remove_statistical_outliers(&c, 20, f32::NAN).is_err());
    let (e, i) = remove_statistical_outliers(&PointCloud::new(), 20, 2.0).unwrap();
    assert!(e.is_empty() && i.is_empty());
}

#[test]
fn ransac_finds_the_table_deterministically() {
    let mut c = tilted_plane(40, 0.002);
    let n_plane = c.len();
    // An object above the plane (closer to the camera) and clutter.
    let mut r = Lcg(3);
    for _ in 0..600 {
        c.points.push(Point3::new(
            r.next() * 0.1,
            r.next() * 0.1,
            0.8 + r.next() * 0.1,
        ));
    }
    let params = RansacParams::default();
    let fit = fit_plane_ransac(&c, &params).unwrap();
    let true_n = Vector3::new(0.2, -0.1, -1.0).normalize();
    assert!(fit.plane.normal.dot(&true_n).abs() > 0.999);
    let on_plane = fit.inliers.iter().filter(|&&i| i < n_plane).count();
    assert!(on_plane > n_plane * 98 / 100, "{on_plane}");
    assert!(fit.inliers.iter().filter(|&&i| i >= n_plane).count() < 10);
    let again = fit_plane_ransac(&c, &params).unwrap();
    assert_eq!(fit, again);
    let other = fit_plane_ransac(&c, &RansacParams { seed: 9, ..params }).unwrap();
    assert!(other.plane.normal.dot(&true_n).abs() > 0.999);
}

#[test]
fn least_squares_plane_recovers_the_tilt_and_refuses_lines() {
    let c = tilted_plane(30, 0.002);
    let pl = fit_plane_least_squares(&c.points).unwrap();
    let true_n = Vector3::new(0.2, -0.1, -1.0).normalize();
    // 900 points of ±1 mm uniform noise over 30 cm: the normal within 0.1°
    assert!(pl.normal.dot(&true_n).abs() > 0.999_998, "{:?}", pl.normal);
    let on = Point3::new(0.05, -0.02, 1.0 + 0.2 * 0.05 + 0.1 * 0.02);
    assert!(pl.signed_distance(&on).abs() < 2e-4);
    let line: Vec<Point3<f32>> = (0..50).map(|i| Point3::new(i as f32, 2.0, 0.0)).collect();
    assert!(fit_plane_least_squares(&line).is_none());
    assert!(fit_plane_least_squares(&line[..2]).is_none());
    assert!(fit_plane_least_squares(&[]).is_none());
    let bad = [
        Point3::origin(),
        Point3::new(1.0, 0.0, 0.0),
        Point3::new(0.0, f32::NAN, 0.0),
    ];
    assert!(fit_plane_least_squares(&bad).is_none());
}

#[test]
fn ransac_bad_input() {
    let two = PointCloud::from_points(vec![Point3::origin(), Point3::new(1.0, 0.0, 0.0)]);
    assert!(matches!(
        fit_plane_ransac(&two, &RansacParams::default()),
        Err(PclError::TooFewPoints {
            needed: 3,
            got: 2,
            ..
        })
    ));
    let line = PointCloud::from_points((0..50).map(|i| Point3::new(i as f32, 0.0, 0.0)).collect());
    assert!(matches!(
        fit_plane_ransac(&line, &RansacParams::default()),
        Err(PclError::TooFewPoints { .. })
    ));
    let c = tilted_plane(5, 0.0);
    for p in [
        RansacParams {
            distance_m: 0.0,
            ..Default::default()
        },
        RansacParams {
            max_iterations: 0,
            ..Default::default()
        },
        RansacParams {
            probability: 0.0,
            ..Default::default()
        },
        RansacParams {
            probability: f64::NAN,
            ..Default::default()
        },
    ] {
        assert!(matches!(
            fit_plane_ransac(&c, &p),
            Err(PclError::InvalidParameter { .. })
        ));
    }
}

#[test]
fn clusters_split_separated_blobs() {
    let mut r = Lcg(11);
    let mut pts = Vec::new();
    let centres = [
        Point3::new(0.0, 0.0, 1.0),
        Point3::new(0.2, 0.0, 1.0),
        Point3::new(0.0, 0.3, 1.0),
    ];
    let sizes = [300, 150, 40];
    for (c, &n) in centres.iter().zip(&sizes) {
        for _ in 0..n {
            pts.push(c + Vector3::new(r.next(), r.next(), r.next()) * 0.02);
        }
    }
    pts.push(Point3::new(1.0, 1.0, 1.0)); // a lone point
    let cloud = PointCloud::from_points(pts);
    let cl = euclidean_clusters(&cloud, 0.01, 10, 10_000).unwrap();
    assert_eq!(
        cl.iter().map(Vec::len).collect::<Vec<_>>(),
        vec![300, 150, 40]
    );
    assert_eq!(cl[1][0], 300);
    assert!(cl.iter().all(|c| c.windows(2).all(|w| w[0] < w[1])));
    let all = euclidean_clusters(&cloud, 0.01, 1, 10_000).unwrap();
    assert_eq!(all.len(), 4);
    let capped = euclidean_clusters(&cloud, 0.01, 1, 200).unwrap();
    assert_eq!(capped.len(), 3);
    assert!(euclidean_clusters(&cloud, -1.0, 1, 10).is_err());
    assert!(euclidean_clusters(&cloud, 0.01, 11, 10).is_err());
    assert!(
        euclidean_clusters(&PointCloud::new(), 0.01, 1, 10)
            .unwrap()
            .is_empty()
    );
}
