//! Surface normals by principal component analysis of local neighbourhoods.
//!
//! For a point `p` with neighbours `q_1 … q_m` (the point itself included),
//! the covariance `C = (1/m) Σ (q_i − q̄)(q_i − q̄)ᵀ` is decomposed with
//! nalgebra's `SymmetricEigen`; the normal is the eigenvector of the
//! smallest eigenvalue (the direction of least spread). Its sign is chosen
//! so that it points toward the viewpoint: `n · (viewpoint − p) ≥ 0` (the
//! camera sits at the origin of the camera frame, so pass
//! `Point3::origin()` for a cloud in the camera frame).
//!
//! Neighbourhoods come from a kiddo `ImmutableKdTree` (balanced, tolerant
//! of the many equal coordinates of quantised depth). Points are processed
//! in parallel with rayon.

use crate::error::{PclError, check_cloud};
use kiddo::SquaredEuclidean;
use kiddo::immutable::float::kdtree::ImmutableKdTree;
use langgrasp_core::PointCloud;
use nalgebra::{Matrix3, Point3, SymmetricEigen, Vector3};
use rayon::prelude::*;
use std::num::NonZero;

/// The kd-tree used by every neighbourhood query of this crate: `f32`
/// coordinates, `u32` point indices, buckets of 32.
pub(crate) type Tree = ImmutableKdTree<f32, u32, 3, 32>;

/// Builds the kd-tree of a cloud's positions (fails beyond `u32::MAX` points).
pub(crate) fn build_tree(points: &[Point3<f32>]) -> Result<Tree, PclError> {
    if u32::try_from(points.len()).is_err() {
        return Err(PclError::InvalidCloud {
            reason: format!("{} points exceed the u32 index range", points.len()),
        });
    }
    let coords: Vec<[f32; 3]> = points.iter().map(|p| [p.x, p.y, p.z]).collect();
    Ok(Tree::new_from_slice(&coords))
}

/// Exact k-nearest-neighbour search tuned for dense surface clouds.
///
/// kiddo's `nearest_n` keeps a sorted/heap result set per query, which
/// dominates the cost at k ≈ 20–30. Here each query is a push-only radius
/// search (`within_unsorted`) with a radius `r` that usually holds at least
/// `k` points, followed by a partial selection (`select_nth_unstable`). If
/// fewer than `k` points come back the radius doubles and the query is
/// repeated, so the result is always the exact `k` nearest (or every point
/// of a cloud smaller than `k`). The starting radius is 1.25 × the median
/// k-th-neighbour distance of up to 64 sampled points (exact searches).
pub(crate) struct Knn<'a> {
    tree: &'a Tree,
    n: usize,
    r0: f32,
}

impl<'a> Knn<'a> {
    pub(crate) fn new(tree: &'a Tree, points: &[Point3<f32>], k: NonZero<usize>) -> Self {
        let n = points.len();
        let step = (n / 64).max(1);
        let mut kth: Vec<f32> = points
            .iter()
            .step_by(step)
            .filter_map(|p| {
                tree.nearest_n::<SquaredEuclidean>(&[p.x, p.y, p.z], k)
                    .last()
                    .map(|nb| nb.distance.sqrt())
            })
            .collect();
        kth.sort_by(f32::total_cmp);
        let med = kth.get(kth.len() / 2).copied().unwrap_or(0.0);
        let r0 = if med.is_finite() && med > 0.0 {
            1.25 * med
        } else {
            1e-3
        };
        Knn { tree, n, r0 }
    }

    /// The `k` nearest neighbours of `q` (the point itself included when it
    /// is in the cloud) as `(squared distance, index)`, unordered.
    pub(crate) fn query(&self, q: &[f32; 3], k: usize) -> Vec<(f32, u32)> {
        let k = k.min(self.n);
        let mut r = self.r0;
        loop {
            let mut found: Vec<(f32, u32)> = self
                .tree
                .within_unsorted::<SquaredEuclidean>(q, r * r)
                .into_iter()
                .map(|nb| (nb.distance, nb.item))
                .collect();
            if found.len() >= k || !r.is_finite() {
                if found.len() > k && k > 0 {
                    found.select_nth_unstable_by(k - 1, |a, b| a.0.total_cmp(&b.0));
                    found.truncate(k);
                }
                return found;
            }
            r *= 2.0;
        }
    }
}

/// Estimates a unit normal for every point from its `k` nearest neighbours
/// (the point itself included), oriented toward `viewpoint`, and stores
/// them in `cloud.normals` (replacing any there).
///
/// A point whose neighbourhood is degenerate (fewer than 3 points, or all
/// neighbours at the same place) gets the unit vector toward the viewpoint
/// (or `−z` if it sits at the viewpoint). An empty cloud gets an empty
/// normal channel.
///
/// # Errors
/// [`PclError::InvalidParameter`] when `k < 3` or the viewpoint is not
/// finite; [`PclError::InvalidCloud`] when the cloud's channels disagree in
/// length or a point is not finite.
pub fn estimate_normals(
    cloud: &mut PointCloud,
    k: usize,
    viewpoint: Point3<f32>,
) -> Result<(), PclError> {
    if k < 3 {
        return Err(PclError::param(
            "k",
            format!("{k} neighbours cannot span a plane (need at least 3)"),
        ));
    }
    let Some(k) = NonZero::new(k) else {
        return Err(PclError::param("k", "must be positive"));
    };
    estimate(cloud, viewpoint, Search::Knn(k))
}

/// Like [`estimate_normals`], with the neighbourhood of Open3D's
/// `KDTreeSearchParamHybrid(radius, max_nn)`: the at most `max_nn` nearest
/// neighbours within `radius_m` metres (the point itself included).
///
/// # Errors
/// [`PclError::InvalidParameter`] when `radius_m` is not finite and
/// positive, `max_nn < 3` or the viewpoint is not finite;
/// [`PclError::InvalidCloud`] as for [`estimate_normals`].
pub fn estimate_normals_radius(
    cloud: &mut PointCloud,
    radius_m: f32,
    max_nn: usize,
    viewpoint: Point3<f32>,
) -> Result<(), PclError> {
    if !(radius_m.is_finite() && radius_m > 0.0) {
        return Err(PclError::param(
            "radius_m",
            format!("{radius_m} must be finite and positive"),
        ));
    }
    if max_nn < 3 {
        return Err(PclError::param(
            "max_nn",
            format!("{max_nn} neighbours cannot span a plane (need at least 3)"),
        ));
    }
    let Some(max_nn) = NonZero::new(max_nn) else {
        return Err(PclError::param("max_nn", "must be positive"));
    };
    let r2 = radius_m * radius_m;
    estimate(cloud, viewpoint, Search::Hybrid { r2, max_nn })
}

/// How the neighbourhood of a point is chosen.
#[derive(Clone, Copy)]
enum Search {
    /// The `k` nearest.
    Knn(NonZero<usize>),
    /// The at most `max_nn` nearest within `sqrt(r2)`.
    Hybrid { r2: f32, max_nn: NonZero<usize> },
}

fn estimate(
    cloud: &mut PointCloud,
    viewpoint: Point3<f32>,
    search: Search,
) -> Result<(), PclError> {
    if !viewpoint.coords.iter().all(|c| c.is_finite()) {
        return Err(PclError::param("viewpoint", "must be finite"));
    }
    check_cloud(cloud)?;
    if cloud.is_empty() {
        cloud.normals = Some(Vec::new());
        return Ok(());
    }
    let tree = build_tree(&cloud.points)?;
    let points = &cloud.points;
    let k = match search {
        Search::Knn(k) => k,
        Search::Hybrid { max_nn, .. } => max_nn,
    };
    let knn = Some((Knn::new(&tree, points, k), k.get()));
    let neighbours = |q: &[f32; 3]| -> Vec<u32> {
        let found = match (search, &knn) {
            // Open3D's hybrid search, two exact ways: when `max_nn`
            // neighbours usually lie inside the radius (dense clouds), the
            // `max_nn` nearest cut to the radius; otherwise a push-only
            // radius search cut to the `max_nn` nearest.
            (Search::Hybrid { r2, .. }, Some((knn, k))) if knn.r0 * knn.r0 < r2 => {
                let mut found = knn.query(q, *k);
                found.retain(|&(d, _)| d <= r2);
                found
            }
            (Search::Hybrid { r2, max_nn }, _) => {
                let max_nn = max_nn.get();
                let mut found: Vec<(f32, u32)> = tree
                    .within_unsorted::<SquaredEuclidean>(q, r2)
                    .into_iter()
                    .map(|nb| (nb.distance, nb.item))
                    .collect();
                if found.len() > max_nn {
                    found.select_nth_unstable_by(max_nn - 1, |a, b| a.0.total_cmp(&b.0));
                    found.truncate(max_nn);
                }
                found
            }
            (Search::Knn(_), Some((knn, k))) => knn.query(q, *k),
            (Search::Knn(_), None) => Vec::new(),
        };
        found.into_iter().map(|(_, i)| i).collect()
    };
    let normals: Vec<Vector3<f32>> = points
        .par_iter()
        .with_min_len(256)
        .map(|p| {
            let idx = neighbours(&[p.x, p.y, p.z]);
            let n = pca_normal(points, &idx, p).unwrap_or_else(|| fallback(p, &viewpoint));
            orient(n, p, &viewpoint)
        })
        .collect();
    cloud.normals = Some(normals);
    Ok(())
}

/// The smallest-eigenvalue eigenvector of the neighbourhood covariance, or
/// `None` when it is degenerate.
pub(crate) fn pca_normal(
    points: &[Point3<f32>],
    idx: &[u32],
    origin: &Point3<f32>,
) -> Option<Vector3<f32>> {
    if idx.len() < 3 {
        return None;
    }
    // Work relative to the query point: small numbers, no cancellation.
    let mut sum = Vector3::<f32>::zeros();
    let mut outer = Matrix3::<f32>::zeros();
    for &i in idx {
        let d = points.get(i as usize)? - origin;
        sum += d;
        outer += d * d.transpose();
    }
    let m = idx.len() as f32;
    let mean = sum / m;
    let cov = outer / m - mean * mean.transpose();
    if !(cov.iter().all(|c| c.is_finite()) && cov.trace() > 0.0) {
        return None;
    }
    let eig = SymmetricEigen::new(cov);
    let (imin, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    let n = eig.eigenvectors.column(imin).into_owned();
    let len = n.norm();
    (len.is_finite() && len > 0.0).then(|| n / len)
}

fn fallback(p: &Point3<f32>, viewpoint: &Point3<f32>) -> Vector3<f32> {
    let d = viewpoint - p;
    let len = d.norm();
    if len > 0.0 && len.is_finite() {
        d / len
    } else {
        -Vector3::z()
    }
}

/// Flips `n` so that it points toward the viewpoint.
#[inline]
pub(crate) fn orient(n: Vector3<f32>, p: &Point3<f32>, viewpoint: &Point3<f32>) -> Vector3<f32> {
    if n.dot(&(viewpoint - p)) < 0.0 { -n } else { n }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The adaptive-radius search returns exactly the k nearest (compared
    /// by distance, so ties cannot make it flaky), on clustered data where
    /// the starting radius is wrong for many points.
    #[test]
    fn knn_is_exact() {
        let mut s = 12345u64;
        let mut next = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 40) as f32 / (1u64 << 24) as f32
        };
        let mut pts = Vec::new();
        for i in 0..600 {
            let spread = if i % 3 == 0 { 1.0 } else { 0.01 };
            pts.push(Point3::new(
                next() * spread,
                next() * spread,
                next() * spread,
            ));
        }
        let tree = build_tree(&pts).unwrap();
        for k in [1usize, 5, 20, 30, 700] {
            let knn = Knn::new(&tree, &pts, NonZero::new(k).unwrap());
            for q in pts.iter().step_by(37) {
                let mut got: Vec<f32> = knn
                    .query(&[q.x, q.y, q.z], k)
                    .iter()
                    .map(|&(d, i)| {
                        assert_eq!(d, (pts[i as usize] - q).norm_squared());
                        d
                    })
                    .collect();
                got.sort_by(f32::total_cmp);
                let mut all: Vec<f32> = pts.iter().map(|p| (p - q).norm_squared()).collect();
                all.sort_by(f32::total_cmp);
                all.truncate(k);
                assert_eq!(got.len(), all.len());
                for (a, b) in got.iter().zip(&all) {
                    assert!((a - b).abs() <= 1e-9 + 1e-5 * b, "k={k}: {a} vs {b}");
                }
            }
        }
    }
}
