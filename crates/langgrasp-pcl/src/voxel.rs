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
/// Cost: O(n), one pass over the points to assign voxels and accumulate
/// centroids, no per-point allocation. When the grid spanned by the cloud
/// has at most `2 n + 4096` cells, occupied cells are found through a dense
/// index array; otherwise through an open-addressing table keyed on the
/// packed cell index `(z · ny + y) · nx + x` (a `u64`), or, for grids of
/// more than 2⁶⁴ cells, a hash map on the three coordinates.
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
    let Some((lo, hi)) = checked_bounds(cloud)? else {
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
    // Per-axis largest cell index (exact in i64: at most 2⁴⁰).
    let top = dims.map(|d| d as i64 - 1);
    let coord = |p: &Point3<f32>| -> [u64; 3] {
        // `v ≥ l`, so truncation is the floor (one conversion instruction
        // to i64, no libm call).
        let c = |v: f32, l: f64, t: i64| (((f64::from(v) - l) * inv) as i64).min(t) as u64;
        [
            c(p.x, lo64[0], top[0]),
            c(p.y, lo64[1], top[1]),
            c(p.z, lo64[2], top[2]),
        ]
    };

    // slot_of[i] = output voxel of point i, numbered in first-occurrence
    // order.
    let n = cloud.len();
    let mut slot_of: Vec<u32> = Vec::with_capacity(n);
    let total = dims[0] * dims[1] * dims[2];
    let (dx, dy) = (dims[0] as u64, dims[1] as u64);
    let m = if total <= (2 * n) as f64 + 4096.0 {
        // Dense: one u32 per cell of the grid (at most ~8 bytes per point).
        let mut grid = vec![u32::MAX; total as usize];
        let mut next = 0u32;
        for p in &cloud.points {
            let [x, y, z] = coord(p);
            let Some(cell) = grid.get_mut(((z * dy + y) * dx + x) as usize) else {
                continue;
            };
            if *cell == u32::MAX {
                *cell = next;
                next += 1;
            }
            slot_of.push(*cell);
        }
        next as usize
    } else if total < 1.8e19 {
        // Sparse: the packed cell index `(z·dy + y)·dx + x` (fits u64) in an
        // open-addressing table, linear probing, load ≤ 1/2.
        let mut table = KeyTable::with_capacity(n);
        for p in &cloud.points {
            let [x, y, z] = coord(p);
            slot_of.push(table.slot((z * dy + y) * dx + x));
        }
        table.len as usize
    } else {
        let mut map: HashMap<[u64; 3], u32> = HashMap::with_capacity(n / 4 + 1);
        for p in &cloud.points {
            let next = map.len() as u32;
            slot_of.push(*map.entry(coord(p)).or_insert(next));
        }
        map.len()
    };
    // Centroid sums, one pass in point order.
    let mut sum: Vec<[f64; 3]> = vec![[0.0; 3]; m];
    let mut count: Vec<u32> = vec![0; m];
    for (p, &s) in cloud.points.iter().zip(&slot_of) {
        if let (Some(a), Some(c)) = (sum.get_mut(s as usize), count.get_mut(s as usize)) {
            a[0] += f64::from(p.x);
            a[1] += f64::from(p.y);
            a[2] += f64::from(p.z);
            *c += 1;
        }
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

/// An axis-aligned box `(lo, hi)`.
type Bounds = (Point3<f32>, Point3<f32>);

/// The cloud checked as [`check_cloud`] does and its bounds, in one pass
/// over the points: the bounds by plain compares, finiteness by a running
/// sum of `v · 0` (`NaN` exactly when some coordinate is not finite); only
/// then is the full check run, for its precise error.
fn checked_bounds(cloud: &PointCloud) -> Result<Option<Bounds>, PclError> {
    let n = cloud.points.len();
    let lens_ok = [
        cloud.normals.as_ref().map(Vec::len),
        cloud.colors.as_ref().map(Vec::len),
        cloud.pixels.as_ref().map(Vec::len),
    ]
    .iter()
    .all(|l| l.is_none_or(|l| l == n));
    let Some(first) = cloud.points.first() else {
        check_cloud(cloud)?;
        return Ok(None);
    };
    let (mut lo, mut hi) = ([first.x, first.y, first.z], [first.x, first.y, first.z]);
    let mut poison = [0f32; 3];
    for p in &cloud.points {
        for i in 0..3 {
            let v = p[i];
            lo[i] = if v < lo[i] { v } else { lo[i] };
            hi[i] = if v > hi[i] { v } else { hi[i] };
            poison[i] += v * 0.0;
        }
    }
    if !lens_ok || poison.iter().any(|v| v.is_nan()) {
        check_cloud(cloud)?;
    }
    Ok(Some((Point3::from(lo), Point3::from(hi))))
}

/// An open-addressing map from packed voxel keys to first-occurrence slot
/// numbers: power-of-two table at most half full, Fibonacci hashing, linear
/// probing. No allocation after construction.
struct KeyTable {
    keys: Vec<u64>,
    slots: Vec<u32>,
    shift: u32,
    len: u32,
}

impl KeyTable {
    /// A table for up to `n` distinct keys.
    fn with_capacity(n: usize) -> Self {
        let cap = (2 * n).max(16).next_power_of_two();
        KeyTable {
            keys: vec![0; cap],
            slots: vec![u32::MAX; cap],
            shift: 64 - cap.trailing_zeros(),
            len: 0,
        }
    }

    /// The slot of `key`, assigning the next slot number if it is new.
    #[inline]
    fn slot(&mut self, key: u64) -> u32 {
        let mask = self.keys.len() - 1;
        let mut i = (key.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> self.shift) as usize;
        loop {
            let (Some(k), Some(s)) = (self.keys.get_mut(i), self.slots.get_mut(i)) else {
                return u32::MAX;
            };
            if *s == u32::MAX {
                *k = key;
                *s = self.len;
                self.len += 1;
                return *s;
            }
            if *k == key {
                return *s;
            }
            i = (i + 1) & mask;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The fused check reports what `check_cloud` reports: a NaN or an
    /// infinite coordinate anywhere, or a channel of the wrong length.
    #[test]
    fn fused_check_catches_bad_clouds() {
        let good: Vec<Point3<f32>> = (0..50).map(|i| Point3::new(i as f32, 0.5, 1.0)).collect();
        assert!(voxel_downsample(&PointCloud::from_points(good.clone()), 0.1).is_ok());
        for bad in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY] {
            for at in [0usize, 17, 49] {
                for axis in 0..3 {
                    let mut pts = good.clone();
                    pts[at][axis] = bad;
                    let r = voxel_downsample(&PointCloud::from_points(pts), 0.1);
                    assert!(
                        matches!(r, Err(PclError::InvalidCloud { .. })),
                        "{bad} at {at}"
                    );
                }
            }
        }
        let mut c = PointCloud::from_points(good);
        c.pixels = Some(vec![0; 49]);
        assert!(matches!(
            voxel_downsample(&c, 0.1),
            Err(PclError::InvalidCloud { .. })
        ));
    }

    /// The three slot-assignment paths (dense grid, packed-key table,
    /// `[u64; 3]` hash map for grids beyond 2⁶⁴ cells) give the same voxels,
    /// in first-occurrence order, for the same relative layout.
    #[test]
    fn all_paths_agree() {
        // Point pairs 0.1 voxel apart, pairs one voxel apart, spread over a
        // grid whose total size picks the path.
        let layout = |far: f32| -> Vec<Point3<f32>> {
            let mut v = Vec::new();
            for i in 0..6 {
                let base = Point3::new(i as f32, (i % 2) as f32, (i % 3) as f32);
                v.push(base);
                v.push(base + Vector3::new(0.1, 0.0, 0.0));
            }
            v.push(Point3::new(far, far, far));
            v.push(Point3::new(far, far, far));
            v
        };
        // Voxel 1: far = 10 -> dense; 1e5 -> packed table; 1e7 -> map.
        let mut results = Vec::new();
        for far in [10.0f32, 1e5, 1e7] {
            let c = PointCloud::from_points(layout(far));
            let d = voxel_downsample(&c, 1.0).unwrap();
            results.push(d.points);
        }
        assert_eq!(results[0].len(), 7);
        for r in &results[1..] {
            assert_eq!(r.len(), 7);
            for (a, b) in r.iter().zip(&results[0]).take(6) {
                assert!((a - b).norm() < 1e-3, "{a} vs {b}");
            }
        }
        assert!((results[0][0].x - 0.05).abs() < 1e-6);
    }
}
