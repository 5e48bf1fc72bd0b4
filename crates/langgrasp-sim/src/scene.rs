//! Scenes: the paper's two platforms (its Fig. 4) holding catalogue objects.
//!
//! # World frame
//!
//! `z` up against gravity, `z = 0` is the table top, the robot base sits at
//! the origin and reaches over the table toward `+x`. The table top spans
//! `x ∈ [−0.3, 0.9] m, y ∈ [−0.8, 0.8] m`.
//!
//! - [`SceneKind::Table`]: items lie on the table top in stable resting
//!   poses with random yaw, inside `x ∈ [0, 0.49] m, |y| ≤ 0.45 m`, at
//!   least 1 cm apart.
//! - [`SceneKind::Cabinet`]: an open-front cabinet stands on the table,
//!   its open side facing the robot (`−x`). Interior `x ∈ [0.18, 0.53] m,
//!   y ∈ [−0.40, 0.40] m`, boards 2 cm thick: the lower shelf's top at
//!   `z = 0.02 m`, a middle shelf at `z ∈ [0.30, 0.32] m`, the top at
//!   `z ∈ [0.60, 0.62] m`. Items stand on the lower shelf in rows packed
//!   against the back and side walls, 4–30 mm from the walls and from each
//!   other; the middle shelf is left free (the `cabinet` place target).
//!
//! Scenes are reproducible: the same [`SceneSpec`] gives the same scene,
//! bit for bit (ChaCha8 seeded with [`SceneSpec::seed`]).

use crate::convert;
use crate::error::{SimError, io_err};
use crate::models::{ObjectModel, rest_height};
use langgrasp_core::SceneKind;
use langgrasp_core::catalog;
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// Most items one scene may hold.
pub const MAX_ITEMS: usize = 12;
/// Fewest and most items of a randomly sized scene (`spec/objects.md`: 5 to 8).
pub const DEFAULT_ITEM_RANGE: (usize, usize) = (5, 8);
/// Smallest gap between two table items, metres.
pub const TABLE_CLEARANCE_M: f32 = 0.01;
/// Smallest gap between two cabinet items (and to the walls), metres.
pub const CABINET_CLEARANCE_M: f32 = 0.004;

/// Interior of the cabinet's lower compartment: `x` range, metres.
pub const CABINET_X_M: (f32, f32) = (0.18, 0.53);
/// Interior half-width along `y`, metres.
pub const CABINET_HALF_WIDTH_M: f32 = 0.40;
/// Height of the lower shelf's top surface, metres.
pub const CABINET_SHELF_Z_M: f32 = 0.02;
/// Height of the middle shelf's top surface, metres.
pub const CABINET_UPPER_SHELF_Z_M: f32 = 0.32;
/// Board thickness, metres.
pub const BOARD_M: f32 = 0.02;

/// Where table items may lie (their bounds), `(min, max)` in `x` and `|y|` max, metres.
pub const TABLE_REGION_M: ([f32; 2], f32) = ([0.0, 0.49], 0.45);

/// What a scene is made from: kind, seed and (optionally) the items.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneSpec {
    /// The platform.
    pub kind: SceneKind,
    /// Seed of every random choice.
    pub seed: u64,
    /// Items that must be in the scene (canonical names, repeats allowed).
    #[serde(default)]
    pub objects: Option<Vec<String>>,
    /// Total number of items. With `objects`, the remaining items are drawn
    /// from the catalogue; without it, `count` distinct items are drawn.
    /// Default: exactly `objects`, or 5 to 8 random items.
    #[serde(default)]
    pub count: Option<usize>,
}

impl SceneSpec {
    /// A random scene of `kind`.
    pub fn new(kind: SceneKind, seed: u64) -> Self {
        SceneSpec {
            kind,
            seed,
            objects: None,
            count: None,
        }
    }
    /// A scene with exactly these items.
    pub fn with_objects<S: Into<String>>(
        kind: SceneKind,
        seed: u64,
        objects: impl IntoIterator<Item = S>,
    ) -> Self {
        SceneSpec {
            kind,
            seed,
            objects: Some(objects.into_iter().map(Into::into).collect()),
            count: None,
        }
    }
}

/// One item of a scene: a catalogue object at a pose.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneObject {
    /// Canonical name.
    pub name: String,
    /// Model frame (see [`crate::models`]) to world frame.
    pub pose: Isometry3<f32>,
}

/// A scene: the platform and its items. Serialises to JSON
/// (`{"kind", "seed", "objects": [{"name", "pose"}]}`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// The platform.
    pub kind: SceneKind,
    /// The seed it was generated from (informative).
    pub seed: u64,
    /// The items; instance `k` (1-based in label maps) is `objects[k − 1]`.
    pub objects: Vec<SceneObject>,
}

/// What a fixed box of the scene is (the collision names of [`langgrasp_core::ArmFailure::Collision`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FixtureKind {
    /// The table (`"table"`).
    Table,
    /// A horizontal cabinet board (`"shelf"`).
    Shelf,
    /// A vertical cabinet board (`"wall"`).
    Wall,
}

impl FixtureKind {
    /// The collision name.
    pub fn as_str(&self) -> &'static str {
        match self {
            FixtureKind::Table => "table",
            FixtureKind::Shelf => "shelf",
            FixtureKind::Wall => "wall",
        }
    }
}

/// A fixed, axis-aligned box of the scene (table, shelf, wall).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fixture {
    /// What it is.
    pub kind: FixtureKind,
    /// Centre, world frame, metres.
    pub center: Point3<f32>,
    /// Half-extents, metres.
    pub half_extents: Vector3<f32>,
    /// sRGB colour.
    pub color: [u8; 3],
}

fn fixture(kind: FixtureKind, lo: [f32; 3], hi: [f32; 3], color: [u8; 3]) -> Fixture {
    let c = Point3::new(
        (lo[0] + hi[0]) * 0.5,
        (lo[1] + hi[1]) * 0.5,
        (lo[2] + hi[2]) * 0.5,
    );
    let h = Vector3::new(
        (hi[0] - lo[0]) * 0.5,
        (hi[1] - lo[1]) * 0.5,
        (hi[2] - lo[2]) * 0.5,
    );
    Fixture {
        kind,
        center: c,
        half_extents: h,
        color,
    }
}

/// The cabinet's outer footprint on the table: `((x_front, x_back),
/// half-width)`, boards included, metres.
pub(crate) fn cabinet_footprint_m() -> ((f32, f32), f32) {
    let (x0, x1) = CABINET_X_M;
    ((x0 - BOARD_M, x1 + BOARD_M), CABINET_HALF_WIDTH_M + BOARD_M)
}

/// The fixed boxes of a platform: the table, and for the cabinet its boards.
pub fn fixtures(kind: SceneKind) -> Vec<Fixture> {
    let mut f = vec![fixture(
        FixtureKind::Table,
        [-0.3, -0.8, -0.04],
        [0.9, 0.8, 0.0],
        [120, 96, 74],
    )];
    if kind == SceneKind::Cabinet {
        let (x1, w, t) = (CABINET_X_M.1, CABINET_HALF_WIDTH_M, BOARD_M);
        let col = [205, 200, 190];
        let ((xf, xb), _) = cabinet_footprint_m();
        for z in [0.0f32, 0.30, 0.60] {
            f.push(fixture(
                FixtureKind::Shelf,
                [xf, -w - t, z],
                [xb, w + t, z + t],
                col,
            ));
        }
        f.push(fixture(
            FixtureKind::Wall,
            [x1, -w - t, t],
            [xb, w + t, 0.60],
            col,
        ));
        f.push(fixture(
            FixtureKind::Wall,
            [xf, -w - t, t],
            [x1, -w, 0.60],
            col,
        ));
        f.push(fixture(
            FixtureKind::Wall,
            [xf, w, t],
            [x1, w + t, 0.60],
            col,
        ));
    }
    f
}

impl Scene {
    /// Generates a scene from a spec (see the module docs for the layouts).
    ///
    /// Errors: [`SimError::UnknownObject`] for a name outside the catalogue,
    /// [`SimError::TooManyItems`] above [`MAX_ITEMS`],
    /// [`SimError::InvalidSpec`] when `count` is smaller than the fixed list
    /// or zero, [`SimError::SceneDoesNotFit`] when the items cannot be placed
    /// without overlapping.
    pub fn generate(spec: &SceneSpec) -> Result<Scene, SimError> {
        let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
        let fixed: Vec<String> = spec.objects.clone().unwrap_or_default();
        for name in &fixed {
            if catalog::object(name).is_none() {
                return Err(SimError::UnknownObject { name: name.clone() });
            }
        }
        let count = match (spec.count, &spec.objects) {
            (Some(c), _) => c,
            (None, Some(o)) => o.len(),
            (None, None) => rng.random_range(DEFAULT_ITEM_RANGE.0..=DEFAULT_ITEM_RANGE.1),
        };
        if count > MAX_ITEMS || fixed.len() > MAX_ITEMS {
            return Err(SimError::TooManyItems {
                requested: count.max(fixed.len()),
                max: MAX_ITEMS,
            });
        }
        if count == 0 {
            return Err(SimError::InvalidSpec {
                reason: "a scene needs at least one item".into(),
            });
        }
        if count < fixed.len() {
            return Err(SimError::InvalidSpec {
                reason: format!(
                    "count {count} is smaller than the {} named objects",
                    fixed.len()
                ),
            });
        }
        let mut names = fixed.clone();
        let mut pool: Vec<&str> = catalog::object_names()
            .filter(|n| !fixed.iter().any(|f| f == n))
            .collect();
        pool.shuffle(&mut rng);
        let extra = count - names.len();
        if extra > pool.len() {
            return Err(SimError::TooManyItems {
                requested: count,
                max: names.len() + pool.len(),
            });
        }
        names.extend(pool[..extra].iter().map(|s| s.to_string()));
        let models: Vec<ObjectModel> = names
            .iter()
            .map(|n| ObjectModel::new(n))
            .collect::<Result<_, _>>()?;
        let poses = match spec.kind {
            SceneKind::Table => place_on_table(&models, &mut rng)?,
            SceneKind::Cabinet => place_in_cabinet(&models, &mut rng)?,
        };
        Ok(Scene {
            kind: spec.kind,
            seed: spec.seed,
            objects: names
                .into_iter()
                .zip(poses)
                .map(|(name, pose)| SceneObject { name, pose })
                .collect(),
        })
    }

    /// Checks a scene (e.g. one loaded from JSON or built by hand): known
    /// names, at most [`MAX_ITEMS`], finite poses, no two items and no item
    /// and fixture interpenetrating by more than 1 mm.
    pub fn validate(&self) -> Result<(), SimError> {
        if self.objects.len() > MAX_ITEMS {
            return Err(SimError::TooManyItems {
                requested: self.objects.len(),
                max: MAX_ITEMS,
            });
        }
        let models: Vec<ObjectModel> = self
            .objects
            .iter()
            .map(|o| ObjectModel::new(&o.name))
            .collect::<Result<_, _>>()?;
        for o in &self.objects {
            if !convert::iso_is_finite(&o.pose) {
                return Err(SimError::InvalidScene {
                    reason: format!("the pose of '{}' is not finite", o.name),
                });
            }
        }
        if let Some((a, b, d)) = self.deepest_overlap(&models)
            && d > 0.001
        {
            {
                return Err(SimError::InvalidScene {
                    reason: format!("{a} and {b} interpenetrate by {:.1} mm", d * 1000.0),
                });
            }
        }
        Ok(())
    }

    /// The deepest interpenetration between two items or an item and a
    /// fixture: `(name, name, depth_m)`, `None` when nothing touches.
    fn deepest_overlap(&self, models: &[ObjectModel]) -> Option<(String, String, f32)> {
        let mut worst: Option<(String, String, f32)> = None;
        let mut consider = |a: &str, b: &str, d: f32| {
            if d > 0.0 && worst.as_ref().is_none_or(|w| d > w.2) {
                worst = Some((a.to_string(), b.to_string(), d));
            }
        };
        for i in 0..models.len() {
            let pi = convert::pose(&self.objects[i].pose);
            for j in (i + 1)..models.len() {
                let pj = convert::pose(&self.objects[j].pose);
                if let Some(d) = penetration(&pi, &models[i], &pj, &models[j]) {
                    consider(&self.objects[i].name, &self.objects[j].name, d);
                }
            }
            for f in fixtures(self.kind) {
                let shape = parry3d::shape::Cuboid::new(convert::vec(&f.half_extents));
                let fp = parry3d::math::Pose::from_translation(convert::pt(&f.center));
                if let Ok(Some(c)) =
                    parry3d::query::contact(&pi, &*models[i].compound, &fp, &shape, 0.0)
                {
                    consider(&self.objects[i].name, f.kind.as_str(), -c.dist);
                }
            }
        }
        worst
    }

    /// The smallest distance between any two items (negative when they
    /// interpenetrate), `None` for fewer than two items.
    pub fn min_item_gap_m(&self) -> Result<Option<f32>, SimError> {
        let models: Vec<ObjectModel> = self
            .objects
            .iter()
            .map(|o| ObjectModel::new(&o.name))
            .collect::<Result<_, _>>()?;
        let mut best: Option<f32> = None;
        for i in 0..models.len() {
            for j in (i + 1)..models.len() {
                let pi = convert::pose(&self.objects[i].pose);
                let pj = convert::pose(&self.objects[j].pose);
                let d = match penetration(&pi, &models[i], &pj, &models[j]) {
                    Some(p) => -p,
                    None => parry3d::query::distance(
                        &pi,
                        &*models[i].compound,
                        &pj,
                        &*models[j].compound,
                    )
                    .map(|d| d.distance)
                    .unwrap_or(f32::INFINITY),
                };
                best = Some(best.map_or(d, |b: f32| b.min(d)));
            }
        }
        Ok(best)
    }

    /// The canonical names of the items, in instance order.
    pub fn object_names(&self) -> Vec<String> {
        self.objects.iter().map(|o| o.name.clone()).collect()
    }

    /// The scene as JSON.
    pub fn to_json(&self) -> Result<String, SimError> {
        serde_json::to_string_pretty(self).map_err(|e| SimError::Json {
            reason: e.to_string(),
        })
    }
    /// Parses and validates a scene.
    pub fn from_json(text: &str) -> Result<Scene, SimError> {
        let scene: Scene = serde_json::from_str(text).map_err(|e| SimError::Json {
            reason: e.to_string(),
        })?;
        scene.validate()?;
        Ok(scene)
    }
    /// Writes the scene JSON file.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), SimError> {
        let path = path.as_ref();
        std::fs::write(path, self.to_json()?).map_err(|e| io_err(path, e))
    }
    /// Reads and validates a scene JSON file.
    pub fn load(path: impl AsRef<Path>) -> Result<Scene, SimError> {
        let path = path.as_ref();
        Scene::from_json(&std::fs::read_to_string(path).map_err(|e| io_err(path, e))?)
    }
}

/// Penetration depth of two posed models (`None` when apart).
fn penetration(
    pa: &parry3d::math::Pose,
    a: &ObjectModel,
    pb: &parry3d::math::Pose,
    b: &ObjectModel,
) -> Option<f32> {
    match parry3d::query::contact(pa, &*a.compound, pb, &*b.compound, 0.0) {
        Ok(Some(c)) if c.dist < 0.0 => Some(-c.dist),
        _ => None,
    }
}

/// Whether two posed models are at least `gap` apart.
fn apart(
    pa: &Isometry3<f32>,
    a: &ObjectModel,
    pb: &Isometry3<f32>,
    b: &ObjectModel,
    gap: f32,
) -> bool {
    let (alo, ahi) = a.aabb_m(pa);
    let (blo, bhi) = b.aabb_m(pb);
    if (0..3).any(|i| alo[i] > bhi[i] + gap || blo[i] > ahi[i] + gap) {
        return true;
    }
    let (qa, qb) = (convert::pose(pa), convert::pose(pb));
    match parry3d::query::distance(&qa, &*a.compound, &qb, &*b.compound) {
        Ok(d) => d.distance >= gap,
        Err(_) => false,
    }
}

fn posed(
    x: f32,
    y: f32,
    z_support: f32,
    yaw: f32,
    rest: &UnitQuaternion<f32>,
    m: &ObjectModel,
) -> Isometry3<f32> {
    let rot = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw) * rest;
    let h = rest_height(m, &rot);
    Isometry3::from_parts(Translation3::new(x, y, z_support + h), rot)
}

/// Largest footprint first, so big items find room.
fn placement_order(models: &[ObjectModel]) -> Vec<usize> {
    let mut order: Vec<usize> = (0..models.len()).collect();
    let area = |m: &ObjectModel| {
        let (lo, hi) = m.aabb_m(&Isometry3::identity());
        (hi.x - lo.x) * (hi.y - lo.y)
    };
    order.sort_by(|&a, &b| area(&models[b]).total_cmp(&area(&models[a])));
    order
}

fn place_on_table(
    models: &[ObjectModel],
    rng: &mut ChaCha8Rng,
) -> Result<Vec<Isometry3<f32>>, SimError> {
    let mut poses: Vec<Option<Isometry3<f32>>> = vec![None; models.len()];
    let ([xmin, xmax], ymax) = TABLE_REGION_M;
    for (placed, &i) in placement_order(models).iter().enumerate() {
        let m = &models[i];
        let mut found = None;
        for _ in 0..600 {
            let rests = m.rest_orientations();
            let rest = if rests.len() > 1 && rng.random_bool(0.35) {
                rests[rng.random_range(1..rests.len())]
            } else {
                rests[0]
            };
            let yaw = rng.random_range(0.0..std::f32::consts::TAU);
            let x = rng.random_range(xmin..xmax);
            let y = rng.random_range(-ymax..ymax);
            let pose = posed(x, y, 0.0, yaw, &rest, m);
            let (lo, hi) = m.aabb_m(&pose);
            if lo.x < xmin || hi.x > xmax || lo.y < -ymax || hi.y > ymax {
                continue;
            }
            let ok = poses
                .iter()
                .enumerate()
                .filter_map(|(j, p)| p.map(|p| (j, p)))
                .all(|(j, p)| apart(&pose, m, &p, &models[j], TABLE_CLEARANCE_M));
            if ok {
                found = Some(pose);
                break;
            }
        }
        match found {
            Some(p) => poses[i] = Some(p),
            None => {
                return Err(SimError::SceneDoesNotFit {
                    requested: models.len(),
                    placed,
                    kind: "table",
                });
            }
        }
    }
    Ok(poses.into_iter().flatten().collect())
}

fn place_in_cabinet(
    models: &[ObjectModel],
    rng: &mut ChaCha8Rng,
) -> Result<Vec<Isometry3<f32>>, SimError> {
    let (x_front, x_back) = CABINET_X_M;
    let w = CABINET_HALF_WIDTH_M;
    let c = CABINET_CLEARANCE_M;
    let mut poses: Vec<Option<Isometry3<f32>>> = vec![None; models.len()];
    // bounds of the placed items, for "next to" candidates
    let mut boxes: Vec<(Point3<f32>, Point3<f32>)> = Vec::new();
    for (placed, &i) in placement_order(models).iter().enumerate() {
        let m = &models[i];
        let mut found = None;
        for attempt in 0..800 {
            // Mostly quarter-turn yaws (things on a shelf stand square), a little jitter.
            let quarter = rng.random_range(0..4) as f32 * std::f32::consts::FRAC_PI_2;
            let yaw = quarter + rng.random_range(-0.12..0.12);
            let probe = posed(
                0.0,
                0.0,
                CABINET_SHELF_Z_M,
                yaw,
                &m.rest_orientations()[0],
                m,
            );
            let (lo, hi) = m.aabb_m(&probe);
            let mut g = || rng.random_range(c + 0.001..0.03);
            // x: against the back wall, or in front of / beside a placed item.
            let anchor = if boxes.is_empty() || attempt % 3 == 0 {
                None
            } else {
                Some(boxes[attempt % boxes.len()])
            };
            let (dx, dy) = match anchor {
                None => {
                    let dx = x_back - g() - hi.x;
                    let dy = if attempt % 2 == 0 {
                        -w + g() - lo.y
                    } else {
                        w - g() - hi.y
                    };
                    (dx, dy)
                }
                Some((alo, ahi)) => match attempt % 4 {
                    0 => (x_back - g() - hi.x, ahi.y + g() - lo.y),
                    1 => (x_back - g() - hi.x, alo.y - g() - hi.y),
                    2 => (alo.x - g() - hi.x, ahi.y - hi.y),
                    _ => (alo.x - g() - hi.x, alo.y - lo.y),
                },
            };
            if lo.x + dx < x_front + c
                || hi.x + dx > x_back - c
                || lo.y + dy < -w + c
                || hi.y + dy > w - c
            {
                continue;
            }
            let pose = Isometry3::from_parts(
                Translation3::new(dx, dy, probe.translation.vector.z),
                probe.rotation,
            );
            let ok = poses
                .iter()
                .enumerate()
                .filter_map(|(j, p)| p.map(|p| (j, p)))
                .all(|(j, p)| apart(&pose, m, &p, &models[j], c));
            if ok {
                found = Some(pose);
                break;
            }
        }
        match found {
            Some(pose) => {
                boxes.push(m.aabb_m(&pose));
                poses[i] = Some(pose);
            }
            None => {
                return Err(SimError::SceneDoesNotFit {
                    requested: models.len(),
                    placed,
                    kind: "cabinet",
                });
            }
        }
    }
    Ok(poses.into_iter().flatten().collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scenes_are_reproducible_and_clear() {
        for kind in [SceneKind::Table, SceneKind::Cabinet] {
            for seed in 0..6 {
                let spec = SceneSpec::new(kind, seed);
                let a = Scene::generate(&spec).unwrap();
                let b = Scene::generate(&spec).unwrap();
                assert_eq!(a, b, "seed {seed} reproducible");
                let n = a.objects.len();
                assert!((5..=8).contains(&n), "{n} items");
                let gap = a.min_item_gap_m().unwrap().unwrap();
                let want = if kind == SceneKind::Table {
                    TABLE_CLEARANCE_M
                } else {
                    CABINET_CLEARANCE_M
                };
                assert!(gap >= want - 1e-4, "{kind:?} seed {seed}: gap {gap}");
                a.validate().unwrap();
                for o in &a.objects {
                    let m = ObjectModel::new(&o.name).unwrap();
                    let (lo, hi) = m.aabb_m(&o.pose);
                    match kind {
                        SceneKind::Table => {
                            assert!(lo.z.abs() < 1e-4, "{} rests on the table", o.name);
                            assert!(lo.x >= 0.0 && hi.x < 0.5 && lo.y > -0.5 && hi.y < 0.5);
                        }
                        SceneKind::Cabinet => {
                            assert!(
                                (lo.z - CABINET_SHELF_Z_M).abs() < 1e-4,
                                "{} on the shelf",
                                o.name
                            );
                            assert!(lo.x >= CABINET_X_M.0 && hi.x <= CABINET_X_M.1);
                            assert!(lo.y >= -CABINET_HALF_WIDTH_M && hi.y <= CABINET_HALF_WIDTH_M);
                            assert!(hi.z < 0.30, "{} fits under the middle shelf", o.name);
                        }
                    }
                }
            }
            let a = Scene::generate(&SceneSpec::new(kind, 1)).unwrap();
            let b = Scene::generate(&SceneSpec::new(kind, 2)).unwrap();
            assert_ne!(a, b, "different seeds, different scenes");
        }
    }

    #[test]
    fn cabinet_items_are_close_to_walls_and_each_other() {
        let s = Scene::generate(&SceneSpec::new(SceneKind::Cabinet, 3)).unwrap();
        let mut near_back = 0;
        let mut near_side = 0;
        for o in &s.objects {
            let (lo, hi) = ObjectModel::new(&o.name).unwrap().aabb_m(&o.pose);
            if CABINET_X_M.1 - hi.x < 0.035 {
                near_back += 1;
            }
            if lo.y + CABINET_HALF_WIDTH_M < 0.035 || CABINET_HALF_WIDTH_M - hi.y < 0.05 {
                near_side += 1;
            }
        }
        assert!(near_back >= 2, "{near_back} items against the back wall");
        assert!(near_side >= 1);
        assert!(s.min_item_gap_m().unwrap().unwrap() < 0.04);
    }

    #[test]
    fn fixed_items_bad_names_and_impossible_scenes() {
        let spec = SceneSpec::with_objects(SceneKind::Table, 7, ["mug", "hammer", "apple"]);
        let s = Scene::generate(&spec).unwrap();
        assert_eq!(s.object_names(), ["mug", "hammer", "apple"]);
        let spec = SceneSpec {
            count: Some(6),
            ..spec
        };
        let s = Scene::generate(&spec).unwrap();
        assert_eq!(s.objects.len(), 6);
        assert_eq!(&s.object_names()[..3], ["mug", "hammer", "apple"]);
        let bad = SceneSpec::with_objects(SceneKind::Table, 0, ["mug", "wrench"]);
        assert!(
            matches!(Scene::generate(&bad), Err(SimError::UnknownObject { name }) if name == "wrench")
        );
        let many = SceneSpec {
            count: Some(40),
            ..SceneSpec::new(SceneKind::Table, 0)
        };
        assert!(matches!(
            Scene::generate(&many),
            Err(SimError::TooManyItems { .. })
        ));
        let small = SceneSpec {
            count: Some(1),
            ..SceneSpec::with_objects(SceneKind::Table, 0, ["mug", "cup"])
        };
        assert!(matches!(
            Scene::generate(&small),
            Err(SimError::InvalidSpec { .. })
        ));
        // twelve baskets do not fit on the table, nor in the cabinet
        for kind in [SceneKind::Table, SceneKind::Cabinet] {
            let full = SceneSpec::with_objects(kind, 0, vec!["basket"; 12]);
            assert!(
                matches!(
                    Scene::generate(&full),
                    Err(SimError::SceneDoesNotFit { .. })
                ),
                "{kind:?}"
            );
        }
    }

    #[test]
    fn json_round_trip_and_invalid_scenes_refused() {
        let s = Scene::generate(&SceneSpec::new(SceneKind::Cabinet, 11)).unwrap();
        let back = Scene::from_json(&s.to_json().unwrap()).unwrap();
        assert_eq!(s, back);
        let mut overlapping = s.clone();
        overlapping.objects[1].pose = overlapping.objects[0].pose;
        assert!(matches!(
            overlapping.validate(),
            Err(SimError::InvalidScene { .. })
        ));
        let mut nan = s.clone();
        nan.objects[0].pose.translation.vector.x = f32::NAN;
        assert!(matches!(nan.validate(), Err(SimError::InvalidScene { .. })));
        let mut sunk = s;
        sunk.objects[0].pose.translation.vector.z -= 0.02;
        assert!(
            matches!(sunk.validate(), Err(SimError::InvalidScene { .. })),
            "into the shelf"
        );
        assert!(matches!(
            Scene::from_json("{\"kind\":\"table\"}"),
            Err(SimError::Json { .. })
        ));
    }
}
