//! Statistical outlier removal (Open3D's `remove_statistical_outlier`).

use crate::error::{PclError, check_cloud};
use crate::grid::{Scratch, grid_for_knn};
use crate::normals::{Knn, build_tree};
use langgrasp_core::PointCloud;
use rayon::prelude::*;
use std::num::NonZero;

/// Removes points whose mean distance to their neighbours is unusually
/// large.
///
/// For each point `i`, `m_i` is the mean Euclidean distance to its
/// `nb_neighbors` nearest points (the point itself included, as in Open3D).
/// With `μ` and `σ` the mean and sample standard deviation of the `m_i`, a
/// point is kept when `m_i ≤ μ + std_ratio · σ`. Returns the kept cloud (all
/// channels kept) and the sorted indices of the kept points.
///
/// An empty cloud gives an empty result.
///
/// # Errors
/// [`PclError::InvalidParameter`] when `nb_neighbors < 2` or `std_ratio`
/// is not finite; [`PclError::InvalidCloud`] for a malformed cloud.
pub fn remove_statistical_outliers(
    cloud: &PointCloud,
    nb_neighbors: usize,
    std_ratio: f32,
) -> Result<(PointCloud, Vec<usize>), PclError> {
    if nb_neighbors < 2 {
        return Err(PclError::param(
            "nb_neighbors",
            format!("{nb_neighbors} must be at least 2 (the point itself counts)"),
        ));
    }
    if !std_ratio.is_finite() {
        return Err(PclError::param(
            "std_ratio",
            format!("{std_ratio} must be finite"),
        ));
    }
    check_cloud(cloud)?;
    if cloud.is_empty() {
        return Ok((cloud.select(&[]), Vec::new()));
    }
    let Some(k) = NonZero::new(nb_neighbors) else {
        return Err(PclError::param("nb_neighbors", "must be positive"));
    };
    let mean_of = |nn: &[(f32, u32)]| {
        let s: f32 = nn.iter().map(|n| n.0.sqrt()).sum();
        f64::from(s) / nn.len().max(1) as f64
    };
    let mean_dist: Vec<f64> =
        if let Some(grid) = grid_for_knn(&cloud.points, k.get(), f32::INFINITY) {
            // Queries in grid order, results scattered back to the cloud's order.
            let sorted: Vec<f64> = (0..grid.len() as u32)
                .into_par_iter()
                .with_min_len(256)
                .map_init(Scratch::default, |sc, s| {
                    grid.knn_of(s, k.get(), f32::INFINITY, sc);
                    mean_of(&sc.found)
                })
                .collect();
            let mut mean_dist = vec![0.0; sorted.len()];
            for (s, m) in sorted.into_iter().enumerate() {
                mean_dist[grid.id(s as u32) as usize] = m;
            }
            mean_dist
        } else {
            let tree = build_tree(&cloud.points)?;
            let knn = Knn::new(&tree, &cloud.points, k);
            cloud
                .points
                .par_iter()
                .with_min_len(256)
                .map_init(
                    || Vec::with_capacity(k.get()),
                    |nn, p| {
                        knn.query_within_into(&[p.x, p.y, p.z], f32::INFINITY, k.get(), nn);
                        mean_of(nn)
                    },
                )
                .collect()
        };
    let n = mean_dist.len() as f64;
    let mu = mean_dist.iter().sum::<f64>() / n;
    let var = if mean_dist.len() > 1 {
        mean_dist.iter().map(|m| (m - mu) * (m - mu)).sum::<f64>() / (n - 1.0)
    } else {
        0.0
    };
    let threshold = mu + f64::from(std_ratio) * var.sqrt();
    let kept: Vec<usize> = mean_dist
        .iter()
        .enumerate()
        .filter(|(_, m)| **m <= threshold)
        .map(|(i, _)| i)
        .collect();
    Ok((cloud.select(&kept), kept))
}
