//! Pictures of what the pipeline did: an overlay PNG per step (the RGB
//! image with the mask, the dilated mask's outline and the top grasps drawn
//! as projected gripper outlines, top-1 highlighted) and a PLY of the region
//! and context clouds with the top grasps as gripper meshes (opens in
//! MeshLab, CloudCompare or Open3D).

use langgrasp_core::nalgebra::{Point3, Vector3};
use langgrasp_core::{CameraIntrinsics, Grasp, Gripper, Mask, PointCloud, RgbImage};
use std::io::Write;

/// Colour of the mask tint.
const MASK_RGB: [u8; 3] = [40, 200, 255];
/// Colour of the dilated mask's outline.
const DILATED_RGB: [u8; 3] = [255, 220, 0];
/// Colour of the best grasp.
const TOP_RGB: [u8; 3] = [0, 255, 60];
/// Colour of the other grasps.
const ALT_RGB: [u8; 3] = [255, 60, 60];

/// The eight corners of a grasp-frame box.
fn corners(c: Point3<f32>, h: Vector3<f32>) -> [Point3<f32>; 8] {
    let mut out = [c; 8];
    for (i, o) in out.iter_mut().enumerate() {
        let s = |bit: usize| if i & bit == 0 { -1.0 } else { 1.0 };
        *o = c + Vector3::new(s(1) * h.x, s(2) * h.y, s(4) * h.z);
    }
    out
}

/// Edges of a box by corner index (corners ordered by bits x=1, y=2, z=4).
const EDGES: [(usize, usize); 12] = [
    (0, 1),
    (2, 3),
    (4, 5),
    (6, 7),
    (0, 2),
    (1, 3),
    (4, 6),
    (5, 7),
    (0, 4),
    (1, 5),
    (2, 6),
    (3, 7),
];

/// The gripper model of `g` as world (cloud-frame) boxes: (corners) per box.
fn gripper_boxes(g: &Grasp, gripper: &Gripper) -> Vec<[Point3<f32>; 8]> {
    let b = gripper.boxes(g.width_m, g.depth_m);
    [b.left_finger, b.right_finger, b.palm]
        .iter()
        .map(|bx| corners(bx.center, bx.half_extents).map(|p| g.pose * p))
        .collect()
}

fn put(img: &mut RgbImage, x: i64, y: i64, rgb: [u8; 3]) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, image::Rgb(rgb));
    }
}

/// Draws a line (Bresenham), `thick` pixels wide.
fn line(img: &mut RgbImage, a: (f32, f32), b: (f32, f32), rgb: [u8; 3], thick: i64) {
    let (mut x0, mut y0) = (a.0.round() as i64, a.1.round() as i64);
    let (x1, y1) = (b.0.round() as i64, b.1.round() as i64);
    // Lines far outside the image are not worth walking.
    let lim = 4 * i64::from(img.width().max(img.height()));
    if [x0, y0, x1, y1].iter().any(|v| v.abs() > lim) {
        return;
    }
    let (dx, dy) = ((x1 - x0).abs(), -(y1 - y0).abs());
    let (sx, sy) = (if x0 < x1 { 1 } else { -1 }, if y0 < y1 { 1 } else { -1 });
    let mut err = dx + dy;
    loop {
        for ox in 0..thick {
            for oy in 0..thick {
                put(img, x0 + ox - thick / 2, y0 + oy - thick / 2, rgb);
            }
        }
        if x0 == x1 && y0 == y1 {
            break;
        }
        let e2 = 2 * err;
        if e2 >= dy {
            err += dy;
            x0 += sx;
        }
        if e2 <= dx {
            err += dx;
            y0 += sy;
        }
    }
}

/// Draws the overlay: `mask` tinted, `dilated`'s outline, `grasps`
/// (camera frame, best first) as projected gripper outlines.
pub fn overlay(
    rgb: &RgbImage,
    intrinsics: &CameraIntrinsics,
    mask: Option<&Mask>,
    dilated: Option<&Mask>,
    grasps: &[Grasp],
    gripper: &Gripper,
) -> RgbImage {
    let mut img = rgb.clone();
    if let Some(m) = mask.filter(|m| (m.width(), m.height()) == img.dimensions()) {
        for i in m.indices() {
            let (u, v) = (i % m.width(), i / m.width());
            let p = img.get_pixel_mut(u, v);
            for (c, m) in p.0.iter_mut().zip(MASK_RGB) {
                *c = ((u16::from(*c) + u16::from(m)) / 2) as u8;
            }
        }
    }
    if let Some(d) = dilated.filter(|m| (m.width(), m.height()) == img.dimensions()) {
        for i in d.indices() {
            let (u, v) = (i % d.width(), i / d.width());
            let edge = u == 0
                || v == 0
                || !d.get(u - 1, v)
                || !d.get(u + 1, v)
                || !d.get(u, v - 1)
                || !d.get(u, v + 1);
            if edge {
                put(&mut img, i64::from(u), i64::from(v), DILATED_RGB);
            }
        }
    }
    // Draw the alternatives first so the best one is on top.
    for (rank, g) in grasps.iter().enumerate().rev() {
        let (rgb, thick) = if rank == 0 {
            (TOP_RGB, 3)
        } else {
            (ALT_RGB, 1)
        };
        for bx in gripper_boxes(g, gripper) {
            let px: Vec<Option<(f32, f32)>> = bx.iter().map(|p| intrinsics.project(p)).collect();
            for (a, b) in EDGES {
                if let (Some(pa), Some(pb)) = (px[a], px[b]) {
                    line(&mut img, pa, pb, rgb, thick);
                }
            }
        }
    }
    img
}

/// Writes an ASCII PLY with the region (cyan), the context (grey, points
/// not in the region) and the grasps as gripper meshes (top-1 green, others
/// red), all in the camera frame.
pub fn write_scene_ply(
    out: &mut dyn Write,
    region: &PointCloud,
    context: Option<&PointCloud>,
    grasps: &[Grasp],
    gripper: &Gripper,
) -> std::io::Result<()> {
    let mut verts: Vec<(Point3<f32>, [u8; 3])> = Vec::new();
    if let Some(c) = context {
        verts.extend(c.points.iter().map(|p| (*p, [150, 150, 150])));
    }
    verts.extend(region.points.iter().map(|p| (*p, [40, 200, 255])));
    let mut faces: Vec<[usize; 4]> = Vec::new();
    // Quads of a box by corner index.
    const QUADS: [[usize; 4]; 6] = [
        [0, 1, 3, 2],
        [4, 6, 7, 5],
        [0, 4, 5, 1],
        [2, 3, 7, 6],
        [0, 2, 6, 4],
        [1, 5, 7, 3],
    ];
    for (rank, g) in grasps.iter().enumerate() {
        let rgb = if rank == 0 { TOP_RGB } else { ALT_RGB };
        for bx in gripper_boxes(g, gripper) {
            let base = verts.len();
            verts.extend(bx.iter().map(|p| (*p, rgb)));
            faces.extend(QUADS.iter().map(|q| q.map(|i| base + i)));
        }
    }
    writeln!(
        out,
        "ply\nformat ascii 1.0\ncomment langgrasp scene: region, context, grasps (camera frame, metres)"
    )?;
    writeln!(out, "element vertex {}", verts.len())?;
    writeln!(out, "property float x\nproperty float y\nproperty float z")?;
    writeln!(
        out,
        "property uchar red\nproperty uchar green\nproperty uchar blue"
    )?;
    writeln!(
        out,
        "element face {}\nproperty list uchar int vertex_indices\nend_header",
        faces.len()
    )?;
    for (p, c) in &verts {
        writeln!(out, "{} {} {} {} {} {}", p.x, p.y, p.z, c[0], c[1], c[2])?;
    }
    for f in &faces {
        writeln!(out, "4 {} {} {} {}", f[0], f[1], f[2], f[3])?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_top_grasp_is_drawn_where_it_projects() {
        let k = CameraIntrinsics::new(64, 48, 60.0, 60.0, 31.5, 23.5).unwrap();
        let g = Grasp::from_axes(
            Point3::new(0.0, 0.0, 0.5),
            Vector3::z(),
            Vector3::x(),
            0.05,
            0.02,
            0.02,
        )
        .unwrap();
        let img = overlay(
            &RgbImage::new(64, 48),
            &k,
            None,
            None,
            &[g],
            &Gripper::default(),
        );
        // the fingers sit about ±0.03 m to the sides: ±3.6 px at 0.5 m
        let green = img
            .enumerate_pixels()
            .filter(|(_, _, p)| p.0 == TOP_RGB)
            .count();
        assert!(green > 20, "{green}");
        assert_ne!(img.get_pixel(31 + 4, 23).0, [0, 0, 0]);
        let mut ply = Vec::new();
        write_scene_ply(
            &mut ply,
            &PointCloud::from_points(vec![Point3::new(0.0, 0.0, 0.5)]),
            None,
            &[Grasp {
                score: 1.0,
                ..Grasp::from_axes(
                    Point3::new(0.0, 0.0, 0.5),
                    Vector3::z(),
                    Vector3::x(),
                    0.05,
                    0.02,
                    0.02,
                )
                .unwrap()
            }],
            &Gripper::default(),
        )
        .unwrap();
        let text = String::from_utf8(ply).unwrap();
        assert!(
            text.contains("element vertex 25") && text.contains("element face 18"),
            "{text}"
        );
    }
}
