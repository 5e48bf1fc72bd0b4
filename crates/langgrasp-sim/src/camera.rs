//! A ray-cast RGB-D camera with ground-truth labels and a stereo noise model.
//!
//! Every pixel `(u, v)` casts one ray from the optical centre along
//! `d = R · ((u − cx)/fx, (v − cy)/fy, 1)` (rows in parallel with rayon)
//! against one BVH of every piece of the scene (parry's [`Compound`]
//! ray cast). A hit at distance `t` along the unit ray has optical depth
//! `z = t · d̂_z` (camera frame), which is what a depth camera reports.
//! Colour is the piece colour shaded with a Lambertian key light
//! (`0.35 + 0.65 · max(0, n·l)`).
//!
//! # Noise model ([`NoiseModel`], a D455-like active stereo camera)
//!
//! - **Depth noise** growing with `z²`: `σ_z = z² · σ_d / (f_x · b)`,
//!   the stereo error for a disparity error `σ_d` (sub-pixel accuracy, 0.08 px)
//!   and baseline `b` (95 mm).
//! - **Shadows**: pixels the second imager (at `+b` along the camera's `x`)
//!   cannot see read 0. Along each row (rectified stereo), pixel `u` maps to
//!   `u' = u − f_x b / z` in the second image and is occluded when some pixel
//!   to its right maps to `u'' ≤ u' − ½`; this gives the band of missing depth
//!   left of every foreground edge of width `f_x b (1/z_f − 1/z_b)`.
//! - **Edge dropouts**: a pixel whose 4-neighbours differ in depth by more
//!   than `edge_jump` · z loses its reading with probability `edge_dropout`.
//! - **Holes**: a few discs of missing depth (specular spots, texture-less patches).
//! - **Range**: readings closer than `min_range_m` or beyond `max_range_m` are 0.
//!
//! The noise is seeded: the `n`-th capture of a camera draws from
//! `ChaCha8(seed, n, row)`, so a sequence of captures is reproducible.
//!
//! [`Compound`]: parry3d::shape::Compound

use crate::convert;
use crate::error::{SimError, io_err};
use crate::world::SimWorld;
use langgrasp_core::camera::save_rgb_png;
use langgrasp_core::labels::GroundTruth;
use langgrasp_core::{
    CameraInfo, CameraIntrinsics, DepthImage, FrameSource, RgbImage, RgbdFrame, SceneKind,
};
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use parry3d::query::Ray;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};

/// The depth camera's noise model (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoiseModel {
    /// Seed of the noise.
    pub seed: u64,
    /// Sub-pixel disparity error `σ_d`, pixels.
    pub disparity_sigma_px: f32,
    /// Stereo baseline `b`, metres.
    pub baseline_m: f32,
    /// Drop readings the second imager cannot see.
    pub shadows: bool,
    /// Probability of losing a reading at a depth edge.
    pub edge_dropout: f32,
    /// Relative depth jump that counts as an edge.
    pub edge_jump: f32,
    /// Number of holes per frame.
    pub holes: u32,
    /// Largest hole radius, as a fraction of the image width.
    pub max_hole_radius: f32,
    /// Closest reading, metres.
    pub min_range_m: f32,
    /// Farthest reading, metres.
    pub max_range_m: f32,
}

impl Default for NoiseModel {
    /// D455-like: σ_d = 0.08 px, b = 95 mm, shadows on, 50 % dropouts at
    /// 3 % jumps, 3 holes up to 1 % of the width, range 0.2–6 m.
    fn default() -> Self {
        NoiseModel {
            seed: 0,
            disparity_sigma_px: 0.08,
            baseline_m: 0.095,
            shadows: true,
            edge_dropout: 0.5,
            edge_jump: 0.03,
            holes: 3,
            max_hole_radius: 0.01,
            min_range_m: 0.2,
            max_range_m: 6.0,
        }
    }
}

impl NoiseModel {
    /// The depth noise standard deviation at depth `z_m`: `z² σ_d / (f_x b)`.
    pub fn sigma_m(&self, z_m: f32, fx: f32) -> f32 {
        z_m * z_m * self.disparity_sigma_px / (fx * self.baseline_m)
    }
}

/// An exact render: metric depth and labels before any noise.
#[derive(Debug, Clone)]
pub struct Render {
    /// Colour image.
    pub rgb: RgbImage,
    /// Optical depth per pixel, metres; 0 where the ray hits nothing.
    pub depth_m: Vec<f32>,
    /// Ground-truth labels.
    pub ground_truth: GroundTruth,
}

/// A simulated RGB-D camera looking at a [`SimWorld`]; implements
/// [`FrameSource`] (each capture renders the world as it is now).
#[derive(Debug)]
pub struct SimCamera {
    world: Arc<SimWorld>,
    intrinsics: CameraIntrinsics,
    camera_to_world: Isometry3<f32>,
    noise: Option<NoiseModel>,
    captures: AtomicU64,
}

/// The camera-to-world pose of a camera at `eye` looking at `target`, with
/// world `+z` up in the image (or world `+x` when looking straight down).
/// Optical frame: `x` right, `y` down, `z` forward.
pub fn look_at(eye: Point3<f32>, target: Point3<f32>) -> Result<Isometry3<f32>, SimError> {
    let z = (target - eye)
        .try_normalize(1e-6)
        .ok_or_else(|| SimError::InvalidCamera {
            reason: "eye and target coincide or are not finite".into(),
        })?;
    let up = if z.z.abs() > 0.999 {
        Vector3::x()
    } else {
        Vector3::z()
    };
    let y = -(up - z * up.dot(&z)).normalize();
    let x = y.cross(&z);
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(
        Matrix3::from_columns(&[x, y, z]),
    ));
    let iso = Isometry3::from_parts(Translation3::from(eye.coords), rot);
    if !convert::iso_is_finite(&iso) {
        return Err(SimError::InvalidCamera {
            reason: "non-finite pose".into(),
        });
    }
    Ok(iso)
}

/// The default camera pose of a platform: a wrist camera 0.62 m above the
/// table looking down at the items (tilted 22° toward `+x`), or a camera in
/// front of the cabinet looking into its lower compartment.
pub fn default_camera_pose(kind: SceneKind) -> Isometry3<f32> {
    let (eye, target) = match kind {
        SceneKind::Table => (Point3::new(0.02, 0.0, 0.62), Point3::new(0.27, 0.0, 0.0)),
        SceneKind::Cabinet => (Point3::new(-0.08, 0.0, 0.36), Point3::new(0.40, 0.0, 0.10)),
    };
    look_at(eye, target).unwrap_or_else(|_| Isometry3::identity())
}

fn mix(a: u64, b: u64, c: u64) -> u64 {
    // splitmix64 of a combination: independent streams per (seed, capture, row)
    let mut z = a ^ b.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ c.wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn gaussian(rng: &mut ChaCha8Rng) -> f32 {
    // Box–Muller
    let u1: f32 = rng.random_range(f32::EPSILON..1.0);
    let u2: f32 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos()
}

impl SimCamera {
    /// A D455 camera at 1280×720 at the platform's default pose, noise on (seed 0).
    pub fn new(world: Arc<SimWorld>) -> Self {
        let pose = default_camera_pose(world.kind());
        SimCamera {
            world,
            intrinsics: CameraIntrinsics::realsense_d455_1280x720(),
            camera_to_world: pose,
            noise: Some(NoiseModel::default()),
            captures: AtomicU64::new(0),
        }
    }

    /// Uses these intrinsics (validated).
    pub fn with_intrinsics(mut self, k: CameraIntrinsics) -> Result<Self, SimError> {
        k.validate()?;
        self.intrinsics = k;
        Ok(self)
    }

    /// The D455 intrinsics scaled to `width × height` (same field of view):
    /// `f' = f · width/1280`, `c' = (c + ½) · s − ½`.
    pub fn with_resolution(self, width: u32, height: u32) -> Result<Self, SimError> {
        let d = CameraIntrinsics::realsense_d455_1280x720();
        let (sx, sy) = (f64::from(width) / 1280.0, f64::from(height) / 720.0);
        let k = CameraIntrinsics::new(
            width,
            height,
            d.fx * sx,
            d.fy * sy,
            (d.cx + 0.5) * sx - 0.5,
            (d.cy + 0.5) * sy - 0.5,
        )?;
        self.with_intrinsics(k)
    }

    /// Moves the camera (camera-to-world pose, optical frame).
    pub fn with_pose(mut self, camera_to_world: Isometry3<f32>) -> Result<Self, SimError> {
        if !convert::iso_is_finite(&camera_to_world) {
            return Err(SimError::InvalidCamera {
                reason: "non-finite camera pose".into(),
            });
        }
        self.camera_to_world = camera_to_world;
        Ok(self)
    }

    /// Sets (or, with `None`, switches off) the noise model.
    pub fn with_noise(mut self, noise: Option<NoiseModel>) -> Self {
        self.noise = noise;
        self
    }

    /// The intrinsics.
    pub fn intrinsics(&self) -> CameraIntrinsics {
        self.intrinsics
    }
    /// The camera-to-world pose.
    pub fn camera_to_world(&self) -> Isometry3<f32> {
        self.camera_to_world
    }
    /// The noise model, if on.
    pub fn noise(&self) -> Option<NoiseModel> {
        self.noise
    }
    /// The world it looks at.
    pub fn world(&self) -> &Arc<SimWorld> {
        &self.world
    }

    /// Renders the world as it is now, exactly (no noise).
    /// [`SimError::NothingInView`] when no ray hits anything.
    pub fn render(&self) -> Result<Render, SimError> {
        let geo = self.world.geometry();
        let k = self.intrinsics;
        let (w, h) = (k.width as usize, k.height as usize);
        let rot = self.camera_to_world.rotation;
        let origin = convert::vec(&self.camera_to_world.translation.vector);
        let light = Vector3::new(-0.3, 0.25, 1.0).normalize();
        let (fx, fy, cx, cy) = (k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32);
        let n = w * h;
        let mut depth_m = vec![0.0f32; n];
        let mut inst = vec![0u16; n];
        let mut part = vec![0u16; n];
        let mut rgb = vec![0u8; n * 3];
        let max_t = 20.0f32;
        let index = crate::raycast::ScreenIndex::new(
            &geo.all,
            |p| convert::vec(&rot.inverse_transform_vector(&(convert::na_vec(p - origin)))),
            origin,
            (fx, fy, cx, cy),
            (w, h),
            max_t,
        );
        depth_m
            .par_chunks_mut(w)
            .zip(inst.par_chunks_mut(w))
            .zip(part.par_chunks_mut(w))
            .zip(rgb.par_chunks_mut(w * 3))
            .enumerate()
            .for_each(|(v, (((drow, irow), prow), crow))| {
                let yc = (v as f32 - cy) / fy;
                for u in 0..w {
                    let dc = Vector3::new((u as f32 - cx) / fx, yc, 1.0);
                    let inv_len = 1.0 / dc.norm();
                    let dw = rot * (dc * inv_len);
                    let ray = Ray::new(origin, convert::vec(&dw));
                    let hit = index.cast(&geo.all, u, v, &ray, max_t);
                    let (c, d, i, p) = match hit {
                        Some((sub, toi, normal)) => {
                            let info = geo.pieces.get(sub as usize).copied();
                            let nrm = convert::na_vec(normal);
                            let lambert = nrm.dot(&light).max(0.0);
                            let shade = 0.35 + 0.65 * lambert;
                            let col = info.map_or([128, 128, 128], |i| i.color);
                            let c = col.map(|x| (f32::from(x) * shade).min(255.0) as u8);
                            (
                                c,
                                toi * inv_len,
                                info.map_or(0, |i| i.instance_id),
                                info.map_or(0, |i| i.part_id),
                            )
                        }
                        None => ([40, 40, 46], 0.0, 0, 0),
                    };
                    drow[u] = d;
                    irow[u] = i;
                    prow[u] = p;
                    crow[3 * u..3 * u + 3].copy_from_slice(&c);
                }
            });
        if depth_m.iter().all(|&d| d <= 0.0) {
            return Err(SimError::NothingInView);
        }
        let rgb =
            RgbImage::from_raw(k.width, k.height, rgb).ok_or_else(|| SimError::InvalidCamera {
                reason: "image buffer size".into(),
            })?;
        Ok(Render {
            rgb,
            depth_m,
            ground_truth: GroundTruth {
                width: k.width,
                height: k.height,
                instance_ids: inst,
                part_ids: part,
                instances: geo.instances.clone(),
                parts: geo.parts.clone(),
            },
        })
    }

    /// Applies the noise model to metric depth in place (`capture` is the
    /// capture index that seeds the draw).
    pub fn apply_noise(&self, noise: &NoiseModel, depth_m: &mut [f32], capture: u64) {
        let k = self.intrinsics;
        let (w, h) = (k.width as usize, k.height as usize);
        if depth_m.len() != w * h {
            return;
        }
        let fx = k.fx as f32;
        let fb = fx * noise.baseline_m;
        let exact = depth_m.to_vec();
        depth_m.par_chunks_mut(w).enumerate().for_each(|(v, row)| {
            let mut rng = ChaCha8Rng::seed_from_u64(mix(noise.seed, capture, v as u64));
            let src = &exact[v * w..(v + 1) * w];
            // stereo shadow: scan right to left keeping the least second-image column
            let mut shadow = vec![false; w];
            if noise.shadows {
                let mut min_right = f32::INFINITY;
                for u in (0..w).rev() {
                    let z = src[u];
                    if z <= 0.0 {
                        continue;
                    }
                    let u2 = u as f32 - fb / z;
                    if min_right <= u2 - 0.5 {
                        shadow[u] = true;
                    }
                    min_right = min_right.min(u2);
                }
            }
            for u in 0..w {
                let z = src[u];
                if z <= 0.0 || shadow[u] || z < noise.min_range_m || z > noise.max_range_m {
                    row[u] = 0.0;
                    continue;
                }
                let jump = noise.edge_jump * z;
                let mut edge = false;
                for (du, dv) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)] {
                    let (uu, vv) = (u as i64 + du, v as i64 + dv);
                    if uu < 0 || vv < 0 || uu >= w as i64 || vv >= h as i64 {
                        continue;
                    }
                    let zn = exact[vv as usize * w + uu as usize];
                    if zn <= 0.0 || (zn - z).abs() > jump {
                        edge = true;
                        break;
                    }
                }
                if edge && rng.random::<f32>() < noise.edge_dropout {
                    row[u] = 0.0;
                    continue;
                }
                row[u] = z + gaussian(&mut rng) * noise.sigma_m(z, fx);
            }
        });
        // holes
        let mut rng = ChaCha8Rng::seed_from_u64(mix(noise.seed, capture, u64::MAX));
        let rmax = (noise.max_hole_radius * w as f32).max(1.0);
        for _ in 0..noise.holes {
            let (hu, hv) = (
                rng.random_range(0.0..w as f32),
                rng.random_range(0.0..h as f32),
            );
            let r = rng.random_range(0.3 * rmax..=rmax);
            let (u0, u1) = ((hu - r).max(0.0) as usize, ((hu + r) as usize).min(w - 1));
            let (v0, v1) = ((hv - r).max(0.0) as usize, ((hv + r) as usize).min(h - 1));
            for v in v0..=v1 {
                for u in u0..=u1 {
                    let (du, dv) = (u as f32 - hu, v as f32 - hv);
                    if du * du + dv * dv <= r * r {
                        depth_m[v * w + u] = 0.0;
                    }
                }
            }
        }
    }

    /// Renders, adds noise (when on) and quantises to millimetres: a frame
    /// with `camera_to_world` and ground truth attached.
    pub fn capture_frame(&self) -> Result<RgbdFrame, SimError> {
        let n = self.captures.fetch_add(1, Ordering::Relaxed);
        let Render {
            rgb,
            mut depth_m,
            ground_truth,
        } = self.render()?;
        if let Some(noise) = &self.noise {
            self.apply_noise(noise, &mut depth_m, n);
        }
        let k = self.intrinsics;
        let depth = DepthImage::from_metres(k.width, k.height, &depth_m, 0.001)?;
        let frame =
            RgbdFrame::new(rgb, depth, k, self.camera_to_world)?.with_ground_truth(ground_truth)?;
        Ok(frame)
    }
}

impl FrameSource for SimCamera {
    fn capture(&self) -> langgrasp_core::Result<RgbdFrame> {
        self.capture_frame().map_err(Into::into)
    }
}

/// The files [`save_frame`] writes.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FrameFiles {
    /// 8-bit RGB PNG.
    pub rgb: PathBuf,
    /// 16-bit depth PNG, millimetres.
    pub depth: PathBuf,
    /// Intrinsics JSON (`CameraInfo`, with `depth_scale`).
    pub intrinsics: PathBuf,
    /// Camera-to-world pose JSON (nalgebra `Isometry3` serde form).
    pub pose: PathBuf,
    /// 16-bit instance-id PNG (0 = background), when the frame has ground truth.
    pub instances: Option<PathBuf>,
    /// 16-bit part-id PNG, when the frame has ground truth.
    pub parts: Option<PathBuf>,
    /// Label lists JSON (`GroundTruth` without the pixel maps).
    pub labels: Option<PathBuf>,
}

fn save_u16_png(path: &Path, w: u32, h: u32, data: &[u16]) -> Result<(), SimError> {
    let d = DepthImage::new(w, h, data.to_vec(), 1.0)?;
    d.save_png(path)?;
    Ok(())
}

/// Writes a frame as a real camera recording would be stored:
/// `{stem}_rgb.png`, `{stem}_depth.png` (u16 mm), `{stem}_intrinsics.json`,
/// `{stem}_pose.json`, and with ground truth `{stem}_instances.png`,
/// `{stem}_parts.png` and `{stem}_labels.json`.
pub fn save_frame(
    frame: &RgbdFrame,
    dir: impl AsRef<Path>,
    stem: &str,
) -> Result<FrameFiles, SimError> {
    let dir = dir.as_ref();
    std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
    let p = |s: &str| dir.join(format!("{stem}_{s}"));
    let files = FrameFiles {
        rgb: p("rgb.png"),
        depth: p("depth.png"),
        intrinsics: p("intrinsics.json"),
        pose: p("pose.json"),
        instances: frame.ground_truth.as_ref().map(|_| p("instances.png")),
        parts: frame.ground_truth.as_ref().map(|_| p("parts.png")),
        labels: frame.ground_truth.as_ref().map(|_| p("labels.json")),
    };
    save_rgb_png(&frame.rgb, &files.rgb)?;
    frame.depth.save_png(&files.depth)?;
    CameraInfo {
        intrinsics: frame.intrinsics,
        depth_scale: frame.depth.scale_m_per_unit(),
    }
    .save(&files.intrinsics)?;
    let pose =
        serde_json::to_string_pretty(&frame.camera_to_world).map_err(|e| SimError::Json {
            reason: e.to_string(),
        })?;
    std::fs::write(&files.pose, pose).map_err(|e| io_err(&files.pose, e))?;
    if let (Some(gt), Some(ip), Some(pp), Some(lp)) = (
        &frame.ground_truth,
        &files.instances,
        &files.parts,
        &files.labels,
    ) {
        save_u16_png(ip, gt.width, gt.height, &gt.instance_ids)?;
        save_u16_png(pp, gt.width, gt.height, &gt.part_ids)?;
        let labels = serde_json::json!({ "instances": gt.instances, "parts": gt.parts });
        let text = serde_json::to_string_pretty(&labels).map_err(|e| SimError::Json {
            reason: e.to_string(),
        })?;
        std::fs::write(lp, text).map_err(|e| io_err(lp, e))?;
    }
    Ok(files)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::SceneSpec;
    use crate::raycast::{ScreenIndex, cast_compound};

    /// The screen-space index gives, pixel for pixel, the hit of parry's BVH
    /// cast over all pieces: same hits and distances, and the same piece
    /// except where two pieces' faces coincide (equal `t`, the BVH's
    /// traversal order then decides).
    #[test]
    fn screen_index_matches_bvh_cast() {
        for (kind, seed) in [(SceneKind::Table, 42), (SceneKind::Cabinet, 3)] {
            let world = Arc::new(SimWorld::from_spec(&SceneSpec::new(kind, seed)).expect("scene"));
            let base = SimCamera::new(world.clone())
                .with_resolution(320, 180)
                .expect("resolution");
            let tilted =
                look_at(Point3::new(-0.3, 0.5, 0.5), Point3::new(0.3, 0.0, 0.05)).expect("pose");
            for cam in [
                base,
                SimCamera::new(world.clone())
                    .with_resolution(200, 150)
                    .expect("resolution")
                    .with_pose(tilted)
                    .expect("pose"),
            ] {
                let geo = world.geometry();
                let k = cam.intrinsics();
                let (w, h) = (k.width as usize, k.height as usize);
                let rot = cam.camera_to_world().rotation;
                let origin = convert::vec(&cam.camera_to_world().translation.vector);
                let (fx, fy, cx, cy) = (k.fx as f32, k.fy as f32, k.cx as f32, k.cy as f32);
                let index = ScreenIndex::new(
                    &geo.all,
                    |p| convert::vec(&rot.inverse_transform_vector(&convert::na_vec(p - origin))),
                    origin,
                    (fx, fy, cx, cy),
                    (w, h),
                    20.0,
                );
                let (mut hits, mut ties) = (0usize, 0usize);
                for v in 0..h {
                    for u in 0..w {
                        let dc = Vector3::new((u as f32 - cx) / fx, (v as f32 - cy) / fy, 1.0);
                        let dw = rot * dc.normalize();
                        let ray = Ray::new(origin, convert::vec(&dw));
                        let a = cast_compound(&geo.all, None, &ray, 20.0);
                        let b = index.cast(&geo.all, u, v, &ray, 20.0);
                        match (a, b) {
                            (None, None) => {}
                            (Some((pa, ta, na)), Some((pb, tb, nb))) => {
                                hits += 1;
                                assert!((ta - tb).abs() <= 1e-5, "t {ta} vs {tb} at ({u},{v})");
                                if pa != pb {
                                    ties += 1;
                                } else {
                                    assert!((na - nb).length() < 1e-5, "normal at ({u},{v})");
                                }
                            }
                            _ => panic!("hit mismatch at ({u},{v}): {a:?} vs {b:?}"),
                        }
                    }
                }
                assert!(hits > w * h / 2, "{hits} hits");
                // coincident faces of two pieces (equal t): either piece is the hit
                assert!(ties * 100 <= hits, "{ties} ties of {hits}");
            }
        }
    }
}
