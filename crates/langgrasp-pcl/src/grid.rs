//! Exact k-nearest (optionally radius-limited) neighbour search on a
//! uniform grid, for the dense surface clouds of depth cameras.
//!
//! The points are counting-sorted by cell (row-major `x` fastest) into
//! structure-of-arrays coordinates, with a dense table of cell starts, so
//! the cells `x − R ..= x + R` of one `(y, z)` row are one contiguous range
//! of sorted points. A query gathers the `(2R + 1)³` cells around its own
//! (`R = 1` first) and keeps the candidates within both the search radius
//! and the *complete radius* `R · h` (every point that close lies in the
//! gathered cells); if at least `k` are left, the `k` nearest of them are
//! exactly the `k` nearest of the cloud within the search radius, else the
//! ring grows. The cell edge `h` is chosen near the typical `k`-th
//! neighbour distance (or the search radius when that is smaller), so one
//! ring almost always suffices, and never below the size that keeps the
//! dense table within `4 n + 4096` cells.
//!
//! Cell coordinates are computed in `f64` and the complete radius is
//! shrunk by a relative `1e-6`, so rounding can never let a point that
//! close fall outside the gathered cells.

use nalgebra::Point3;

/// Most cells of the dense table: `4 n + 4096`.
fn max_cells(n: usize) -> f64 {
    4.0 * n as f64 + 4096.0
}

/// Relative safety margin of the complete radius.
const MARGIN: f64 = 1e-6;

/// A grid over a cloud's points (see the module docs).
pub(crate) struct Grid {
    h: f64,
    dims: [usize; 3],
    /// `starts[c] .. starts[c + 1]`: the sorted points of cell `c`.
    starts: Vec<u32>,
    xs: Vec<f32>,
    ys: Vec<f32>,
    zs: Vec<f32>,
    /// Original index of each sorted point.
    ids: Vec<u32>,
    /// Cell (`[x, y, z]`) of each sorted point.
    cells: Vec<[u32; 3]>,
}

/// Reusable buffers of one querying thread.
#[derive(Default)]
pub(crate) struct Scratch {
    /// `(squared distance, sorted position)` of the neighbours found.
    pub(crate) found: Vec<(f32, u32)>,
}

impl Grid {
    /// The smallest cell edge the dense table allows for `points` (finite,
    /// non-empty), and the bounds.
    fn min_edge(points: &[Point3<f32>]) -> ([f64; 3], [f64; 3], f64) {
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for p in points {
            for i in 0..3 {
                lo[i] = lo[i].min(f64::from(p[i]));
                hi[i] = hi[i].max(f64::from(p[i]));
            }
        }
        // Volume of the box, each side at least 1e-9 of the largest (so a
        // flat or degenerate cloud still gets a finite edge).
        let ext = [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]];
        let big = ext.iter().fold(1e-30f64, |a, &b| a.max(b));
        let vol: f64 = ext.iter().map(|&e| e.max(big * 1e-9)).product();
        (lo, hi, (vol / max_cells(points.len())).cbrt())
    }

    /// A grid over `points` (finite, non-empty, at most `u32::MAX`) with cell
    /// edge at least `h_want`; `None` when the dense table would need an
    /// edge above `max_ratio · h_want` (a cloud too spread out for a grid:
    /// use a tree).
    pub(crate) fn new(points: &[Point3<f32>], h_want: f64, max_ratio: f64) -> Option<Grid> {
        let n = points.len();
        if n == 0 || u32::try_from(n).is_err() || !(h_want.is_finite() && h_want > 0.0) {
            return None;
        }
        let (lo, hi, h_min) = Self::min_edge(points);
        let dims_for =
            |h: f64| [0, 1, 2].map(|i| (((hi[i] - lo[i]) / h).floor() as usize).saturating_add(1));
        let mut h = h_want.max(h_min);
        let mut dims = dims_for(h);
        // The `+ 1` cells of each axis (a flat cloud's single layer) can
        // push the table past the budget: coarsen until it fits.
        while dims.iter().map(|&d| d as f64).product::<f64>() > 2.0 * max_cells(n) {
            h *= 1.25;
            dims = dims_for(h);
        }
        if !(h.is_finite() && h <= max_ratio * h_want) {
            return None;
        }
        let total = dims[0] * dims[1] * dims[2];
        let inv = 1.0 / h;
        let cell_of = |p: &Point3<f32>| -> [u32; 3] {
            let c = |i: usize| {
                (((f64::from(p[i]) - lo[i]) * inv).floor().max(0.0) as usize).min(dims[i] - 1)
                    as u32
            };
            [c(0), c(1), c(2)]
        };
        let flat =
            |c: [u32; 3]| (c[2] as usize * dims[1] + c[1] as usize) * dims[0] + c[0] as usize;
        // Counting sort by cell.
        let pc: Vec<[u32; 3]> = points.iter().map(cell_of).collect();
        let mut starts = vec![0u32; total + 1];
        for &c in &pc {
            starts[flat(c) + 1] += 1;
        }
        for i in 0..total {
            starts[i + 1] += starts[i];
        }
        let mut next = starts.clone();
        let (mut xs, mut ys, mut zs) = (vec![0f32; n], vec![0f32; n], vec![0f32; n]);
        let mut ids = vec![0u32; n];
        let mut cells = vec![[0u32; 3]; n];
        for (i, (p, &c)) in points.iter().zip(&pc).enumerate() {
            let slot = &mut next[flat(c)];
            let s = *slot as usize;
            *slot += 1;
            xs[s] = p.x;
            ys[s] = p.y;
            zs[s] = p.z;
            ids[s] = i as u32;
            cells[s] = c;
        }
        Some(Grid {
            h,
            dims,
            starts,
            xs,
            ys,
            zs,
            ids,
            cells,
        })
    }

    /// Number of points.
    pub(crate) fn len(&self) -> usize {
        self.ids.len()
    }

    /// Original index of sorted point `s`.
    #[inline]
    pub(crate) fn id(&self, s: u32) -> u32 {
        self.ids[s as usize]
    }

    /// Position of sorted point `s`.
    #[inline]
    pub(crate) fn point(&self, s: u32) -> [f32; 3] {
        let s = s as usize;
        [self.xs[s], self.ys[s], self.zs[s]]
    }

    /// The at most `k` nearest points to sorted point `s` (itself
    /// included) with squared distance `≤ r2` (`∞` for plain kNN), into
    /// `scratch.found` as `(squared distance, sorted position)`, unordered.
    pub(crate) fn knn_of(&self, s: u32, k: usize, r2: f32, scratch: &mut Scratch) {
        let q = self.point(s);
        let c = self.cells[s as usize];
        self.knn_at(q, c, k, r2, scratch);
    }

    /// As [`Grid::knn_of`] for any query point `q` in cell `c`.
    fn knn_at(&self, q: [f32; 3], c: [u32; 3], k: usize, r2: f32, scratch: &mut Scratch) {
        let out = &mut scratch.found;
        out.clear();
        let k = k.min(self.len());
        if k == 0 {
            return;
        }
        let mut ring = 1usize;
        loop {
            // Past the point where the block holds more cells than the cloud
            // holds points, a plain scan of every point is cheaper (an
            // isolated point far from the rest).
            let cells: f64 = (0..3)
                .map(|i| (2 * ring + 1).min(self.dims[i]) as f64)
                .product();
            if cells > self.len().max(64) as f64 {
                self.scan_all(q, r2, out);
                keep_nearest(out, k);
                return;
            }
            // Everything within `complete` of `q` is in the gathered cells;
            // once the block covers the whole grid, everything is.
            let covers_all =
                (0..3).all(|i| c[i] as usize <= ring && c[i] as usize + ring >= self.dims[i] - 1);
            let complete = if covers_all {
                f32::INFINITY
            } else {
                let c = ring as f64 * self.h * (1.0 - MARGIN);
                // Round the f32 square down: never claim more than is true.
                let c2 = (c * c) as f32;
                if f64::from(c2) > c * c {
                    f32::from_bits(c2.to_bits() - 1)
                } else {
                    c2
                }
            };
            let lim = r2.min(complete);
            out.clear();
            self.gather(q, c, ring, lim, out);
            if out.len() >= k || lim == r2 || covers_all {
                keep_nearest(out, k);
                return;
            }
            ring += 1;
        }
    }

    /// Pushes every point whose squared distance to `q` is `≤ lim`.
    fn scan_all(&self, q: [f32; 3], lim: f32, out: &mut Vec<(f32, u32)>) {
        out.clear();
        for (i, ((&x, &y), &z)) in self.xs.iter().zip(&self.ys).zip(&self.zs).enumerate() {
            let (dx, dy, dz) = (x - q[0], y - q[1], z - q[2]);
            let d = dx * dx + dy * dy + dz * dz;
            if d <= lim {
                out.push((d, i as u32));
            }
        }
    }

    /// Pushes every point of the cells within `ring` of `c` whose squared
    /// distance to `q` is `≤ lim`.
    fn gather(&self, q: [f32; 3], c: [u32; 3], ring: usize, lim: f32, out: &mut Vec<(f32, u32)>) {
        let [nx, ny, nz] = self.dims;
        let span = |ci: u32, n: usize| {
            let ci = ci as usize;
            (ci.saturating_sub(ring), (ci + ring).min(n - 1))
        };
        let (x0, x1) = span(c[0], nx);
        let (y0, y1) = span(c[1], ny);
        let (z0, z1) = span(c[2], nz);
        for z in z0..=z1 {
            for y in y0..=y1 {
                let row = (z * ny + y) * nx;
                let (a, b) = (
                    self.starts[row + x0] as usize,
                    self.starts[row + x1 + 1] as usize,
                );
                let (xs, ys, zs) = (&self.xs[a..b], &self.ys[a..b], &self.zs[a..b]);
                // Branch-free filter: every candidate is written at the
                // cursor, which advances only past the accepted ones.
                let mut n = out.len();
                out.resize(n + (b - a), (0.0, 0));
                let dst = &mut out[n..];
                let mut m = 0usize;
                for (i, ((&x, &y), &z)) in xs.iter().zip(ys).zip(zs).enumerate() {
                    let (dx, dy, dz) = (x - q[0], y - q[1], z - q[2]);
                    let d = dx * dx + dy * dy + dz * dz;
                    if let Some(slot) = dst.get_mut(m) {
                        *slot = (d, (a + i) as u32);
                    }
                    m += usize::from(d <= lim);
                }
                n += m;
                out.truncate(n);
            }
        }
    }

    /// The typical distance to the `k`-th nearest neighbour and its spread:
    /// the median and the 90th percentile over up to 64 evenly spread points
    /// (exact searches), or `None` for a cloud where the median is zero or
    /// undefined.
    pub(crate) fn kth_distances(&self, k: usize) -> Option<(f64, f64)> {
        let n = self.len();
        let step = (n / 64).max(1);
        let mut scratch = Scratch::default();
        let mut kth: Vec<f32> = (0..n)
            .step_by(step)
            .filter_map(|s| {
                self.knn_of(s as u32, k, f32::INFINITY, &mut scratch);
                scratch
                    .found
                    .iter()
                    .map(|f| f.0)
                    .max_by(f32::total_cmp)
                    .map(f32::sqrt)
            })
            .collect();
        kth.sort_by(f32::total_cmp);
        let med = f64::from(*kth.get(kth.len() / 2)?);
        let p90 = f64::from(*kth.get(kth.len() * 9 / 10)?);
        (med.is_finite() && med > 0.0).then_some((med, p90))
    }

    /// The cell edge (metres).
    #[cfg(test)]
    pub(crate) fn edge(&self) -> f64 {
        self.h
    }
}

/// Cuts `v` down to its `k` smallest distances (any order). A few too
/// many (the usual case: the complete radius is just past the `k`-th
/// neighbour) are dropped one largest at a time (a max-scan each, no
/// branches to mispredict); more go through `select_nth_unstable`.
#[inline]
fn keep_nearest(v: &mut Vec<(f32, u32)>, k: usize) {
    let extra = v.len().saturating_sub(k);
    if extra == 0 || k == 0 {
        v.truncate(k);
        return;
    }
    if extra <= 8 {
        for _ in 0..extra {
            let (mut at, mut best) = (0usize, f32::NEG_INFINITY);
            for (i, e) in v.iter().enumerate() {
                let bigger = e.0 > best;
                best = if bigger { e.0 } else { best };
                at = if bigger { i } else { at };
            }
            v.swap_remove(at);
        }
    } else {
        v.select_nth_unstable_by(k - 1, |a, b| a.0.total_cmp(&b.0));
        v.truncate(k);
    }
}

/// A grid tuned for `k`-nearest queries limited to squared radius `r2`
/// (`∞`: plain kNN) over `points`: a first grid at the densest edge the
/// table allows finds the typical `k`-th neighbour distance `d_k`, the
/// final edge is `min(1.1 · d_k, r · (1 + 1e-4))`. `None` when the cloud
/// is too spread out for a dense grid, or (for an edge set by `d_k`) its
/// neighbour distances vary too much for one edge to suit every query: the
/// caller falls back to a tree.
pub(crate) fn grid_for_knn(points: &[Point3<f32>], k: usize, r2: f32) -> Option<Grid> {
    let n = points.len();
    if n == 0 {
        return None;
    }
    let (_, _, h_min) = Grid::min_edge(points);
    let r = f64::from(r2).sqrt();
    let probe = Grid::new(points, h_min.max(f64::MIN_POSITIVE), 1.0e9)?;
    let dk = probe.kth_distances(k.min(n));
    let mut h = match dk {
        Some((d, _)) => 1.1 * d,
        None => h_min,
    };
    if r.is_finite() && r * (1.0 + 1e-4) < h {
        // One ring always covers the search radius: density does not matter.
        h = r * (1.0 + 1e-4);
    } else if let Some((d, p90)) = dk
        && p90 > 4.0 * d
    {
        // Neighbour distances spread widely (dense clusters among sparse
        // points): the sparse queries would grow many rings; a tree adapts.
        return None;
    }
    // A grid much coarser than wanted means a cloud spread over a huge box
    // (far outliers): each query would scan a crowd; leave it to the tree.
    Grid::new(points, h.max(f64::MIN_POSITIVE), 8.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute(points: &[Point3<f32>], q: usize, k: usize, r2: f32) -> Vec<f32> {
        let mut d: Vec<f32> = points
            .iter()
            .map(|p| (p - points[q]).norm_squared())
            .filter(|&d| d <= r2)
            .collect();
        d.sort_by(f32::total_cmp);
        d.truncate(k);
        d
    }

    /// Grid searches return exactly the brute-force k nearest within the
    /// radius (compared by distance, so ties cannot make it flaky), on a
    /// clustered cloud, a plane, a line, duplicates and a far outlier.
    #[test]
    fn knn_matches_brute_force() {
        let mut s = 0x1234_5678u64;
        let mut next = move || {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 40) as f32 / (1u64 << 24) as f32
        };
        let mut clouds: Vec<Vec<Point3<f32>>> = Vec::new();
        clouds.push(
            (0..700)
                .map(|i| {
                    let sp = if i % 3 == 0 { 1.0 } else { 0.01 };
                    Point3::new(next() * sp, next() * sp, next() * sp)
                })
                .collect(),
        );
        clouds.push(
            (0..900)
                .map(|_| Point3::new(next(), next(), 0.5 + 0.001 * next()))
                .collect(),
        );
        clouds.push(
            (0..300)
                .map(|i| Point3::new(i as f32 * 0.01, 0.0, 0.0))
                .collect(),
        );
        clouds.push(vec![Point3::new(0.1, 0.2, 0.3); 40]);
        let mut far: Vec<Point3<f32>> = (0..500)
            .map(|_| Point3::new(next() * 0.1, next() * 0.1, next() * 0.1))
            .collect();
        far.push(Point3::new(50.0, -20.0, 30.0));
        clouds.push(far);
        let mut built = [0usize; 5];
        for (ci, pts) in clouds.iter().enumerate() {
            for k in [1usize, 5, 20, 30, 1000] {
                for r2 in [f32::INFINITY, 1e-4, 0.0004, 0.01] {
                    let Some(g) = grid_for_knn(pts, k, r2) else {
                        continue;
                    };
                    built[ci] += 1;
                    let mut sc = Scratch::default();
                    for s in (0..g.len()).step_by(7) {
                        g.knn_of(s as u32, k, r2, &mut sc);
                        let q = g.id(s as u32) as usize;
                        let mut got: Vec<f32> = sc
                            .found
                            .iter()
                            .map(|&(d, t)| {
                                let p = g.point(t);
                                let e = (Point3::new(p[0], p[1], p[2]) - pts[q]).norm_squared();
                                assert!((d - e).abs() <= 1e-6 * e.max(1e-12));
                                d
                            })
                            .collect();
                        got.sort_by(f32::total_cmp);
                        let want = brute(pts, q, k, r2);
                        assert_eq!(got.len(), want.len(), "k {k} r2 {r2} edge {}", g.edge());
                        for (a, b) in got.iter().zip(&want) {
                            assert!((a - b).abs() <= 1e-6 * b.max(1e-12), "{a} vs {b}");
                        }
                    }
                }
            }
        }
        // The plane and the duplicates always get grids; the clustered cloud
        // and the far outlier only for searches reaching far enough (else
        // they are left to the tree).
        assert!(built[1] == 20 && built[3] == 20, "{built:?}");
        assert!(built.iter().sum::<usize>() >= 60, "{built:?}");
    }
}
