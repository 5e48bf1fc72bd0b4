//! Voxel-grid downsampling.

use crate::error::{PclError, check_cloud};
use langgrasp_core::PointCloud;
use nalgebra::{Point3, Vector3};
use std::collections::HashMap;

/// Largest per-axis voxel coordinate accepted (keeps keys exact in `i64`
/// and in the `f64` arithmetic that computes them).
const MAX_AXIS_CELLS: f64 = (1u64 << 40) as f64;

/// Downsamples a cloud to one point per occupied voxel of edge `voxel_m`
/// metres (the grid is anchored at the cloud's minimum corner, as in
/// Open3D's `voxel_down_sample`).
///
/// Each output point is the centroid of the points in its voxel. Channels
/// are kept: normals are averaged and renormalised (a voxel whose normals
/// cancel out keeps its first point's normal), colours are averaged (rounded
/// to nearest), and the pixel index is that of the voxel's point nearest to
/// the centroid (so it still names a real pixel of the source image).
/// Voxels come out in the order of their first point, so the result is
/// deterministic.
///
/// Cost: O(n). When the grid spanned by the cloud has at most
/// `max(8 n, 2²⁰)` cells, occupied cells are found through a dense index
/// array; otherwise through a hash map.
///
/// # Errors
/// [`PclError::InvalidParameter`] when `voxel_m` is not finite and positive
/// or is so small that the cloud spans more than 2⁴⁰ voxels along an axis;
/// [`PclError::InvalidCloud`] for channels of the wrong length or
/// non-finite points. An empty cloud gives an empty cloud (channels kept as
/// empty channels).
pub fn voxel_downsample(cloud: &PointCloud, voxel_m: f32) -> Result<PointCloud, PclError> {
    if !(voxel_m.is_finite() && voxel_m > 0.0) {
        return Err(PclError::param(
            "voxel_m",
            format!("{voxel_m} must be finite and positive"),
        ));
    }
    check_cloud(cloud)?;
    let Some((lo, hi)) = bounds(&cloud.points) else {
        return Ok(PointCloud {
            points: Vec::new(),
            normals: cloud.normals.as_ref().map(|_| Vec::new()),
            colors: cloud.colors.as_ref().map(|_| Vec::new()),
            pixels: cloud.pixels.as_ref().map(|_| Vec::new()),
        });
    };
    let inv = 1.0 / f64::from(voxel_m);
    let cells = |a: f32, b: f32| ((f64::from(b) - f64::from(a)) * inv).floor() + 1.0;
    let dims = [cells(lo.x, hi.x), cells(lo.y, hi.y), cells(lo.z, hi.z)];
    if dims.iter().any(|&d| d.is_nan() || d > MAX_AXIS_CELLS) {
        return Err(PclError::param(
            "voxel_m",
            format!("{voxel_m} m is too small for a cloud spanning {lo} to {hi}"),
        ));
    }
    let lo64 = [f64::from(lo.x), f64::from(lo.y), f64::from(lo.z)];
    let coord = |p: &Point3<f32>| -> [u64; 3] {
        // `v ≥ l`, so truncation is the floor (and needs no libm call).
        let c = |v: f32, l: f64, d: f64| (((f64::from(v) - l) * inv) as u64).min(d as u64 - 1);
        [
            c(p.x, lo64[0], dims[0]),
            c(p.y, lo64[1], dims[1]),
            c(p.z, lo64[2], dims[2]),
        ]
    };

    // slot[i] = output voxel of point i, assigned in first-occurrence order.
    let n = cloud.len();
    let mut slot_of = Vec::with_capacity(n);
    let mut n_voxels: u32 = 0;
    let total = dims[0] * dims[1] * dims[2];
    let dense_limit = (8.0 * n as f64).max((1u64 << 20) as f64);
    if total <= dense_limit {
        let (dx, dy) = (dims[0] as u64, dims[1] as u64);
        let mut grid = vec![u32::MAX; total as usize];
        for p in &cloud.points {
            let [x, y, z] = coord(p);
            let cell = &mut grid[((z * dy + y) * dx + x) as usize];
            if *cell == u32::MAX {
                *cell = n_voxels;
                n_voxels += 1;
            }
            slot_of.push(*cell);
        }
    } else {
        let mut map: HashMap<[u64; 3], u32> = HashMap::with_capacity(n / 4 + 1);
        for p in &cloud.points {
            let next = n_voxels;
            let s = *map.entry(coord(p)).or_insert(next);
            if s == next {
                n_voxels += 1;
            }
            slot_of.push(s);
        }
    }

    let m = n_voxels as usize;
    let mut sum = vec![[0f64; 3]; m];
    let mut count = vec![0u32; m];
    for (p, &s) in cloud.points.iter().zip(&slot_of) {
        let a = &mut sum[s as usize];
        a[0] += f64::from(p.x);
        a[1] += f64::from(p.y);
        a[2] += f64::from(p.z);
        count[s as usize] += 1;
    }
    let points: Vec<Point3<f32>> = sum
        .iter()
        .zip(&count)
        .map(|(a, &c)| {
            let c = f64::from(c);
            Point3::new((a[0] / c) as f32, (a[1] / c) as f32, (a[2] / c) as f32)
        })
        .collect();

    let normals = cloud.normals.as_ref().map(|ns| {
        let mut acc = vec![Vector3::<f32>::zeros(); m];
        let mut first = vec![None; m];
        for (nv, &s) in ns.iter().zip(&slot_of) {
            acc[s as usize] += nv;
            first[s as usize].get_or_insert(*nv);
        }
        acc.into_iter()
            .zip(first)
            .map(|(a, f)| {
                let len = a.norm();
                if len > 1e-12 && len.is_finite() {
                    a / len
                } else {
                    f.unwrap_or_else(Vector3::zeros)
                }
            })
            .collect()
    });
    let colors = cloud.colors.as_ref().map(|cs| {
        let mut acc = vec![[0u64; 3]; m];
        for (c, &s) in cs.iter().zip(&slot_of) {
            let a = &mut acc[s as usize];
            for j in 0..3 {
                a[j] += u64::from(c[j]);
            }
        }
        acc.iter()
            .zip(&count)
            .map(|(a, &c)| {
                let c = u64::from(c);
                [0, 1, 2].map(|j| ((a[j] + c / 2) / c).min(255) as u8)
            })
            .collect()
    });
    let pixels = cloud.pixels.as_ref().map(|px| {
        let mut best = vec![(f32::INFINITY, 0u32); m];
        for ((p, &pi), &s) in cloud.points.iter().zip(px).zip(&slot_of) {
            let d = (p - points[s as usize]).norm_squared();
            let b = &mut best[s as usize];
            if d < b.0 {
                *b = (d, pi);
            }
        }
        best.into_iter().map(|(_, pi)| pi).collect()
    });
    Ok(PointCloud {
        points,
        normals,
        colors,
        pixels,
    })
}

/// Axis-aligned bounds of finite points, by plain per-axis min/max (the
/// generic `Point3::inf`/`sup` fold is several times slower).
pub(crate) fn bounds(points: &[Point3<f32>]) -> Option<(Point3<f32>, Point3<f32>)> {
    let first = points.first()?;
    let (mut lo, mut hi) = ([first.x, first.y, first.z], [first.x, first.y, first.z]);
    for p in points {
        for i in 0..3 {
            lo[i] = lo[i].min(p[i]);
            hi[i] = hi[i].max(p[i]);
        }
    }
    Some((Point3::from(lo), Point3::from(hi)))
}
