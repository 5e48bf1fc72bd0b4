//! Euclidean clustering (connected components under a distance threshold).

use crate::error::{PclError, check_cloud};
use crate::normals::build_tree;
use kiddo::SquaredEuclidean;
use langgrasp_core::PointCloud;

/// Splits a cloud into Euclidean clusters: two points are in the same
/// cluster when a chain of points, each within `tolerance_m` of the next,
/// joins them (region growing over kd-tree radius queries, as PCL's
/// `EuclideanClusterExtraction`).
///
/// Clusters with fewer than `min_size` or more than `max_size` points are
/// dropped. Each cluster's indices are sorted; clusters are ordered by size,
/// largest first (ties: smallest first index first). An empty cloud gives
/// no clusters.
///
/// # Errors
/// [`PclError::InvalidParameter`] for a tolerance that is not finite and
/// positive or `min_size > max_size`; [`PclError::InvalidCloud`].
pub fn euclidean_clusters(
    cloud: &PointCloud,
    tolerance_m: f32,
    min_size: usize,
    max_size: usize,
) -> Result<Vec<Vec<usize>>, PclError> {
    if !(tolerance_m.is_finite() && tolerance_m > 0.0) {
        return Err(PclError::param(
            "tolerance_m",
            format!("{tolerance_m} must be finite and positive"),
        ));
    }
    if min_size > max_size {
        return Err(PclError::param(
            "min_size",
            format!("{min_size} exceeds max_size = {max_size}"),
        ));
    }
    check_cloud(cloud)?;
    let n = cloud.len();
    if n == 0 {
        return Ok(Vec::new());
    }
    let tree = build_tree(&cloud.points)?;
    let r2 = tolerance_m * tolerance_m;
    let mut label = vec![u32::MAX; n];
    let mut clusters = Vec::new();
    let mut queue = Vec::new();
    for seed in 0..n {
        if label[seed] != u32::MAX {
            continue;
        }
        let id = clusters.len() as u32;
        label[seed] = id;
        queue.clear();
        queue.push(seed);
        let mut members = Vec::new();
        while let Some(i) = queue.pop() {
            members.push(i);
            let p = &cloud.points[i];
            for nb in tree.within_unsorted::<SquaredEuclidean>(&[p.x, p.y, p.z], r2) {
                let j = nb.item as usize;
                if label[j] == u32::MAX {
                    label[j] = id;
                    queue.push(j);
                }
            }
        }
        members.sort_unstable();
        clusters.push(members);
    }
    let mut kept: Vec<Vec<usize>> = clusters
        .into_iter()
        .filter(|c| c.len() >= min_size && c.len() <= max_size)
        .collect();
    kept.sort_by(|a, b| b.len().cmp(&a.len()).then(a[0].cmp(&b[0])));
    Ok(kept)
}
