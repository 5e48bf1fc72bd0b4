//! Where to release a held item: a free spot on the destination.
//!
//! A place step names a destination (the table, the cabinet, or a container
//! such as a basket or a plate). Releasing at its centre fails as soon as
//! something is already there — the banana put on the plate a step before,
//! a basket's handle arching over its middle. The planner here looks before
//! it lets go:
//!
//! 1. **Height map.** Every depth pixel of a fresh frame is deprojected,
//!    moved to the world frame and binned into a grid of `cell_m` cells over
//!    the destination area, keeping the highest point per cell between the
//!    destination's floor and `floor + reach_m` (so a shelf above is not
//!    taken for an obstacle). The map is then dilated by one cell: a margin
//!    of `cell_m` around everything seen.
//! 2. **Footprint.** The item's points seen when it was grasped, mirrored
//!    through their horizontal bounding-box centre (the camera saw one side;
//!    for the convex shapes of the catalogue the mirror image stands for the
//!    hidden side), moved with the gripper.
//! 3. **Search.** For release centres `c` on a `cell_m` grid over the area's
//!    interior and gripper yaws `ψ` about the vertical, the item's floor is
//!    `f(c, ψ) = max(floor, max over footprint cells of the height map)`;
//!    the gripper is lowered so that the item's bottom is `clearance_m`
//!    above it, and the fingertips must also clear the map under them. The
//!    candidate with the least cost
//!
//!    `J(c, ψ) = f(c, ψ) − floor + w_d · |c − centre| + w_ψ · |ψ|`
//!
//!    wins: the lowest free resting height (on the floor of a container, not
//!    on a previous item or a handle), then the spot nearest the centre, then
//!    the least wrist turn.
//!
//! The item keeps its grasp orientation apart from the yaw, so every
//! vertical offset measured at grasp time (bottom below the gripper) holds
//! at the release.

use crate::camera::RgbdFrame;
use nalgebra::{Isometry3, Point2, Point3, Translation3, UnitQuaternion, Vector2, Vector3};

/// Weight of the distance from the area's centre in the cost (per metre).
const W_DIST: f32 = 0.3;
/// Weight of the wrist turn in the cost (per radian).
const W_YAW: f32 = 0.002;
/// Yaws tried for an ordinary release, radians.
const YAWS: [f32; 7] = [
    0.0,
    std::f32::consts::FRAC_PI_2,
    -std::f32::consts::FRAC_PI_2,
    std::f32::consts::FRAC_PI_4,
    -std::f32::consts::FRAC_PI_4,
    3.0 * std::f32::consts::FRAC_PI_4,
    -3.0 * std::f32::consts::FRAC_PI_4,
];
/// Yaws tried to turn an item round where it stands (half a turn, three
/// eighths or a quarter either way), so that the camera sees its other
/// side, radians.
pub(crate) const TURN_YAWS: [f32; 5] = [
    std::f32::consts::PI,
    3.0 * std::f32::consts::FRAC_PI_4,
    -3.0 * std::f32::consts::FRAC_PI_4,
    std::f32::consts::FRAC_PI_2,
    -std::f32::consts::FRAC_PI_2,
];
/// How much higher an item may rest to keep clear of the keep-clear points
/// (metres); past it the release that ignores them wins.
const KEEP_CLEAR_MAX_RISE_M: f32 = 0.02;

/// A candidate release on the grid: its cost, the item centre's position,
/// the turn about the vertical and the height the item's bottom rests on.
#[derive(Debug, Clone, Copy)]
struct GridRelease {
    cost: f32,
    centre: Point2<f32>,
    yaw: f32,
    rest_z: f32,
}

/// Most footprint points taken from the seen points (a long item seen
/// shorter than it is gains six per [`REACH_STEP_M`] of the shortfall, see
/// [`ItemShape::reaching_where`]).
const MAX_FOOTPRINT: usize = 400;
/// Spacing of the footprint points added where an item is longer than seen.
const REACH_STEP_M: f32 = 0.005;

/// What the pipeline remembers of a held item's shape (world frame, at the
/// moment it was grasped).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ItemShape {
    /// Footprint points: seen points and their mirror images (world xy at
    /// grasp time; z unused).
    pub footprint: Vec<Point2<f32>>,
    /// Horizontal centre of the footprint.
    pub centre: Point2<f32>,
    /// Height of the surface the item stood on.
    pub bottom_z: f32,
    /// Highest seen point of the item.
    pub top_z: f32,
}

impl ItemShape {
    /// The footprint points at the item's bottom height after the rigid
    /// `motion` (world frame): where the item is once the gripper that
    /// holds it has moved by `motion`.
    pub fn moved_footprint<'a>(
        &'a self,
        motion: &'a Isometry3<f32>,
    ) -> impl Iterator<Item = Point3<f32>> + 'a {
        self.footprint
            .iter()
            .map(move |p| motion * Point3::new(p.x, p.y, self.bottom_z))
    }

    /// The shape of an item from its seen world points and the height of
    /// the surface it stands on (`None`: its lowest seen point).
    pub fn from_points(points: &[Point3<f32>], support_z: Option<f32>) -> Option<Self> {
        if points.is_empty() {
            return None;
        }
        let (lo, hi) = xy_bounds(points.iter().map(|p| p.xy()));
        let (mut min_z, mut top_z) = (f32::INFINITY, f32::NEG_INFINITY);
        for p in points {
            min_z = min_z.min(p.z);
            top_z = top_z.max(p.z);
        }
        let centre = Point2::from((lo + hi) * 0.5);
        let step = points.len().div_ceil(MAX_FOOTPRINT / 2).max(1);
        let mut footprint = Vec::with_capacity(MAX_FOOTPRINT + 2);
        for p in points.iter().step_by(step) {
            let q = p.xy();
            footprint.push(q);
            footprint.push(centre + (centre - q));
        }
        let bottom_z = support_z.map_or(min_z, |s| s.min(min_z));
        Some(ItemShape {
            footprint,
            centre,
            bottom_z,
            top_z,
        })
    }

    /// The footprint of a long item that is at least `length_m` long but was
    /// seen shorter (one end behind something, or a thin part the segmenter
    /// missed), lengthened by the shortfall along its principal axis at the
    /// ends past which `hidden(end, outward)` says the camera could not see
    /// (given the end of the middle line and the unit direction along `±a`
    /// away from the item): an end behind a neighbour goes on there, not
    /// where the camera saw the item stop. When neither end is hidden (a
    /// thin part missed rather than an end out of view) the camera cannot
    /// tell which end goes on, so both are lengthened and the release must
    /// be free either way. Items seen at least as long, and items less than
    /// three times as long as they are wide in the footprint, are kept as
    /// they are.
    ///
    /// With the footprint's principal axis `a` (the larger eigenvector of
    /// its 2 × 2 covariance) and the seen extent `[s₋, s₊]` along it, the
    /// shortfall is `d = length_m − (s₊ − s₋)` and the points added are those
    /// of the segments `s₊ … s₊ + d` and / or `s₋ − d … s₋` at the
    /// footprint's two side lines and its middle line, every
    /// [`REACH_STEP_M`].
    pub fn reaching_where(
        mut self,
        length_m: f32,
        hidden: impl Fn(Point2<f32>, Vector2<f32>) -> bool,
    ) -> Self {
        let n = self.footprint.len();
        if n < 3 || !(length_m.is_finite() && length_m > 0.0) {
            return self;
        }
        let c = self.centre;
        let (mut sxx, mut sxy, mut syy) = (0.0f32, 0.0f32, 0.0f32);
        for p in &self.footprint {
            let d = p - c;
            sxx += d.x * d.x;
            sxy += d.x * d.y;
            syy += d.y * d.y;
        }
        // larger eigenvector of [[sxx, sxy], [sxy, syy]]
        let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
        let a = Vector2::new(angle.cos(), angle.sin());
        let b = Vector2::new(-a.y, a.x);
        let (mut s_lo, mut s_hi, mut t_lo, mut t_hi) = (
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::INFINITY,
            f32::NEG_INFINITY,
        );
        for p in &self.footprint {
            let d = p - c;
            let (s, t) = (d.dot(&a), d.dot(&b));
            s_lo = s_lo.min(s);
            s_hi = s_hi.max(s);
            t_lo = t_lo.min(t);
            t_hi = t_hi.max(t);
        }
        let (seen, wide) = (s_hi - s_lo, (t_hi - t_lo).max(1e-3));
        let short = length_m - seen;
        if !(short > REACH_STEP_M && seen >= 3.0 * wide) {
            return self;
        }
        let t_mid = 0.5 * (t_lo + t_hi);
        let (hi_hidden, lo_hidden) = (
            hidden(c + a * s_hi + b * t_mid, a),
            hidden(c + a * s_lo + b * t_mid, -a),
        );
        let (hi_end, lo_end) = if hi_hidden || lo_hidden {
            (hi_hidden, lo_hidden)
        } else {
            (true, true)
        };
        let steps = (short / REACH_STEP_M).ceil() as usize;
        for k in 1..=steps {
            let ds = (k as f32 * REACH_STEP_M).min(short);
            for t in [t_lo, t_mid, t_hi] {
                if hi_end {
                    self.footprint.push(c + a * (s_hi + ds) + b * t);
                }
                if lo_end {
                    self.footprint.push(c + a * (s_lo - ds) + b * t);
                }
            }
        }
        self
    }

    /// The convex hull of the footprint, counter-clockwise.
    pub fn outline(&self) -> Vec<Point2<f32>> {
        convex_hull(&self.footprint)
    }

    /// This shape, taken to go on behind what was seen, away from the
    /// camera along the horizontal unit direction `away`, up to `length_m`
    /// in all (a part hidden behind the item's own body, such as a mug's
    /// handle turned to the wall; the back half of a round item, which the
    /// camera never sees): with the seen extent `[s₋, s₊]` along
    /// `away` and the shortfall `d = length_m − (s₊ − s₋)`, the footprint
    /// is joined by its copies shifted by `k·`[`REACH_STEP_M`]`·away` up to
    /// `d`. Unchanged when nothing is short or `away` is not a unit vector.
    pub fn hidden_behind(mut self, away: Vector2<f32>, length_m: f32) -> Self {
        if self.footprint.is_empty() || !(length_m.is_finite() && (away.norm() - 1.0).abs() < 1e-3)
        {
            return self;
        }
        let (lo, hi) = self
            .footprint
            .iter()
            .map(|p| (p - self.centre).dot(&away))
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), s| {
                (l.min(s), h.max(s))
            });
        let short = length_m - (hi - lo);
        if short.is_nan() || short <= REACH_STEP_M {
            return self;
        }
        let seen = self.footprint.len();
        let steps = (short / REACH_STEP_M).ceil() as usize;
        for k in 1..=steps {
            let shift = away * (k as f32 * REACH_STEP_M).min(short);
            for i in 0..seen {
                let p = self.footprint[i] + shift;
                self.footprint.push(p);
            }
        }
        self
    }
}

/// The destination: a rectangle of the world's xy plane searched for the
/// item's centre, optionally narrowed to a convex outline, and the height of
/// its floor.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct PlaceArea {
    /// Centre of the area.
    pub centre: Point2<f32>,
    /// Lower corner of the rectangle searched for the item's centre.
    pub lo: Point2<f32>,
    /// Upper corner of that rectangle.
    pub hi: Point2<f32>,
    /// Counter-clockwise convex outline the item's centre must stay inside
    /// by `inset_m` (a container's seen outline); empty: the rectangle only.
    pub outline: Vec<Point2<f32>>,
    /// Least distance of the item's centre from the outline's edges.
    pub inset_m: f32,
    /// Height of the floor (the table top, a shelf, a container's bottom).
    pub floor_z: f32,
    /// Points (world x, y) of a part to leave free for a later grasp (a
    /// basket's handle): no footprint point of the item comes within
    /// `keep_clear_m` of them, unless nowhere else is left.
    pub keep_clear: Vec<Point2<f32>>,
    /// Least distance kept from `keep_clear`, metres.
    pub keep_clear_m: f32,
    /// Highest the item may come to rest above `floor_z` (a table or a
    /// shelf: on it, not on what stands there or a board beside it);
    /// `None`: any height (a container, where items may lie on others).
    pub max_rise_m: Option<f32>,
    /// Turns of the gripper about the vertical tried, radians, each costing
    /// `W_YAW` per radian (all of [`YAWS`] unless set).
    pub yaws: &'static [f32],
}

impl PlaceArea {
    /// A square of half-side `half_m` around `spot`, on the floor at `spot.z`.
    pub fn around(spot: &Point3<f32>, half_m: f32) -> Self {
        PlaceArea {
            centre: spot.xy(),
            lo: spot.xy() - Vector2::repeat(half_m),
            hi: spot.xy() + Vector2::repeat(half_m),
            outline: Vec::new(),
            inset_m: 0.0,
            floor_z: spot.z,
            keep_clear: Vec::new(),
            keep_clear_m: 0.0,
            max_rise_m: None,
            yaws: &YAWS,
        }
    }

    /// This area, searched only with the gripper turned by one of `yaws`.
    pub fn turned_by(mut self, yaws: &'static [f32]) -> Self {
        self.yaws = yaws;
        self
    }

    /// This area as a surface (a table, a shelf): the item rests at most
    /// `max_rise_m` above its floor.
    pub fn on_surface(mut self, max_rise_m: f32) -> Self {
        self.max_rise_m = Some(max_rise_m);
        self
    }

    /// The inside of a container seen as `points` (world frame): the convex
    /// hull of their horizontal positions, which the item's centre must
    /// stay inside by `inset_m` (at most a sixth of the hull's smaller
    /// bounding-box side), on the floor at the lowest point.
    pub fn container(points: &[Point3<f32>], inset_m: f32) -> Option<Self> {
        if points.is_empty() {
            return None;
        }
        let xy: Vec<Point2<f32>> = points.iter().map(|p| p.xy()).collect();
        let outline = convex_hull(&xy);
        let (lo, hi) = xy_bounds(outline.iter().copied());
        let floor_z = points.iter().map(|p| p.z).fold(f32::INFINITY, f32::min);
        let size = hi - lo;
        let centre = if outline.len() >= 3 {
            polygon_centroid(&outline)
        } else {
            Point2::from((lo + hi) * 0.5)
        };
        Some(PlaceArea {
            centre,
            lo: Point2::from(lo),
            hi: Point2::from(hi),
            inset_m: inset_m.min(size.x.min(size.y) / 6.0).max(0.0),
            outline: if outline.len() >= 3 {
                outline
            } else {
                Vec::new()
            },
            floor_z,
            keep_clear: Vec::new(),
            keep_clear_m: 0.0,
            max_rise_m: None,
            yaws: &YAWS,
        })
    }

    /// Whether `c` may be the item's centre.
    pub fn admits(&self, c: &Point2<f32>) -> bool {
        self.outline.len() < 3 || inside_convex(&self.outline, c, self.inset_m)
    }
}

/// Horizontal bounding box `(lo, hi)` of `points` (`(+∞, −∞)` when empty).
pub(crate) fn xy_bounds(
    points: impl IntoIterator<Item = Point2<f32>>,
) -> (Vector2<f32>, Vector2<f32>) {
    points.into_iter().fold(
        (
            Vector2::repeat(f32::INFINITY),
            Vector2::repeat(f32::NEG_INFINITY),
        ),
        |(lo, hi), p| (lo.inf(&p.coords), hi.sup(&p.coords)),
    )
}

/// Counter-clockwise convex hull (Andrew's monotone chain); collinear
/// points dropped.
/// Whether `c` is left of every edge of the counter-clockwise convex
/// `outline` by at least `inset_m` (edges shorter than 1 nm are skipped).
fn inside_convex(outline: &[Point2<f32>], c: &Point2<f32>, inset_m: f32) -> bool {
    let n = outline.len();
    (0..n).all(|i| {
        let (a, b) = (outline[i], outline[(i + 1) % n]);
        let e = b - a;
        let len = e.norm();
        len <= 1e-9 || (e.x * (c.y - a.y) - e.y * (c.x - a.x)) / len >= inset_m
    })
}

fn convex_hull(points: &[Point2<f32>]) -> Vec<Point2<f32>> {
    let mut p: Vec<Point2<f32>> = points
        .iter()
        .copied()
        .filter(|q| q.x.is_finite() && q.y.is_finite())
        .collect();
    p.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: &Point2<f32>, a: &Point2<f32>, b: &Point2<f32>| {
        (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x)
    };
    let mut hull: Vec<Point2<f32>> = Vec::with_capacity(2 * p.len());
    for q in p.iter().chain(p.iter().rev().skip(1)) {
        while hull.len() >= 2 && cross(&hull[hull.len() - 2], &hull[hull.len() - 1], q) <= 0.0 {
            hull.pop();
        }
        hull.push(*q);
    }
    hull.pop();
    hull
}

/// Area centroid of a simple polygon (vertex mean when degenerate).
fn polygon_centroid(poly: &[Point2<f32>]) -> Point2<f32> {
    let n = poly.len();
    let (mut a, mut c) = (0.0f32, Vector2::zeros());
    for i in 0..n {
        let (p, q) = (poly[i], poly[(i + 1) % n]);
        let w = p.x * q.y - q.x * p.y;
        a += w;
        c += (p.coords + q.coords) * w;
    }
    if a.abs() < 1e-9 {
        let m = poly.iter().fold(Vector2::zeros(), |s, p| s + p.coords) / n.max(1) as f32;
        return Point2::from(m);
    }
    Point2::from(c / (3.0 * a))
}

/// Highest seen point per cell of a horizontal grid (world frame).
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct HeightMap {
    origin: Point2<f32>,
    cell_m: f32,
    nx: usize,
    ny: usize,
    max_z: Vec<f32>,
}

impl HeightMap {
    /// Bins the frame's depth into cells over `[lo, hi]`, keeping points with
    /// `z_lo ≤ z ≤ z_hi`, then dilates by one cell.
    pub fn from_frame(
        frame: &RgbdFrame,
        lo: Point2<f32>,
        hi: Point2<f32>,
        z_lo: f32,
        z_hi: f32,
        cell_m: f32,
    ) -> Self {
        let cell_m = if cell_m.is_finite() && cell_m > 1e-4 {
            cell_m
        } else {
            0.01
        };
        let span = (hi - lo).map(|v| if v.is_finite() { v.max(0.0) } else { 0.0 });
        let nx = ((span.x / cell_m).ceil() as usize + 1).min(4096);
        let ny = ((span.y / cell_m).ceil() as usize + 1).min(4096);
        let mut max_z = vec![f32::NEG_INFINITY; nx * ny];
        let k = &frame.intrinsics;
        let d = &frame.depth;
        let scale = d.scale_m_per_unit();
        let w = d.width() as usize;
        for (i, &raw) in d.data().iter().enumerate() {
            if raw == 0 {
                continue;
            }
            let (u, v) = ((i % w) as f32, (i / w) as f32);
            let p = frame.camera_to_world * k.deproject(u, v, f32::from(raw) * scale);
            if !(p.z >= z_lo && p.z <= z_hi) {
                continue;
            }
            let cx = ((p.x - lo.x) / cell_m).floor();
            let cy = ((p.y - lo.y) / cell_m).floor();
            if cx < 0.0 || cy < 0.0 || cx >= nx as f32 || cy >= ny as f32 {
                continue;
            }
            let c = cy as usize * nx + cx as usize;
            if p.z > max_z[c] {
                max_z[c] = p.z;
            }
        }
        let mut map = HeightMap {
            origin: lo,
            cell_m,
            nx,
            ny,
            max_z,
        };
        map.dilate(1);
        map
    }

    /// The highest of `src` (laid out as this map) within `r` cells of
    /// cell `(x, y)`.
    fn window_max(&self, src: &[f32], x: usize, y: usize, r: usize) -> f32 {
        let mut m = f32::NEG_INFINITY;
        for yy in y.saturating_sub(r)..(y + r + 1).min(self.ny) {
            for xx in x.saturating_sub(r)..(x + r + 1).min(self.nx) {
                m = m.max(src[yy * self.nx + xx]);
            }
        }
        m
    }

    /// Raises the cells within two of the one under `p` to at least `z`:
    /// an item known to be there (the map's own one-cell dilation, and one
    /// more for the side of it the camera did not see).
    pub fn raise(&mut self, p: &Point2<f32>, z: f32) {
        let (cx, cy) = self.cell_xy(p);
        for y in (cy - 2).max(0)..(cy + 3).min(self.ny as i64) {
            for x in (cx - 2).max(0)..(cx + 3).min(self.nx as i64) {
                let k = y as usize * self.nx + x as usize;
                if z > self.max_z[k] {
                    self.max_z[k] = z;
                }
            }
        }
    }

    /// Gives every cell nothing was seen in the highest seen height within
    /// `radius` cells of it: what stands next to a blind spot (the front
    /// edge of a shelf whose board the camera cannot see) is taken to go on
    /// into it.
    pub fn fill_unseen(&mut self, radius: usize) {
        let src = self.max_z.clone();
        for y in 0..self.ny {
            for x in 0..self.nx {
                let k = y * self.nx + x;
                if src[k] == f32::NEG_INFINITY {
                    self.max_z[k] = self.window_max(&src, x, y, radius);
                }
            }
        }
    }

    /// Raises every cell to the highest within `radius` cells of it: a
    /// margin around everything on the map.
    pub fn dilate(&mut self, radius: usize) {
        let src = self.max_z.clone();
        for y in 0..self.ny {
            for x in 0..self.nx {
                self.max_z[y * self.nx + x] = self.window_max(&src, x, y, radius);
            }
        }
    }

    /// Grid coordinates of the cell under `p` (off the map when outside
    /// `0..nx`, `0..ny`).
    fn cell_xy(&self, p: &Point2<f32>) -> (i64, i64) {
        (
            ((p.x - self.origin.x) / self.cell_m).floor() as i64,
            ((p.y - self.origin.y) / self.cell_m).floor() as i64,
        )
    }

    /// Raises to `z_hi` every cell nothing was seen in whose floor (its
    /// centre at `floor_z`) lies outside `frame`'s view: what the camera
    /// never looked at may hold anything (the side wall of a cabinet by
    /// its open front, past the image's edge). A cell in view with nothing
    /// seen in it (hidden behind something, or lower than the map's range)
    /// stays as it is.
    pub fn block_out_of_view(&mut self, frame: &RgbdFrame, floor_z: f32, z_hi: f32) {
        let to_cam = frame.camera_to_world.inverse();
        for y in 0..self.ny {
            for x in 0..self.nx {
                let k = y * self.nx + x;
                if self.max_z[k] != f32::NEG_INFINITY {
                    continue;
                }
                let c = self.origin
                    + Vector2::new(
                        (x as f32 + 0.5) * self.cell_m,
                        (y as f32 + 0.5) * self.cell_m,
                    );
                let floor = to_cam * Point3::new(c.x, c.y, floor_z);
                if frame.intrinsics.project_to_pixel(&floor).is_none() {
                    self.max_z[k] = z_hi;
                }
            }
        }
    }

    /// Index of the cell under `p`, `None` off the map.
    pub fn cell(&self, p: &Point2<f32>) -> Option<usize> {
        if !(p.x.is_finite() && p.y.is_finite()) {
            return None;
        }
        let (cx, cy) = self.cell_xy(p);
        (cx >= 0 && cy >= 0 && cx < self.nx as i64 && cy < self.ny as i64)
            .then(|| cy as usize * self.nx + cx as usize)
    }

    /// Forgets what was seen over the convex, counter-clockwise `outline`:
    /// every cell whose centre lies inside it reads `−∞` (nothing seen).
    /// For the outline of an item standing there, which keeps everything
    /// else out of it: the map's one-cell dilation grows a neighbour that
    /// touches the item into the item's own cells. No-op for fewer than
    /// three corners.
    pub fn clear_inside(&mut self, outline: &[Point2<f32>]) {
        if outline.len() < 3 {
            return;
        }
        let inside = |c: &Point2<f32>| inside_convex(outline, c, 0.0);
        for y in 0..self.ny {
            for x in 0..self.nx {
                let c = self.origin
                    + Vector2::new(
                        (x as f32 + 0.5) * self.cell_m,
                        (y as f32 + 0.5) * self.cell_m,
                    );
                if inside(&c) {
                    self.max_z[y * self.nx + x] = f32::NEG_INFINITY;
                }
            }
        }
    }

    /// Highest seen point of the cell under `p` (`-∞` when none was seen or
    /// `p` is off the map).
    pub fn at(&self, p: &Point2<f32>) -> f32 {
        self.cell(p).map_or(f32::NEG_INFINITY, |k| self.max_z[k])
    }
}

/// How far the gripper and a grasped item can rise straight up through
/// space the camera saw to be free, capped at `max_lift_m`.
///
/// `lo`–`hi` is the horizontal box of the item and the gripper at the
/// grasp (grown by `margin_m`), `top_z` the highest point of either. The
/// slab the lift sweeps, heights `top_z … top_z + h`, is sampled every
/// centimetre; a sample `p` is *seen free* when the camera's ray to it
/// reaches beyond it, `depth(π(p)) ≥ z_cam(p) − 1 cm` (no reading, or
/// outside the image: not contradicted). The first height with a sample
/// that is not seen free — behind a shelf's front edge, under a board
/// seen from above — bounds the lift, less `margin_m`:
///
/// `lift = clamp(h_blocked − margin_m, 0, max_lift_m)`.
pub(crate) fn free_lift_m(
    frame: &RgbdFrame,
    lo: Point2<f32>,
    hi: Point2<f32>,
    top_z: f32,
    max_lift_m: f32,
    margin_m: f32,
) -> f32 {
    const STEP_M: f32 = 0.01;
    const TOLERANCE_M: f32 = 0.01;
    let max_lift_m = if max_lift_m.is_finite() {
        max_lift_m.max(0.0)
    } else {
        0.0
    };
    let (lo, hi) = (
        lo - Vector2::repeat(margin_m),
        hi + Vector2::repeat(margin_m),
    );
    let span = hi - lo;
    if !(span.x.is_finite() && span.y.is_finite() && top_z.is_finite()) {
        return 0.0;
    }
    let nx = ((span.x / STEP_M).ceil() as usize + 1).min(200);
    let ny = ((span.y / STEP_M).ceil() as usize + 1).min(200);
    let levels = ((max_lift_m + margin_m) / STEP_M).ceil() as usize + 1;
    let world_to_cam = frame.camera_to_world.inverse();
    for l in 0..levels.min(100) {
        let z = top_z + 0.005 + l as f32 * STEP_M;
        for j in 0..ny {
            for i in 0..nx {
                let p = Point3::new(lo.x + i as f32 * STEP_M, lo.y + j as f32 * STEP_M, z);
                if frame.seen_nearer(&(world_to_cam * p), TOLERANCE_M) == Some(true) {
                    let blocked = l as f32 * STEP_M;
                    return (blocked - margin_m).clamp(0.0, max_lift_m);
                }
            }
        }
    }
    max_lift_m
}

/// The chosen release.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Release {
    /// Gripper pose (world frame) at which the item is let go.
    pub gripper_pose: Isometry3<f32>,
    /// Where the item's horizontal centre goes.
    pub item_centre: Point2<f32>,
    /// Height the item will rest on under the release point.
    pub rest_z: f32,
}

/// The cells of `map` whose centre is within `area.keep_clear_m` of a
/// keep-clear point; `None` when there are none.
fn keep_out(area: &PlaceArea, map: &HeightMap) -> Option<Vec<bool>> {
    let r = area.keep_clear_m;
    if area.keep_clear.is_empty() || !(r.is_finite() && r > 0.0) {
        return None;
    }
    let mut out = vec![false; map.nx * map.ny];
    let reach = (r / map.cell_m).ceil() as i64 + 1;
    for p in &area.keep_clear {
        let (cx, cy) = map.cell_xy(p);
        for y in (cy - reach).max(0)..(cy + reach + 1).min(map.ny as i64) {
            for x in (cx - reach).max(0)..(cx + reach + 1).min(map.nx as i64) {
                let centre = map.origin
                    + Vector2::new((x as f32 + 0.5) * map.cell_m, (y as f32 + 0.5) * map.cell_m);
                if (centre - p).norm() <= r {
                    out[y as usize * map.nx + x as usize] = true;
                }
            }
        }
    }
    out.iter().any(|b| *b).then_some(out)
}

/// The best release of `item`, held by a gripper at `grasp_pose` with
/// fingertips `tips` (world frame, at grasp time), over `area`.
/// `None` when the area holds no grid point.
pub(crate) fn plan_release(
    item: &ItemShape,
    grasp_pose: &Isometry3<f32>,
    tips: &[Point3<f32>],
    area: &PlaceArea,
    map: &HeightMap,
    clearance_m: f32,
    cell_m: f32,
) -> Option<Release> {
    let cell_m = if cell_m.is_finite() && cell_m > 1e-4 {
        cell_m
    } else {
        0.01
    };
    let span = area.hi - area.lo;
    if !(span.x >= 0.0 && span.y >= 0.0) {
        return None;
    }
    let nx = ((span.x / cell_m).floor() as usize + 1).min(400);
    let ny = ((span.y / cell_m).floor() as usize + 1).min(400);
    // Centre the grid in the rectangle.
    let off = Vector2::new(
        (span.x - (nx - 1) as f32 * cell_m) * 0.5,
        (span.y - (ny - 1) as f32 * cell_m) * 0.5,
    );
    // Cells within `keep_clear_m` of a keep-clear point, on the height
    // map's grid; released first away from them, then anywhere.
    let blocked = keep_out(area, map);
    let passes: &[bool] = if blocked.is_some() {
        &[true, false]
    } else {
        &[false]
    };
    // the best release of each pass
    let mut bests: [Option<GridRelease>; 2] = [None, None];
    for (&strict, best) in passes.iter().zip(&mut bests) {
        for &yaw in area.yaws {
            let rot = nalgebra::Rotation2::new(yaw);
            let rel: Vec<Vector2<f32>> = item
                .footprint
                .iter()
                .map(|p| rot * (p - item.centre))
                .collect();
            let tips_rel: Vec<(Vector2<f32>, f32)> = tips
                .iter()
                .map(|t| (rot * (t.xy() - item.centre), t.z - item.bottom_z))
                .collect();
            for j in 0..ny {
                for i in 0..nx {
                    let c = area.lo + off + Vector2::new(i as f32 * cell_m, j as f32 * cell_m);
                    if !area.admits(&c) {
                        continue;
                    }
                    // the highest seen under the footprint; in the strict pass
                    // no footprint cell may be kept clear
                    let mut rest = area.floor_z;
                    let mut kept_out = false;
                    for r in &rel {
                        if let Some(k) = map.cell(&(c + r)) {
                            rest = rest.max(map.max_z[k]);
                            kept_out |= strict && blocked.as_ref().is_some_and(|b| b[k]);
                        }
                    }
                    if kept_out || area.max_rise_m.is_some_and(|r| rest > area.floor_z + r) {
                        continue;
                    }
                    // The item's bottom goes to rest + clearance; each fingertip
                    // keeps its height above the item's bottom.
                    let bottom = rest + clearance_m;
                    let tips_clear = tips_rel
                        .iter()
                        .all(|(r, dz)| bottom + dz >= map.at(&(c + r)) + 0.5 * clearance_m);
                    if !tips_clear {
                        continue;
                    }
                    let cost =
                        rest - area.floor_z + W_DIST * (c - area.centre).norm() + W_YAW * yaw.abs();
                    if best.is_none_or(|b| cost < b.cost) {
                        *best = Some(GridRelease {
                            cost,
                            centre: c,
                            yaw,
                            rest_z: rest,
                        });
                    }
                }
            }
        }
    }
    // keeping clear wins unless it means resting well above the release
    // that does not (on a wall beside a container, for a long item)
    let best = match bests {
        [Some(k), Some(a)] if k.rest_z > a.rest_z + KEEP_CLEAR_MAX_RISE_M => Some(a),
        [Some(k), _] => Some(k),
        [None, a] => a,
    };
    let GridRelease {
        centre: c,
        yaw,
        rest_z: rest,
        ..
    } = best?;
    // Turn the gripper by `yaw` about the vertical through the item's centre,
    // then move that centre to `c` and the item's bottom to rest + clearance.
    let pivot = Vector3::new(item.centre.x, item.centre.y, 0.0);
    let turn = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw);
    let turned = Translation3::from(pivot) * turn * Translation3::from(-pivot) * grasp_pose;
    let dz = rest + clearance_m - item.bottom_z;
    let shift = Translation3::new(c.x - item.centre.x, c.y - item.centre.y, dz);
    Some(Release {
        gripper_pose: shift * turned,
        item_centre: c,
        rest_z: rest,
    })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::camera::{CameraIntrinsics, DepthImage, RgbImage};

    /// A camera 1 m above the origin looking straight down at a depth map
    /// given as a function of world (x, y) → surface z.
    pub(crate) fn frame_of(surface: impl Fn(f32, f32) -> f32) -> RgbdFrame {
        let (w, h) = (200u32, 200u32);
        let k = CameraIntrinsics::new(w, h, 200.0, 200.0, 100.0, 100.0).unwrap();
        // camera looks down: camera z = -world z, camera x = world x, camera y = -world y
        let cam_to_world = Isometry3::from_parts(
            Translation3::new(0.0, 0.0, 1.0),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f32::consts::PI),
        );
        let mut metres = vec![0.0f32; (w * h) as usize];
        for v in 0..h {
            for u in 0..w {
                // ray direction in world for this pixel at camera depth 1
                let p1 = cam_to_world * k.deproject(u as f32, v as f32, 1.0);
                let origin = Point3::from(cam_to_world.translation.vector);
                let dir: Vector3<f32> = p1 - origin;
                // intersect with the surface by marching (surfaces are flat pieces)
                let mut z = 0.0;
                for step in 0..2000 {
                    let t = step as f32 * 0.0005;
                    let q = origin + dir * t;
                    if q.z <= surface(q.x, q.y) {
                        z = t;
                        break;
                    }
                }
                metres[(v * w + u) as usize] = z;
            }
        }
        let depth = DepthImage::from_metres(w, h, &metres, 0.001).unwrap();
        RgbdFrame::new(RgbImage::new(w, h), depth, k, cam_to_world).unwrap()
    }

    /// Seen from 1 m above a floor at z = 0.01 m: a point under the floor is
    /// behind what was seen, one above it is not, and one outside the
    /// image has no answer.
    #[test]
    fn a_point_under_the_seen_floor_is_behind_it() {
        let frame = frame_of(|_, _| 0.01);
        let to_cam = frame.camera_to_world.inverse();
        let at = |x: f32, z: f32| frame.seen_nearer(&(to_cam * Point3::new(x, 0.0, z)), 0.005);
        assert_eq!(at(0.0, -0.01), Some(true));
        assert_eq!(at(0.0, 0.012), Some(false));
        assert_eq!(at(0.0, 0.008), Some(false), "within the tolerance");
        assert_eq!(at(3.0, 0.0), None);
    }

    /// The 1 cm height map of `frame` over ±0.2 m, heights −0.01 … 0.3 m.
    fn map_of(frame: &RgbdFrame) -> HeightMap {
        HeightMap::from_frame(
            frame,
            Point2::new(-0.2, -0.2),
            Point2::new(0.2, 0.2),
            -0.01,
            0.3,
            0.01,
        )
    }

    /// The 1 cm height map of `frame` over `area` and 10 cm around it,
    /// heights −0.01 … 0.3 m.
    fn map_around(frame: &RgbdFrame, area: &PlaceArea) -> HeightMap {
        let margin = Vector2::repeat(0.1);
        HeightMap::from_frame(frame, area.lo - margin, area.hi + margin, -0.01, 0.3, 0.01)
    }

    /// A 2 cm high block at x ∈ [0, 0.04] grows one cell into its
    /// neighbour's square x ∈ [−0.06, 0] by the map's dilation; clearing
    /// that square forgets it there, and nowhere else.
    #[test]
    fn clearing_an_items_own_outline_forgets_a_dilated_neighbour() {
        let frame = frame_of(|x, y| {
            if (0.0..0.04).contains(&x) && (-0.03..0.03).contains(&y) {
                0.02
            } else {
                0.0
            }
        });
        let mut map = map_of(&frame);
        let inside = Point2::new(-0.005, 0.0);
        let block = Point2::new(0.02, 0.0);
        assert!(map.at(&inside) > 0.015, "{}", map.at(&inside));
        let square = [
            Point2::new(-0.06, -0.03),
            Point2::new(0.0, -0.03),
            Point2::new(0.0, 0.03),
            Point2::new(-0.06, 0.03),
        ];
        map.clear_inside(&square);
        assert_eq!(map.at(&inside), f32::NEG_INFINITY);
        assert!(map.at(&block) > 0.015);
        assert!(map.at(&Point2::new(-0.1, 0.0)) < 0.005);
        // clockwise, or too few corners: nothing is inside
        let mut again = map_of(&frame);
        again.clear_inside(&[square[0], square[3], square[2], square[1]]);
        again.clear_inside(&square[..2]);
        assert!(again.at(&inside) > 0.015);
    }

    /// A rod's seen points: `len` long and 12 mm wide along `angle`.
    fn rod_item(c: Point2<f32>, len: f32, angle: f32) -> Vec<Point3<f32>> {
        let (a, b) = (
            Vector2::new(angle.cos(), angle.sin()),
            Vector2::new(-angle.sin(), angle.cos()),
        );
        let mut v = Vec::new();
        for i in 0..=40 {
            for j in 0..=3 {
                let q = c + a * (len * (i as f32 / 40.0 - 0.5)) + b * (0.004 * j as f32 - 0.006);
                v.push(Point3::new(q.x, q.y, 0.03));
            }
        }
        v
    }

    /// Extent of `pts` along `dir`.
    fn extent_along(pts: &[Point2<f32>], dir: Vector2<f32>) -> f32 {
        let s = pts.iter().map(|p| p.coords.dot(&dir));
        let (lo, hi) = s.fold((f32::INFINITY, f32::NEG_INFINITY), |(l, h), x| {
            (l.min(x), h.max(x))
        });
        hi - lo
    }

    #[test]
    fn a_rod_seen_short_is_lengthened_at_both_ends() {
        let angle = 0.5f32;
        let (a, b) = (
            Vector2::new(angle.cos(), angle.sin()),
            Vector2::new(-angle.sin(), angle.cos()),
        );
        let c = Point2::new(0.4, -0.1);
        let seen = ItemShape::from_points(&rod_item(c, 0.10, angle), Some(0.0)).unwrap();
        let n = seen.footprint.len();
        let long = seen.clone().reaching_where(0.14, |_, _| true);
        // 4 cm short: 4 cm more at each end, no wider, same centre
        assert!((extent_along(&long.footprint, a) - 0.18).abs() < 1e-3);
        assert!((extent_along(&long.footprint, b) - 0.012).abs() < 1e-3);
        assert!(long.footprint.len() > n);
        assert_eq!(long.centre, seen.centre);
        // seen whole, not long, or no length: as it was
        let whole = ItemShape::from_points(&rod_item(c, 0.14, angle), Some(0.0)).unwrap();
        let both = |_: Point2<f32>, _: Vector2<f32>| true;
        assert_eq!(whole.clone().reaching_where(0.14, both), whole);
        let block = ItemShape::from_points(&square_item(c, 0.03), Some(0.0)).unwrap();
        assert_eq!(block.clone().reaching_where(0.14, both), block);
        assert_eq!(seen.clone().reaching_where(f32::NAN, both), seen);
        // neither end hidden (a thin part missed): both ends, as well
        let none = seen.clone().reaching_where(0.14, |_, _| false);
        assert!((extent_along(&none.footprint, a) - 0.18).abs() < 1e-3);
    }

    /// The rod of `a_rod_seen_short_is_lengthened_at_both_ends` with only
    /// its `+a` end out of view: 4 cm more there, none at the other end;
    /// the test is asked about both ends, each with its outward direction.
    #[test]
    fn a_rod_seen_short_goes_on_only_past_its_hidden_end() {
        let angle = 0.5f32;
        let a = Vector2::new(angle.cos(), angle.sin());
        let c = Point2::new(0.4, -0.1);
        let seen = ItemShape::from_points(&rod_item(c, 0.10, angle), Some(0.0)).unwrap();
        let asked = std::cell::RefCell::new(Vec::new());
        let long = seen.clone().reaching_where(0.14, |end, out| {
            asked.borrow_mut().push((end, out));
            out.dot(&a) > 0.0
        });
        let lo = |f: &[Point2<f32>], d: Vector2<f32>| {
            f.iter()
                .map(|p| (p - c).dot(&d))
                .fold(f32::INFINITY, f32::min)
        };
        assert!((extent_along(&long.footprint, a) - 0.14).abs() < 1e-3);
        assert!((lo(&long.footprint, a) - lo(&seen.footprint, a)).abs() < 1e-4);
        assert!((-lo(&long.footprint, -a) - 0.09).abs() < 1e-3);
        let asked = asked.into_inner();
        assert_eq!(asked.len(), 2);
        for (end, out) in asked {
            assert!((out.norm() - 1.0).abs() < 1e-5 && out.dot(&a).abs() > 0.999);
            assert!(((end - c).dot(&out) - 0.05).abs() < 2e-3, "{end} {out}");
        }
    }

    /// A 6 cm block seen from the −y side, whose catalogue length is 10 cm:
    /// its footprint goes on 4 cm further in +y (away from the camera), no
    /// wider and no nearer; seen whole, or with no sound direction, as it
    /// was.
    #[test]
    fn an_item_goes_on_behind_what_was_seen() {
        let c = Point2::new(0.3, 0.2);
        let seen = ItemShape::from_points(&square_item(c, 0.03), Some(0.0)).unwrap();
        let away = Vector2::y();
        let deep = seen.clone().hidden_behind(away, 0.10);
        let lo = |f: &[Point2<f32>], d: Vector2<f32>| {
            f.iter()
                .map(|p| p.coords.dot(&d))
                .fold(f32::INFINITY, f32::min)
        };
        assert!((extent_along(&deep.footprint, away) - 0.10).abs() < 1e-3);
        assert!((lo(&deep.footprint, away) - lo(&seen.footprint, away)).abs() < 1e-6);
        assert!((extent_along(&deep.footprint, Vector2::x()) - 0.06).abs() < 1e-3);
        assert_eq!(deep.centre, seen.centre);
        assert_eq!(seen.clone().hidden_behind(away, 0.06), seen);
        assert_eq!(
            seen.clone().hidden_behind(Vector2::new(2.0, 0.0), 0.10),
            seen
        );
        assert_eq!(seen.clone().hidden_behind(away, f32::NAN), seen);
    }

    fn square_item(c: Point2<f32>, half: f32) -> Vec<Point3<f32>> {
        let mut v = Vec::new();
        for i in 0..=10 {
            for j in 0..=10 {
                let x = c.x - half + 2.0 * half * i as f32 / 10.0;
                let y = c.y - half + 2.0 * half * j as f32 / 10.0;
                v.push(Point3::new(x, y, 0.05));
            }
        }
        v
    }

    #[test]
    fn release_avoids_an_item_already_there_and_keeps_the_centre_otherwise() {
        // A 0.3 m plate-like area; a 6 cm high block occupies its centre.
        let occupied = frame_of(|x, y| {
            if x.abs() < 0.04 && y.abs() < 0.04 {
                0.06
            } else {
                0.0
            }
        });
        let empty = frame_of(|_, _| 0.0);
        let item =
            ItemShape::from_points(&square_item(Point2::new(0.4, 0.0), 0.03), Some(0.0)).unwrap();
        let grasp = Isometry3::translation(0.4, 0.0, 0.10);
        let area = PlaceArea::around(&Point3::new(0.0, 0.0, 0.0), 0.12);
        for (frame, expect_free_centre) in [(&empty, true), (&occupied, false)] {
            let map = map_around(frame, &area);
            let r = plan_release(&item, &grasp, &[], &area, &map, 0.02, 0.01).unwrap();
            let t = r.gripper_pose.translation.vector;
            let item_centre = r.item_centre;
            // The gripper sits over the item's centre, as it did at the grasp.
            assert!(
                (t.xy() - item_centre.coords).norm() < 1e-4,
                "{t:?} vs {item_centre:?}"
            );
            let d_centre = item_centre.coords.norm();
            if expect_free_centre {
                assert!(
                    d_centre < 0.011,
                    "free area: released {d_centre} m from centre"
                );
                assert!(r.rest_z.abs() < 0.01, "rests on the floor: {}", r.rest_z);
                assert!(
                    (t.z - 0.12).abs() < 0.011,
                    "gripper lowered to 0.10 + clearance: {}",
                    t.z
                );
            } else {
                // Item half-size 3 cm + block half-size 4 cm + 1 cell margin.
                assert!(r.rest_z < 0.01, "not on top of the block: {}", r.rest_z);
                let footprint_clear = item_centre.x.abs() >= 0.07 || item_centre.y.abs() >= 0.07;
                assert!(
                    footprint_clear,
                    "released over the block at {item_centre:?}"
                );
            }
        }
    }

    /// Seen from 1 m up, the floor is in view to |x| < 0.5 m. An area
    /// centred on the view's edge: released at its centre the item would
    /// lie half where the camera never looked (a wall could be there); with
    /// what is out of view blocked it stays in view, on the floor.
    #[test]
    fn release_stays_where_the_camera_looked() {
        let frame = frame_of(|_, _| 0.0);
        let item =
            ItemShape::from_points(&square_item(Point2::new(0.0, 0.3), 0.03), Some(0.0)).unwrap();
        let grasp = Isometry3::translation(0.0, 0.3, 0.10);
        let area = PlaceArea::around(&Point3::new(0.5, 0.0, 0.0), 0.12);
        let mut map = map_around(&frame, &area);
        let blind = plan_release(&item, &grasp, &[], &area, &map, 0.02, 0.01).unwrap();
        assert!(
            (blind.item_centre.x - 0.5).abs() < 0.011,
            "nothing out of view counts: at the centre, {blind:?}"
        );
        map.block_out_of_view(&frame, 0.0, 0.3);
        let r = plan_release(&item, &grasp, &[], &area, &map, 0.02, 0.01).unwrap();
        assert!(r.rest_z.abs() < 0.01, "on the floor: {r:?}");
        assert!(
            r.item_centre.x + 0.03 <= 0.5 + 1e-3,
            "the item reaches out of view: {r:?}"
        );
    }

    /// Only cells with nothing seen and a floor out of view are blocked: a
    /// floor in view but below the map's range stays unseen.
    #[test]
    fn only_what_is_out_of_view_is_blocked() {
        let frame = frame_of(|_, _| 0.0);
        let mut map = HeightMap::from_frame(
            &frame,
            Point2::new(0.3, -0.1),
            Point2::new(0.7, 0.1),
            0.01,
            0.3,
            0.01,
        );
        map.block_out_of_view(&frame, 0.0, 0.3);
        assert_eq!(map.at(&Point2::new(0.35, 0.0)), f32::NEG_INFINITY);
        assert_eq!(map.at(&Point2::new(0.6, 0.0)), 0.3);
    }

    #[test]
    fn a_surface_place_stays_on_its_surface() {
        // The table spot at the origin, a 2 cm board (a cabinet's bottom
        // shelf) from x = 1 cm on, the table beside it taken by a block
        // but for a strip 20 cm away: as any area, the item goes onto the
        // board next to the spot; on a surface it stays on the table.
        let frame = frame_of(|x, y| {
            if x > 0.01 {
                0.02
            } else if y.abs() < 0.17 {
                0.06
            } else {
                0.0
            }
        });
        let item =
            ItemShape::from_points(&square_item(Point2::new(0.4, 0.0), 0.03), Some(0.0)).unwrap();
        let grasp = Isometry3::translation(0.4, 0.0, 0.10);
        let spot = Point3::new(0.0, 0.0, 0.0);
        let any = PlaceArea::around(&spot, 0.25);
        let map = HeightMap::from_frame(
            &frame,
            any.lo - Vector2::repeat(0.05),
            any.hi + Vector2::repeat(0.05),
            -0.01,
            0.3,
            0.01,
        );
        let r = plan_release(&item, &grasp, &[], &any, &map, 0.02, 0.01).unwrap();
        assert!(r.rest_z > 0.015, "the board is nearer: {r:?}");
        let surface = PlaceArea::around(&spot, 0.25).on_surface(0.008);
        let r = plan_release(&item, &grasp, &[], &surface, &map, 0.02, 0.01).unwrap();
        assert!(r.rest_z.abs() < 0.005, "on the table: {r:?}");
        assert!(r.item_centre.y.abs() > 0.19, "{r:?}");
    }

    #[test]
    fn release_keeps_clear_of_a_handle_and_falls_back_when_it_must() {
        // A free 0.3 m area; a handle's footprint runs across its middle
        // along y (x = 0).
        let frame = frame_of(|_, _| 0.0);
        let item =
            ItemShape::from_points(&square_item(Point2::new(0.4, 0.0), 0.03), Some(0.0)).unwrap();
        let grasp = Isometry3::translation(0.4, 0.0, 0.10);
        let mut area = PlaceArea::around(&Point3::origin(), 0.12);
        area.keep_clear = (-10..=10)
            .map(|i| Point2::new(0.0, i as f32 * 0.01))
            .collect();
        area.keep_clear_m = 0.035;
        let map = map_around(&frame, &area);
        let r = plan_release(&item, &grasp, &[], &area, &map, 0.02, 0.01).unwrap();
        // item half-size 3 cm + 3.5 cm kept clear, within a cell
        assert!(
            r.item_centre.x.abs() >= 0.065 - 0.011,
            "released at {:?}, over the handle",
            r.item_centre
        );
        assert!(r.rest_z.abs() < 0.01);
        // an area with no room beside the handle still gets a release
        let mut tight = PlaceArea::around(&Point3::origin(), 0.02);
        tight.keep_clear = area.keep_clear.clone();
        tight.keep_clear_m = 0.035;
        let r = plan_release(&item, &grasp, &[], &tight, &map, 0.02, 0.01).unwrap();
        assert!(r.item_centre.coords.norm() <= 0.03);
    }

    #[test]
    fn keeping_clear_does_not_lift_the_item_onto_a_wall() {
        // Everything within 4.5 cm of the line x = 0 is to be kept clear
        // (a handle's footprint); beyond |x| = 5.5 cm stand 20 cm walls (a
        // cabinet's sides). The only releases that keep clear rest on a
        // wall: the one on the floor that does not is better.
        let frame = frame_of(|x, _| if x.abs() > 0.055 { 0.2 } else { 0.0 });
        let item =
            ItemShape::from_points(&square_item(Point2::new(0.4, 0.0), 0.01), Some(0.0)).unwrap();
        let grasp = Isometry3::translation(0.4, 0.0, 0.10);
        let mut area = PlaceArea::around(&Point3::origin(), 0.07);
        area.keep_clear = (-10..=10)
            .map(|i| Point2::new(0.0, i as f32 * 0.01))
            .collect();
        area.keep_clear_m = 0.045;
        let map = map_of(&frame);
        let r = plan_release(&item, &grasp, &[], &area, &map, 0.02, 0.01).unwrap();
        assert!(r.rest_z.abs() < 0.01, "rests on a wall: {r:?}");
        // a small rise to keep clear is taken: walls 1 cm high
        let low = frame_of(|x, _| if x.abs() > 0.055 { 0.01 } else { 0.0 });
        let r = plan_release(&item, &grasp, &[], &area, &map_of(&low), 0.02, 0.01).unwrap();
        assert!(r.item_centre.x.abs() > 0.05, "over the kept-clear: {r:?}");
    }

    #[test]
    fn a_blind_spot_next_to_something_tall_is_taken_as_tall() {
        // a 20 cm block at x > 0.05 on a floor at 2 cm
        let frame = frame_of(|x, _| if x > 0.05 { 0.2 } else { 0.02 });
        let mut map = map_of(&frame);
        // blind columns of cells: x in [0.0, 0.04) next to the block (its
        // dilated edge is the cell at x = 0.04), and x in [-0.18, -0.15) far
        // from it
        let blind = |x: usize| (20..24).contains(&x) || (2..5).contains(&x);
        for y in 0..map.ny {
            for x in (0..map.nx).filter(|x| blind(*x)) {
                map.max_z[y * map.nx + x] = f32::NEG_INFINITY;
            }
        }
        let at = |m: &HeightMap, x: f32| m.at(&Point2::new(x, 0.0));
        assert_eq!(at(&map, 0.025), f32::NEG_INFINITY);
        map.fill_unseen(3);
        // within 3 cells of the block: its height; farther: the floor's
        assert!((at(&map, 0.015) - 0.2).abs() < 0.01, "{}", at(&map, 0.015));
        assert!((at(&map, 0.035) - 0.2).abs() < 0.01);
        assert!(
            (at(&map, 0.005) - 0.02).abs() < 0.005,
            "{}",
            at(&map, 0.005)
        );
        assert!((at(&map, -0.165) - 0.02).abs() < 0.005);
        // seen cells are left as they were
        assert!((at(&map, -0.1) - 0.02).abs() < 0.005);
        // a margin of 2 cells around the block
        let edge = at(&map, 0.005);
        map.dilate(2);
        assert!((at(&map, -0.005) - 0.2).abs() < 0.01);
        assert!((at(&map, -0.1) - 0.02).abs() < 0.005);
        assert!(at(&map, 0.005) >= edge);
    }

    #[test]
    fn a_raised_cell_is_taken_as_occupied() {
        // nothing seen: an item this run put down is stamped onto the map
        let frame = frame_of(|_, _| 0.0);
        let mut map = map_of(&frame);
        let p = Point2::new(0.05, 0.05);
        assert!(map.at(&p) < 0.01);
        map.raise(&p, 0.08);
        assert!((map.at(&p) - 0.08).abs() < 1e-6);
        // its neighbours too, two cells out, not beyond
        assert!((map.at(&Point2::new(0.065, 0.055)) - 0.08).abs() < 1e-6);
        assert!(map.at(&Point2::new(0.085, 0.055)) < 0.01);
        // off the map: nothing happens
        map.raise(&Point2::new(5.0, 5.0), 1.0);
        assert_eq!(map.cell(&Point2::new(5.0, 5.0)), None);
    }

    #[test]
    fn fingertips_must_clear_what_is_under_them() {
        // A wall along x = 0.06 (0.2 m high) next to the spot; the item is
        // small but the fingertip hangs 5 cm to the +x side, 1 cm above the
        // item's bottom.
        let frame = frame_of(|x, _| if (x - 0.06).abs() < 0.01 { 0.2 } else { 0.0 });
        let item =
            ItemShape::from_points(&square_item(Point2::new(0.0, 0.0), 0.01), Some(0.0)).unwrap();
        let grasp = Isometry3::translation(0.0, 0.0, 0.05);
        let tips = [Point3::new(0.05, 0.0, 0.01)];
        let area = PlaceArea::around(&Point3::origin(), 0.02);
        let map = map_of(&frame);
        let r = plan_release(&item, &grasp, &tips, &area, &map, 0.02, 0.01).unwrap();
        // A yaw that swings the fingertip away from the wall is chosen.
        let (_, _, yaw) = r.gripper_pose.rotation.euler_angles();
        assert!(
            yaw.abs() > 0.5,
            "yaw {yaw} keeps the fingertip over the wall"
        );
    }

    #[test]
    fn lift_stops_under_a_shelf_and_is_full_in_the_open() {
        // The camera looks straight down from z = 1. The item's box is
        // |x|, |y| ≤ 0.03 with its top at 0.25; margin 1 cm.
        let (lo, hi) = (Point2::new(-0.03, -0.03), Point2::new(0.03, 0.03));
        let lift = |surface: &dyn Fn(f32, f32) -> f32| {
            let frame = frame_of(|x, y| {
                if x.abs() < 0.03 && y.abs() < 0.03 {
                    surface(x, y).max(0.25)
                } else {
                    surface(x, y)
                }
            });
            free_lift_m(&frame, lo, hi, 0.25, 0.10, 0.01)
        };
        // In the open: the full lift.
        assert!((lift(&|_, _| 0.0) - 0.10).abs() < 1e-6);
        // A board seen from above over the item hides the space above it:
        // nothing is known free, no lift.
        assert_eq!(lift(&|x, _| if x.abs() < 0.2 { 0.32 } else { 0.0 }), 0.0);
        // A taller neighbour inside the margin hides part of the slab...
        assert_eq!(
            lift(&|x, _| if (0.033..0.06).contains(&x) {
                0.30
            } else {
                0.0
            }),
            0.0
        );
        // ...a lower one does not, nor a taller one beyond the margin.
        assert!(
            (lift(&|x, _| if (0.033..0.06).contains(&x) {
                0.20
            } else {
                0.0
            }) - 0.10)
                .abs()
                < 1e-6
        );
        assert!(
            (lift(&|x, _| if (0.06..0.09).contains(&x) { 0.30 } else { 0.0 }) - 0.10).abs() < 1e-6
        );
    }

    #[test]
    fn container_area_is_inset_and_empty_inputs_give_none() {
        // A 0.3 x 0.2 container turned by 45°: its outline, not its
        // bounding box, bounds the item's centre.
        let rot = nalgebra::Rotation2::new(std::f32::consts::FRAC_PI_4);
        let mut pts = Vec::new();
        for i in 0..=30 {
            for j in 0..=20 {
                let q = rot * Vector2::new(i as f32 * 0.01 - 0.15, j as f32 * 0.01 - 0.10);
                pts.push(Point3::new(
                    q.x + 0.5,
                    q.y,
                    if i % 30 == 0 { 0.15 } else { 0.01 },
                ));
            }
        }
        let a = PlaceArea::container(&pts, 0.02).unwrap();
        assert!((a.floor_z - 0.01).abs() < 1e-6);
        assert!(
            (a.centre - Point2::new(0.5, 0.0)).norm() < 1e-3,
            "{:?}",
            a.centre
        );
        assert!(a.admits(&Point2::new(0.5, 0.0)));
        // A bounding-box corner is outside the outline.
        assert!(!a.admits(&Point2::new(a.lo.x + 0.01, a.lo.y + 0.01)));
        // Inside the outline but closer to an edge than the inset.
        let near_edge = rot * Vector2::new(0.0, 0.09);
        assert!(!a.admits(&Point2::new(near_edge.x + 0.5, near_edge.y)));
        let well_in = rot * Vector2::new(0.0, 0.07);
        assert!(a.admits(&Point2::new(well_in.x + 0.5, well_in.y)));
        assert!(PlaceArea::container(&[], 0.02).is_none());
        assert!(ItemShape::from_points(&[], None).is_none());
    }
}
