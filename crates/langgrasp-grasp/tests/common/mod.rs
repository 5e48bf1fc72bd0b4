//! Synthetic scenes for the detector tests, in a world frame with `z` up
//! (the detector only needs `up` and the camera position in the clouds'
//! frame, so no camera frame is needed). Surfaces are sampled on grids and
//! kept where they face the camera (the visible side of convex shapes).
#![allow(dead_code)]

use langgrasp_core::{Grasp, GraspIntent, GraspPurpose, Gripper, Localization, PointCloud};
use nalgebra::{Point3, Vector3};

/// The camera: 45° above the table, in front of it (toward −y).
pub fn camera() -> Point3<f32> {
    Point3::new(0.0, -0.45, 0.45)
}

pub fn intent(object: &str) -> GraspIntent {
    GraspIntent {
        object: object.into(),
        part: None,
        purpose: GraspPurpose::Pick,
        up: Vector3::z(),
        camera_position: camera(),
        user_position: None,
    }
}

fn visible(p: &Point3<f32>, n: &Vector3<f32>) -> bool {
    n.dot(&(camera() - p)) > 0.0
}

/// Visible faces of a box with centre `c`, half-extents `h` along the
/// orthonormal axes `axes`, sampled every `step` metres.
pub fn box_surface(c: Point3<f32>, axes: [Vector3<f32>; 3], h: [f32; 3], step: f32) -> PointCloud {
    let mut pts = Vec::new();
    for f in 0..3 {
        let (a, b) = ((f + 1) % 3, (f + 2) % 3);
        for s in [-1.0f32, 1.0] {
            let n = axes[f] * s;
            let na = (2.0 * h[a] / step).round().max(1.0) as i32;
            let nb = (2.0 * h[b] / step).round().max(1.0) as i32;
            for i in 0..=na {
                for j in 0..=nb {
                    let u = -h[a] + 2.0 * h[a] * i as f32 / na as f32;
                    let v = -h[b] + 2.0 * h[b] * j as f32 / nb as f32;
                    let p = c + axes[f] * (s * h[f]) + axes[a] * u + axes[b] * v;
                    if visible(&p, &n) {
                        pts.push(p);
                    }
                }
            }
        }
    }
    PointCloud::from_points(pts)
}

/// Visible lateral surface of a cylinder (axis `dir` through `c`, radius
/// `r`, length `len`).
pub fn cylinder_surface(
    c: Point3<f32>,
    dir: Vector3<f32>,
    r: f32,
    len: f32,
    step: f32,
) -> PointCloud {
    let d = dir.normalize();
    let e1 = d
        .cross(&if d.z.abs() < 0.9 {
            Vector3::z()
        } else {
            Vector3::x()
        })
        .normalize();
    let e2 = d.cross(&e1);
    let na = (2.0 * std::f32::consts::PI * r / step).round() as i32;
    let nl = (len / step).round() as i32;
    let mut pts = Vec::new();
    for i in 0..na {
        let t = 2.0 * std::f32::consts::PI * i as f32 / na as f32;
        let n = e1 * t.cos() + e2 * t.sin();
        for j in 0..=nl {
            let p = c + d * (-len * 0.5 + len * j as f32 / nl as f32) + n * r;
            if visible(&p, &n) {
                pts.push(p);
            }
        }
    }
    // end caps
    for s in [-1.0f32, 1.0] {
        let n = d * s;
        let nr = (r / step).round() as i32;
        for i in 1..=nr {
            let rr = r * i as f32 / nr as f32;
            let m = (2.0 * std::f32::consts::PI * rr / step).round().max(1.0) as i32;
            for k in 0..m {
                let t = 2.0 * std::f32::consts::PI * k as f32 / m as f32;
                let p = c + d * (s * len * 0.5) + (e1 * t.cos() + e2 * t.sin()) * rr;
                if visible(&p, &n) {
                    pts.push(p);
                }
            }
        }
    }
    PointCloud::from_points(pts)
}

/// Visible half of a sphere.
pub fn sphere_surface(c: Point3<f32>, r: f32, step: f32) -> PointCloud {
    let mut pts = Vec::new();
    let nt = (std::f32::consts::PI * r / step).round() as i32;
    for i in 0..=nt {
        let th = std::f32::consts::PI * i as f32 / nt as f32;
        let ring = (2.0 * std::f32::consts::PI * r * th.sin() / step)
            .round()
            .max(1.0) as i32;
        for k in 0..ring {
            let ph = 2.0 * std::f32::consts::PI * k as f32 / ring as f32;
            let n = Vector3::new(th.sin() * ph.cos(), th.sin() * ph.sin(), th.cos());
            let p = c + n * r;
            if visible(&p, &n) {
                pts.push(p);
            }
        }
    }
    PointCloud::from_points(pts)
}

/// A horizontal rectangle at height `z` (the table, a shelf).
pub fn plane_z(z: f32, x: (f32, f32), y: (f32, f32), step: f32) -> PointCloud {
    let mut pts = Vec::new();
    let mut xi = x.0;
    while xi <= x.1 {
        let mut yi = y.0;
        while yi <= y.1 {
            pts.push(Point3::new(xi, yi, z));
            yi += step;
        }
        xi += step;
    }
    PointCloud::from_points(pts)
}

/// A vertical wall `x = const`.
pub fn plane_x(x: f32, y: (f32, f32), z: (f32, f32), step: f32) -> PointCloud {
    let mut pts = Vec::new();
    let mut yi = y.0;
    while yi <= y.1 {
        let mut zi = z.0;
        while zi <= z.1 {
            pts.push(Point3::new(x, yi, zi));
            zi += step;
        }
        yi += step;
    }
    PointCloud::from_points(pts)
}

/// A localization whose region is all target, seen within `context`.
pub fn whole_target(target: &PointCloud, context: &PointCloud) -> Localization {
    Localization {
        region: target.clone(),
        context: Some(context.clone()),
        target: Some((0..target.len() as u32).collect()),
    }
}

pub fn merge(clouds: &[&PointCloud]) -> PointCloud {
    let mut out = PointCloud::new();
    for c in clouds {
        out.points.extend_from_slice(&c.points);
    }
    out
}

/// Independent collision check (does not use the crate's collision code):
/// any point inside a finger or the palm of `Gripper::boxes`.
pub fn hits(g: &Grasp, gripper: &Gripper, points: &[Point3<f32>]) -> Option<Point3<f32>> {
    let b = gripper.boxes(g.width_m, g.depth_m);
    let inv = g.pose.inverse();
    points.iter().copied().find(|p| {
        let q = inv * p;
        b.left_finger.contains(&q) || b.right_finger.contains(&q) || b.palm.contains(&q)
    })
}

/// Indices of the points between the fingers.
pub fn between_fingers(g: &Grasp, gripper: &Gripper, points: &[Point3<f32>]) -> Vec<usize> {
    let b = gripper.boxes(g.width_m, g.depth_m);
    let inv = g.pose.inverse();
    (0..points.len())
        .filter(|&i| b.closing_region.contains(&(inv * points[i])))
        .collect()
}

/// The corners, in the clouds' frame, of every box of the gripper at `g`
/// swept back `sweep_m` along its approach.
pub fn swept_corners(g: &Grasp, gripper: &Gripper, sweep_m: f32) -> Vec<Point3<f32>> {
    let boxes = langgrasp_grasp::collision_boxes(gripper, g.width_m, g.depth_m, sweep_m, 0.0);
    let mut corners = Vec::with_capacity(8 * boxes.len());
    for b in &boxes {
        for k in 0..8 {
            let s = |bit: i32| if k & bit == 0 { -1.0 } else { 1.0 };
            let corner = b.center.coords
                + Vector3::new(
                    s(1) * b.half_extents.x,
                    s(2) * b.half_extents.y,
                    s(4) * b.half_extents.z,
                );
            corners.push(g.pose * Point3::from(corner));
        }
    }
    corners
}
