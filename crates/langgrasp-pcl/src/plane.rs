//! RANSAC plane fitting (table removal).

use crate::error::{PclError, check_cloud};
use langgrasp_core::PointCloud;
use nalgebra::{Matrix3, Point3, SymmetricEigen, Unit, Vector3};
use rand::Rng;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

/// A plane `n · p + d = 0` with unit normal `n`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    /// Unit normal.
    pub normal: Unit<Vector3<f32>>,
    /// Offset: `d = −n · p` for any point `p` on the plane, metres.
    pub d: f32,
}

impl Plane {
    /// Signed distance of `p` from the plane, metres (positive on the
    /// normal's side).
    #[inline]
    pub fn signed_distance(&self, p: &Point3<f32>) -> f32 {
        self.normal.dot(&p.coords) + self.d
    }

    /// The plane through three points, `None` when they are collinear.
    pub fn through(a: &Point3<f32>, b: &Point3<f32>, c: &Point3<f32>) -> Option<Plane> {
        let n = (b - a).cross(&(c - a));
        let len = n.norm();
        if !(len > 1e-12 && len.is_finite()) {
            return None;
        }
        let normal = Unit::new_unchecked(n / len);
        Some(Plane {
            normal,
            d: -normal.dot(&a.coords),
        })
    }
}

/// Parameters of [`fit_plane_ransac`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RansacParams {
    /// A point is an inlier when its distance to the plane is at most this, metres.
    pub distance_m: f32,
    /// The most hypotheses tried.
    pub max_iterations: u32,
    /// Stop early once a plane with this probability of being the best has
    /// been seen: after `log(1 − p) / log(1 − w³)` hypotheses with `w` the
    /// best inlier ratio so far (Open3D's rule). `1.0` disables early stopping.
    pub probability: f64,
    /// Seed of the hypothesis sampler (ChaCha8): equal seeds give equal results.
    pub seed: u64,
}

impl Default for RansacParams {
    /// 5 mm, 1000 iterations, p = 0.99999999, seed 0 (Open3D's
    /// `segment_plane(0.005, 3, 1000)`).
    fn default() -> Self {
        RansacParams {
            distance_m: 0.005,
            max_iterations: 1000,
            probability: 0.999_999_99,
            seed: 0,
        }
    }
}

/// The result of [`fit_plane_ransac`].
#[derive(Debug, Clone, PartialEq)]
pub struct PlaneFit {
    /// The plane, refined by least squares on the inliers of the best hypothesis.
    pub plane: Plane,
    /// Sorted indices of the points within `distance_m` of the refined plane.
    pub inliers: Vec<usize>,
}

/// Fits the dominant plane of a cloud with RANSAC.
///
/// Hypotheses are planes through 3 distinct points drawn by a seeded
/// ChaCha8 generator; they are scored (inlier count) in parallel in batches,
/// and the best (most inliers, earliest on ties) wins, so the result depends
/// only on the seed, not on the thread count. The winner is refined by
/// PCA on its inliers (the normal is the covariance's smallest eigenvector)
/// and its inliers recomputed.
///
/// # Errors
/// [`PclError::TooFewPoints`] with fewer than 3 points;
/// [`PclError::InvalidParameter`] for a non-positive distance, zero
/// iterations or a probability outside `(0, 1]`; [`PclError::InvalidCloud`].
/// A cloud without 3 non-collinear points among the sampled ones gives
/// [`PclError::TooFewPoints`] as well.
pub fn fit_plane_ransac(cloud: &PointCloud, params: &RansacParams) -> Result<PlaneFit, PclError> {
    if !(params.distance_m.is_finite() && params.distance_m > 0.0) {
        return Err(PclError::param(
            "distance_m",
            format!("{} must be finite and positive", params.distance_m),
        ));
    }
    if params.max_iterations == 0 {
        return Err(PclError::param("max_iterations", "must be at least 1"));
    }
    if !(params.probability > 0.0 && params.probability <= 1.0) {
        return Err(PclError::param(
            "probability",
            format!("{} must be in (0, 1]", params.probability),
        ));
    }
    check_cloud(cloud)?;
    let pts = &cloud.points;
    let n = pts.len();
    if n < 3 {
        return Err(PclError::TooFewPoints {
            what: "plane fit",
            needed: 3,
            got: n,
        });
    }
    let t = params.distance_m;
    let count = |pl: &Plane| {
        pts.iter()
            .filter(|p| pl.signed_distance(p).abs() <= t)
            .count()
    };

    let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
    let mut best: Option<(usize, Plane)> = None;
    let mut needed = u64::from(params.max_iterations);
    let mut done = 0u64;
    const BATCH: u64 = 32;
    while done < needed {
        let batch = BATCH.min(needed - done);
        let hyps: Vec<Option<Plane>> = (0..batch)
            .map(|_| {
                let a = rng.random_range(0..n);
                let mut b = rng.random_range(0..n - 1);
                if b >= a {
                    b += 1;
                }
                let mut c = rng.random_range(0..n - 2);
                for lo in [a.min(b), a.max(b)] {
                    if c >= lo {
                        c += 1;
                    }
                }
                Plane::through(&pts[a], &pts[b], &pts[c])
            })
            .collect();
        let scores: Vec<usize> = hyps
            .par_iter()
            .map(|h| h.as_ref().map_or(0, &count))
            .collect();
        for (h, s) in hyps.iter().zip(scores) {
            if let Some(pl) = h
                && best.is_none_or(|(bs, _)| s > bs)
            {
                best = Some((s, *pl));
            }
        }
        done += batch;
        if let Some((bs, _)) = best
            && params.probability < 1.0
        {
            let w = bs as f64 / n as f64;
            let denom = (1.0 - w * w * w).ln();
            if denom < 0.0 {
                let bound = ((1.0 - params.probability).ln() / denom).ceil();
                if bound.is_finite() && bound >= 0.0 {
                    needed = needed.min(bound as u64).max(done.min(needed));
                }
            }
        }
    }
    let Some((_, plane)) = best else {
        return Err(PclError::TooFewPoints {
            what: "plane fit (non-collinear)",
            needed: 3,
            got: 0,
        });
    };
    let inliers: Vec<usize> = (0..n)
        .filter(|&i| plane.signed_distance(&pts[i]).abs() <= t)
        .collect();
    let refined = refine(inliers.iter().map(|&i| &pts[i])).unwrap_or(plane);
    let refined_inliers: Vec<usize> = (0..n)
        .filter(|&i| refined.signed_distance(&pts[i]).abs() <= t)
        .collect();
    // Keep the refinement only if it does not lose support.
    let (plane, inliers) = if refined_inliers.len() >= inliers.len() {
        (refined, refined_inliers)
    } else {
        (plane, inliers)
    };
    Ok(PlaneFit { plane, inliers })
}

/// The least-squares plane through `points` (total least squares: the
/// normal is the covariance's smallest eigenvector, the plane passes
/// through the centroid). `None` with fewer than 3 points, or when they
/// are collinear or not finite.
///
/// ```
/// use langgrasp_pcl::fit_plane_least_squares;
/// use nalgebra::Point3;
/// let pts: Vec<Point3<f32>> = (0..25)
///     .map(|k| Point3::new((k % 5) as f32, (k / 5) as f32, 2.0))
///     .collect();
/// let plane = fit_plane_least_squares(&pts).unwrap();
/// assert!(plane.normal.z.abs() > 0.999);
/// assert!(plane.signed_distance(&Point3::new(7.0, -3.0, 2.0)).abs() < 1e-5);
/// ```
pub fn fit_plane_least_squares(points: &[Point3<f32>]) -> Option<Plane> {
    refine(points.iter())
}

/// Least-squares plane through points (PCA, two passes over `pts`), `None`
/// when degenerate.
fn refine<'a>(pts: impl Iterator<Item = &'a Point3<f32>> + Clone) -> Option<Plane> {
    let (mut mean, mut n) = (Vector3::<f64>::zeros(), 0usize);
    for p in pts.clone() {
        mean += p.coords.cast::<f64>();
        n += 1;
    }
    if n < 3 {
        return None;
    }
    mean /= n as f64;
    let mut cov = Matrix3::<f64>::zeros();
    for p in pts {
        let d = p.coords.cast::<f64>() - mean;
        cov += d * d.transpose();
    }
    let eig = SymmetricEigen::new(cov);
    let (imin, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|a, b| a.1.total_cmp(b.1))?;
    // collinear (or coincident) points span no plane: the two smaller
    // eigenvalues both vanish next to the largest
    let mut ev = [eig.eigenvalues[0], eig.eigenvalues[1], eig.eigenvalues[2]];
    ev.sort_by(f64::total_cmp);
    if ev[1].partial_cmp(&(1e-10 * ev[2])) != Some(std::cmp::Ordering::Greater) {
        return None;
    }
    let nrm = eig.eigenvectors.column(imin).into_owned();
    let len = nrm.norm();
    if !(len > 0.0 && len.is_finite()) {
        return None;
    }
    let nrm = (nrm / len).cast::<f32>();
    let normal = Unit::new_normalize(nrm);
    Some(Plane {
        normal,
        d: -(normal.into_inner().cast::<f64>().dot(&mean)) as f32,
    })
}
