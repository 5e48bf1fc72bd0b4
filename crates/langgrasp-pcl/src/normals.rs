//! Surface normals by principal component analysis of local neighbourhoods.
//!
//! For a point `p` with neighbours `q_1 … q_m` (the point itself included),
//! the covariance `C = (1/m) Σ (q_i − q̄)(q_i − q̄)ᵀ` is decomposed in
//! closed form (see `smallest_eigenvector`; nalgebra's `SymmetricEigen`
//! for ill-conditioned cases); the normal is the eigenvector of the
//! smallest eigenvalue (the direction of least spread). Its sign is chosen
//! so that it points toward the viewpoint: `n · (viewpoint − p) ≥ 0` (the
//! camera sits at the origin of the camera frame, so pass
//! `Point3::origin()` for a cloud in the camera frame).
//!
//! Neighbourhoods come from the exact uniform-grid search of
//! `crate::grid` (dense surface clouds: a few contiguous cell ranges per
//! query), or from a kiddo `ImmutableKdTree` for clouds spread too thinly
//! for a dense grid. Points are processed in parallel with rayon.

use crate::error::{PclError, check_cloud};
use crate::grid::{Scratch, grid_for_knn};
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
/// kiddo's `nearest_n` / `nearest_n_within` keep a heap per query, which
/// measured slower here at k ≈ 20–30. Each query is instead a push-only
/// radius search (`within_unsorted`) with a radius `r` that usually holds
/// at least `k` points, followed by a partial selection
/// (`select_nth_unstable`, no sort) into the caller's reused buffer. If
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
    #[cfg(test)]
    pub(crate) fn query(&self, q: &[f32; 3], k: usize) -> Vec<(f32, u32)> {
        let mut out = Vec::new();
        self.query_within_into(q, f32::INFINITY, k, &mut out);
        out
    }

    /// The at most `k` nearest neighbours of `q` with squared distance
    /// `≤ r2` (Open3D's hybrid search; `r2 = ∞` for plain kNN), written to
    /// `out` (cleared first) as `(squared distance, index)`, unordered.
    pub(crate) fn query_within_into(
        &self,
        q: &[f32; 3],
        r2: f32,
        k: usize,
        out: &mut Vec<(f32, u32)>,
    ) {
        out.clear();
        let k = k.min(self.n);
        if k == 0 {
            return;
        }
        let fill = |out: &mut Vec<(f32, u32)>, rr: f32| {
            out.clear();
            out.extend(
                self.tree
                    .within_unsorted::<SquaredEuclidean>(q, rr)
                    .into_iter()
                    .map(|nb| (nb.distance, nb.item)),
            );
        };
        let cut = |out: &mut Vec<(f32, u32)>| {
            if out.len() > k {
                out.select_nth_unstable_by(k - 1, |a, b| a.0.total_cmp(&b.0));
                out.truncate(k);
            }
        };
        if r2 <= self.r0 * self.r0 {
            // The radius is the tighter bound: one radius search, cut to k.
            fill(out, r2);
            cut(out);
            return;
        }
        let mut r = self.r0;
        loop {
            fill(out, r * r);
            if out.len() >= k || !r.is_finite() {
                cut(out);
                break;
            }
            r *= 2.0;
        }
        if r2.is_finite() {
            out.retain(|&(d, _)| d <= r2);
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
    let points = &cloud.points;
    let (r2, k) = match search {
        Search::Knn(k) => (f32::INFINITY, k),
        // Open3D's hybrid search: the `max_nn` nearest within the radius.
        Search::Hybrid { r2, max_nn } => (r2, max_nn),
    };
    let normals: Vec<Vector3<f32>> = if let Some(grid) = grid_for_knn(points, k.get(), r2) {
        // Queries in grid order (neighbouring queries share cells in
        // cache), results scattered back to the cloud's order.
        let sorted: Vec<Vector3<f32>> = (0..grid.len() as u32)
            .into_par_iter()
            .with_min_len(256)
            .map_init(Scratch::default, |sc, s| {
                grid.knn_of(s, k.get(), r2, sc);
                let p = Point3::from(grid.point(s));
                normal_at(&p, sc.found.iter().map(|&(_, t)| grid.point(t)), &viewpoint)
            })
            .collect();
        let mut normals = vec![Vector3::zeros(); sorted.len()];
        for (s, n) in sorted.into_iter().enumerate() {
            normals[grid.id(s as u32) as usize] = n;
        }
        normals
    } else {
        let tree = build_tree(points)?;
        let knn = Knn::new(&tree, points, k);
        points
            .par_iter()
            .with_min_len(256)
            .map_init(
                || Vec::with_capacity(k.get()),
                |found, p| {
                    knn.query_within_into(&[p.x, p.y, p.z], r2, k.get(), found);
                    let nbs = found
                        .iter()
                        .filter_map(|&(_, i)| points.get(i as usize).map(|q| [q.x, q.y, q.z]));
                    normal_at(p, nbs, &viewpoint)
                },
            )
            .collect()
    };
    cloud.normals = Some(normals);
    Ok(())
}

/// The smallest-eigenvalue eigenvector of the covariance of the points
/// `nbs` (see the module docs), or `None` when it is degenerate (fewer than
/// 3 points, all at one place, or non-finite).
///
/// The 3 × 3 covariance ([`covariance`], relative to `origin`) is solved in
/// closed form by [`smallest_eigenvector`].
pub(crate) fn pca_normal(
    nbs: impl Iterator<Item = [f32; 3]>,
    origin: &Point3<f32>,
) -> Option<Vector3<f32>> {
    let n = smallest_eigenvector(covariance(nbs, origin)?)?;
    Some(Vector3::new(n.x as f32, n.y as f32, n.z as f32))
}

/// The covariance `Σ dᵢdᵢᵀ/m − d̄d̄ᵀ` of the points `pts`, as
/// `[xx, xy, xz, yy, yz, zz]` (the layout [`smallest_eigenvector`] takes),
/// or `None` for fewer than 3 points, a non-finite sum or no spread.
///
/// The sums are taken in one pass in `f32` over the offsets `d = q − origin`
/// (small numbers near the points: no cancellation worth the name), the
/// covariance is formed from them in `f64`.
///
/// ```
/// use langgrasp_pcl::normals::covariance;
/// use nalgebra::Point3;
/// let pts = [[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.5, 0.0], [0.0, -0.5, 0.0]];
/// let c = covariance(pts.into_iter(), &Point3::origin()).unwrap();
/// assert_eq!(c, [0.5, 0.0, 0.0, 0.125, 0.0, 0.0]);
/// assert!(covariance(pts[..2].iter().copied(), &Point3::origin()).is_none());
/// ```
pub fn covariance(pts: impl Iterator<Item = [f32; 3]>, origin: &Point3<f32>) -> Option<[f64; 6]> {
    // Sums of d and of the six distinct entries of d dᵀ.
    let (mut s, mut o, mut m) = ([0f32; 3], [0f32; 6], 0u32);
    for q in pts {
        let d = Vector3::new(q[0] - origin.x, q[1] - origin.y, q[2] - origin.z);
        s[0] += d.x;
        s[1] += d.y;
        s[2] += d.z;
        o[0] += d.x * d.x;
        o[1] += d.x * d.y;
        o[2] += d.x * d.z;
        o[3] += d.y * d.y;
        o[4] += d.y * d.z;
        o[5] += d.z * d.z;
        m += 1;
    }
    if m < 3 {
        return None;
    }
    let inv = 1.0 / f64::from(m);
    let mean = s.map(|v| f64::from(v) * inv);
    let e = |k: usize, a: usize, b: usize| f64::from(o[k]) * inv - mean[a] * mean[b];
    let cov = [
        e(0, 0, 0),
        e(1, 0, 1),
        e(2, 0, 2),
        e(3, 1, 1),
        e(4, 1, 2),
        e(5, 2, 2),
    ];
    (cov.iter().all(|c| c.is_finite()) && cov[0] + cov[3] + cov[5] > 0.0).then_some(cov)
}

/// The unit eigenvector of the smallest eigenvalue of the symmetric matrix
/// `[[a, b, c], [b, d, e], [c, e, f]]` given as `[a, b, c, d, e, f]`.
///
/// Closed form (Smith 1961): with `q = tr(A)/3`, `p = sqrt(tr((A − qI)²)/6)`
/// and `r = det((A − qI)/p)/2`, the eigenvalues are
/// `q + 2p·cos(acos(r)/3 + 2πj/3)`, `j = 0, 1, 2`; the smallest is `j = 1`.
/// Its eigenvector spans the null space of `A − λ_min·I`: the longest of the
/// cross products of that matrix's rows. When the two smallest eigenvalues
/// are too close for that to be well conditioned (a neighbourhood spread
/// along a line, or isotropic), nalgebra's iterative `SymmetricEigen` decides
/// instead. `None` for a non-finite or zero matrix. (The largest
/// eigenvalue's eigenvector is the smallest one of `−A`.)
///
/// ```
/// use langgrasp_pcl::normals::smallest_eigenvector;
/// // eigenvalues 3 (along x), 1 (y) and 0.5 (z)
/// let n = smallest_eigenvector([3.0, 0.0, 0.0, 1.0, 0.0, 0.5]).unwrap();
/// assert!((n.z.abs() - 1.0).abs() < 1e-12);
/// let a = smallest_eigenvector([-3.0, 0.0, 0.0, -1.0, 0.0, -0.5]).unwrap();
/// assert!((a.x.abs() - 1.0).abs() < 1e-12);
/// ```
pub fn smallest_eigenvector(m: [f64; 6]) -> Option<Vector3<f64>> {
    let scale = m.iter().fold(0f64, |a, v| a.max(v.abs()));
    if !(m.iter().all(|v| v.is_finite()) && scale.is_finite() && scale > 0.0) {
        return None;
    }
    let [a, b, c, d, e, f] = m.map(|v| v / scale);
    let q = (a + d + f) / 3.0;
    let off = b * b + c * c + e * e;
    let (aq, dq, fq) = (a - q, d - q, f - q);
    let p = ((aq * aq + dq * dq + fq * fq + 2.0 * off) / 6.0).sqrt();
    if p > 1e-12 {
        let det = aq * (dq * fq - e * e) - b * (b * fq - e * c) + c * (b * e - dq * c);
        let r = (det / (2.0 * p * p * p)).clamp(-1.0, 1.0);
        let phi = r.acos() / 3.0;
        let l_max = q + 2.0 * p * phi.cos();
        let l_min = q + 2.0 * p * (phi + 2.0 * std::f64::consts::FRAC_PI_3).cos();
        let l_mid = 3.0 * q - l_max - l_min;
        let r0 = Vector3::new(a - l_min, b, c);
        let r1 = Vector3::new(b, d - l_min, e);
        let r2 = Vector3::new(c, e, f - l_min);
        let cands = [r0.cross(&r1), r0.cross(&r2), r1.cross(&r2)];
        let (best, len2) =
            cands
                .iter()
                .map(|v| (v, v.norm_squared()))
                .fold(
                    (&cands[0], -1.0),
                    |acc, x| if x.1 > acc.1 { x } else { acc },
                );
        // |cross| ≈ (λ_max − λ_min)(λ_mid − λ_min) for a simple λ_min.
        let gap = (l_max - l_min) * (l_mid - l_min);
        if gap > 1e-9 * (l_max - l_min) * (l_max - l_min) && len2.is_finite() && len2 > 0.0 {
            return Some(best / len2.sqrt());
        }
    }
    let mat = Matrix3::new(a, b, c, b, d, e, c, e, f);
    let eig = SymmetricEigen::new(mat);
    let (imin, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|x, y| x.1.total_cmp(y.1))?;
    let n = eig.eigenvectors.column(imin).into_owned();
    let len = n.norm();
    (len.is_finite() && len > 0.0).then(|| n / len)
}

/// The oriented normal at `p` from its neighbourhood `nbs`.
#[inline]
fn normal_at(
    p: &Point3<f32>,
    nbs: impl Iterator<Item = [f32; 3]>,
    viewpoint: &Point3<f32>,
) -> Vector3<f32> {
    let n = pca_normal(nbs, p).unwrap_or_else(|| fallback(p, viewpoint));
    orient(n, p, viewpoint)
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

    /// The closed-form solver agrees with nalgebra's iterative one on random
    /// symmetric matrices, including nearly planar and nearly linear spreads.
    #[test]
    fn closed_form_eigenvector_matches_nalgebra() {
        let mut s = 987654321u64;
        let mut next = || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for case in 0..3000 {
            // A = R diag(l) Rᵀ with a random rotation and spread.
            let axis = Vector3::new(next(), next(), next());
            let rot = nalgebra::Rotation3::new(axis * 6.0);
            let l = match case % 3 {
                0 => [1.0, 0.5 + next(), 1e-6 * (next() + 0.5)],
                1 => [1.0, 1e-3 * (next() + 0.5), 1e-7 * (next() + 0.5)],
                _ => [next() + 0.5, next() + 0.5, next() + 0.5],
            };
            let a =
                rot.matrix() * Matrix3::from_diagonal(&Vector3::from(l)) * rot.matrix().transpose();
            let m = [
                a[(0, 0)],
                a[(0, 1)],
                a[(0, 2)],
                a[(1, 1)],
                a[(1, 2)],
                a[(2, 2)],
            ];
            let got = smallest_eigenvector(m).unwrap();
            assert!((got.norm() - 1.0).abs() < 1e-9);
            let imin = (0..3).min_by(|&i, &j| l[i].total_cmp(&l[j])).unwrap();
            let want = rot.matrix().column(imin).into_owned();
            // Compare the residual ‖A n − λ n‖, robust to sign and to the
            // eigenvalues' conditioning.
            let resid = (a * got - got * l[imin]).norm();
            let scale = l.iter().fold(0f64, |x, y| x.max(*y));
            let sorted = {
                let mut t = l;
                t.sort_by(f64::total_cmp);
                t
            };
            let sep = (sorted[1] - sorted[0]) / scale;
            assert!(resid <= 1e-9 * scale, "case {case}: residual {resid}");
            if sep > 1e-3 {
                assert!(
                    got.dot(&want).abs() > 1.0 - 1e-6,
                    "case {case}: {got} vs {want}"
                );
            }
        }
        assert!(smallest_eigenvector([0.0; 6]).is_none());
        assert!(smallest_eigenvector([f64::NAN, 0.0, 0.0, 1.0, 0.0, 1.0]).is_none());
        // Isotropic: any unit vector is right.
        let iso = smallest_eigenvector([2.0, 0.0, 0.0, 2.0, 0.0, 2.0]).unwrap();
        assert!((iso.norm() - 1.0).abs() < 1e-12);
    }
}
