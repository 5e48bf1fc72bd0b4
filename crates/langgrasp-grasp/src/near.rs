//! Fixed-radius neighbourhoods of the detector's samples.
//!
//! Every sample asks for the obstacles within one radius `r` (the reach of
//! a hand at the sample). A uniform grid of cells `r / CELLS_PER_RADIUS`
//! wide answers that by scanning the cells that meet the query's bounding
//! cube, row by row (the points of one row of cells are contiguous), and
//! testing `‖q − c‖² ≤ r²` — no tree descent, and the result goes straight
//! into the caller's list. Points spread over a box too large for such
//! cells in a dense table of at most `8n + 4096` (a stray depth reading
//! metres behind the scene) would make the cells coarse and every query
//! scan a crowd: those go to a kd-tree instead, which adapts.

use crate::collision::{Tree, build_tree};
use kiddo::SquaredEuclidean;
use nalgebra::{Point3, Vector3};

/// Coarsest cell, in multiples of the wanted one, before the points go to
/// a kd-tree instead.
const MAX_COARSENING: f32 = 4.0;

/// Cells across the query radius: the scanned cube is about
/// `2r·(1 + 1/CELLS_PER_RADIUS)` wide.
const CELLS_PER_RADIUS: f32 = 3.0;

/// The points that can be found: a dense grid, or a kd-tree over a spread.
pub(crate) enum NearGrid {
    Dense(Dense),
    Tree {
        tree: Tree,
        points: Vec<Point3<f32>>,
        ids: Vec<u32>,
    },
}

/// The dense grid.
#[derive(Debug, Clone)]
pub(crate) struct Dense {
    lo: [f32; 3],
    inv_cell: f32,
    dims: [usize; 3],
    /// Per cell (x fastest), the first slot of its points; one more at the end.
    start: Vec<u32>,
    xs: Vec<f32>,
    ys: Vec<f32>,
    zs: Vec<f32>,
    ids: Vec<u32>,
}

impl NearGrid {
    /// The grid over the `points` for which `keep(index)` holds and that
    /// lie within `bounds` (inclusive), for queries of radius `radius_m`.
    /// Non-finite points are left out. At most `u32::MAX` points (checked
    /// by the caller).
    pub(crate) fn new(
        points: &[Point3<f32>],
        keep: impl Fn(usize) -> bool,
        bounds: (Vector3<f32>, Vector3<f32>),
        radius_m: f32,
    ) -> NearGrid {
        let inside = |p: &Point3<f32>| {
            (0..3).all(|k| {
                p.coords[k].is_finite() && p.coords[k] >= bounds.0[k] && p.coords[k] <= bounds.1[k]
            })
        };
        let kept: Vec<u32> = (0..points.len())
            .filter(|&i| keep(i) && inside(&points[i]))
            .map(|i| i as u32)
            .collect();
        let mut lo = [f32::INFINITY; 3];
        let mut hi = [f32::NEG_INFINITY; 3];
        for &i in &kept {
            let p = &points[i as usize];
            for k in 0..3 {
                lo[k] = lo[k].min(p.coords[k]);
                hi[k] = hi[k].max(p.coords[k]);
            }
        }
        if kept.is_empty() {
            return NearGrid::Dense(Dense {
                lo: [0.0; 3],
                inv_cell: 1.0,
                dims: [1, 1, 1],
                start: vec![0, 0],
                xs: Vec::new(),
                ys: Vec::new(),
                zs: Vec::new(),
                ids: Vec::new(),
            });
        }
        // cells r/3 wide, coarser when that would be many more cells than
        // points
        let want = (radius_m / CELLS_PER_RADIUS).max(1e-4);
        let mut cell = want;
        let dims_for = |c: f32| [0, 1, 2].map(|k| ((hi[k] - lo[k]) / c) as usize + 1);
        let mut dims = dims_for(cell);
        let most = 8 * kept.len() + 4096;
        while dims.iter().map(|&d| d as f64).product::<f64>() > most as f64 {
            cell *= 1.5;
            dims = dims_for(cell);
        }
        if cell > MAX_COARSENING * want {
            let points: Vec<Point3<f32>> = kept.iter().map(|&i| points[i as usize]).collect();
            return NearGrid::Tree {
                tree: build_tree(&points),
                points,
                ids: kept,
            };
        }
        let inv_cell = 1.0 / cell;
        let flat = |p: &Point3<f32>| {
            let c = |k: usize| (((p.coords[k] - lo[k]) * inv_cell) as usize).min(dims[k] - 1);
            (c(2) * dims[1] + c(1)) * dims[0] + c(0)
        };
        let keys: Vec<usize> = kept.iter().map(|&i| flat(&points[i as usize])).collect();
        let mut start = vec![0u32; dims[0] * dims[1] * dims[2] + 1];
        for &k in &keys {
            start[k + 1] += 1;
        }
        for k in 1..start.len() {
            start[k] += start[k - 1];
        }
        let mut next = start.clone();
        let n = kept.len();
        let (mut xs, mut ys, mut zs, mut ids) =
            (vec![0f32; n], vec![0f32; n], vec![0f32; n], vec![0u32; n]);
        for (&i, &k) in kept.iter().zip(&keys) {
            let s = next[k] as usize;
            next[k] += 1;
            let p = &points[i as usize];
            (xs[s], ys[s], zs[s], ids[s]) = (p.x, p.y, p.z, i);
        }
        NearGrid::Dense(Dense {
            lo,
            inv_cell,
            dims,
            start,
            xs,
            ys,
            zs,
            ids,
        })
    }

    /// Appends to `out` every point within `sqrt(r2)` of `c` (inclusive)
    /// as (its offset from `c`, its index), in grid (or tree) order.
    pub(crate) fn within(&self, c: &Point3<f32>, r2: f32, out: &mut Vec<(Vector3<f32>, u32)>) {
        match self {
            NearGrid::Dense(d) => d.within(c, r2, out),
            NearGrid::Tree { tree, points, ids } => {
                if r2.is_nan() || r2 < 0.0 {
                    return;
                }
                for q in tree.within_unsorted::<SquaredEuclidean>(&[c.x, c.y, c.z], r2) {
                    let k = q.item as usize;
                    out.push((points[k] - c, ids[k]));
                }
            }
        }
    }
}

impl Dense {
    fn within(&self, c: &Point3<f32>, r2: f32, out: &mut Vec<(Vector3<f32>, u32)>) {
        if self.ids.is_empty() || r2.is_nan() || r2 < 0.0 {
            return;
        }
        let r = r2.sqrt();
        let mut span = [(0usize, 0usize); 3];
        for (k, s) in span.iter_mut().enumerate() {
            let a = (c.coords[k] - r - self.lo[k]) * self.inv_cell;
            let b = (c.coords[k] + r - self.lo[k]) * self.inv_cell;
            let top = self.dims[k] as f32;
            if a.is_nan() || b.is_nan() || b < 0.0 || a >= top {
                return;
            }
            *s = (
                a.max(0.0) as usize,
                (b.min(top - 1.0) as usize).min(self.dims[k] - 1),
            );
        }
        let [nx, ny, _] = self.dims;
        for z in span[2].0..=span[2].1 {
            for y in span[1].0..=span[1].1 {
                let row = (z * ny + y) * nx;
                let (a, b) = (
                    self.start[row + span[0].0] as usize,
                    self.start[row + span[0].1 + 1] as usize,
                );
                let pts = self.xs[a..b]
                    .iter()
                    .zip(&self.ys[a..b])
                    .zip(&self.zs[a..b])
                    .zip(&self.ids[a..b]);
                for (((&x, &y), &z), &id) in pts {
                    let d = Vector3::new(x - c.x, y - c.y, z - c.z);
                    if d.norm_squared() <= r2 {
                        out.push((d, id));
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_exactly_the_points_within_the_radius() {
        let mut next = crate::test_uniform(3);
        let pts: Vec<Point3<f32>> = (0..3000)
            .map(|_| Point3::new(next() * 0.4, next() * 0.3, next() * 0.05))
            .collect();
        let keep = |i: usize| !i.is_multiple_of(7);
        let bounds = (Vector3::new(0.02, 0.0, 0.0), Vector3::new(0.35, 0.3, 0.05));
        let r = 0.06f32;
        let grid = NearGrid::new(&pts, keep, bounds, r);
        assert!(matches!(grid, NearGrid::Dense(_)));
        for q in 0..200 {
            // queries inside, at the edge of and outside the bounds
            let c = Point3::new(next() * 0.6 - 0.1, next() * 0.5 - 0.1, next() * 0.1);
            let mut got = Vec::new();
            grid.within(&c, r * r, &mut got);
            let mut got: Vec<u32> = got.iter().map(|&(_, i)| i).collect();
            got.sort_unstable();
            let want: Vec<u32> = (0..pts.len())
                .filter(|&i| {
                    let p = pts[i];
                    keep(i)
                        && (0..3).all(|a| p.coords[a] >= bounds.0[a] && p.coords[a] <= bounds.1[a])
                        && (p - c).norm_squared() <= r * r
                })
                .map(|i| i as u32)
                .collect();
            assert_eq!(got, want, "query {q} at {c:?}");
        }
        // offsets are from the query centre
        let mut out = Vec::new();
        let c = Point3::new(0.2, 0.15, 0.02);
        grid.within(&c, r * r, &mut out);
        assert!(!out.is_empty());
        for (d, i) in out {
            assert!((pts[i as usize] - c - d).norm() < 1e-6);
        }
    }

    #[test]
    fn a_spread_cloud_goes_to_the_tree_and_finds_the_same() {
        // a cluster and two stray readings metres away: a dense table of
        // cells r/3 wide would be far too big
        let mut pts: Vec<Point3<f32>> = (0..400)
            .map(|i| Point3::new((i % 20) as f32 * 0.004, (i / 20) as f32 * 0.004, 0.0))
            .collect();
        pts.push(Point3::new(5.0, -3.0, 8.0));
        pts.push(Point3::new(-4.0, 6.0, -2.0));
        let all = (Vector3::repeat(f32::MIN), Vector3::repeat(f32::MAX));
        let r = 0.01f32;
        let grid = NearGrid::new(&pts, |_| true, all, r);
        assert!(matches!(grid, NearGrid::Tree { .. }));
        for c in [Point3::new(0.03, 0.03, 0.0), Point3::new(5.0, -3.0, 8.005)] {
            let mut got = Vec::new();
            grid.within(&c, r * r, &mut got);
            for &(d, i) in &got {
                assert!((pts[i as usize] - c - d).norm() < 1e-6);
            }
            let mut got: Vec<u32> = got.iter().map(|&(_, i)| i).collect();
            got.sort_unstable();
            let want: Vec<u32> = (0..pts.len() as u32)
                .filter(|&i| (pts[i as usize] - c).norm_squared() <= r * r)
                .collect();
            assert_eq!(got, want);
        }
    }

    #[test]
    fn an_empty_grid_finds_nothing() {
        let grid = NearGrid::new(
            &[Point3::new(0.0, 0.0, 0.0)],
            |_| false,
            (Vector3::repeat(-1.0), Vector3::repeat(1.0)),
            0.05,
        );
        let mut out = Vec::new();
        grid.within(&Point3::origin(), 1.0, &mut out);
        assert!(out.is_empty());
    }
}
