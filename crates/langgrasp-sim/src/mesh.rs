//! Triangle-mesh export of the scene's items (PLY or OBJ, world or camera
//! frame), so outside tools can score grasps on the same geometry.

use crate::convert;
use crate::error::{SimError, io_err};
use crate::world::{ObjectStatus, SimWorld};
use nalgebra::{Isometry3, Point3};
use parry3d::math::Vector;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The frame mesh vertices are written in.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MeshFrame {
    /// The world frame (`z` up, table top at `z = 0`).
    World,
    /// A camera's optical frame; the pose is the camera-to-world extrinsics.
    Camera(Isometry3<f32>),
}

/// A file format for meshes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MeshFormat {
    /// ASCII PLY with per-vertex colours.
    Ply,
    /// Wavefront OBJ (one group per part).
    Obj,
}

/// A triangle mesh of one item.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Mesh {
    /// Vertex positions, metres.
    pub vertices: Vec<Point3<f32>>,
    /// Vertex colours (sRGB).
    pub colors: Vec<[u8; 3]>,
    /// Triangles (indices into `vertices`, counter-clockwise seen from outside).
    pub triangles: Vec<[u32; 3]>,
    /// The part name of each triangle.
    pub triangle_parts: Vec<String>,
}

impl Mesh {
    /// ASCII PLY text.
    pub fn to_ply(&self) -> String {
        let mut s = String::new();
        let _ = write!(
            s,
            "ply\nformat ascii 1.0\ncomment langgrasp-sim\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\nproperty uchar red\nproperty uchar green\nproperty uchar blue\nelement face {}\nproperty list uchar int vertex_indices\nend_header\n",
            self.vertices.len(),
            self.triangles.len()
        );
        for (v, c) in self.vertices.iter().zip(&self.colors) {
            let _ = writeln!(s, "{} {} {} {} {} {}", v.x, v.y, v.z, c[0], c[1], c[2]);
        }
        for t in &self.triangles {
            let _ = writeln!(s, "3 {} {} {}", t[0], t[1], t[2]);
        }
        s
    }

    /// Wavefront OBJ text, one `g` group per part.
    pub fn to_obj(&self) -> String {
        let mut s = String::from("# langgrasp-sim\n");
        for v in &self.vertices {
            let _ = writeln!(s, "v {} {} {}", v.x, v.y, v.z);
        }
        let mut current: Option<&str> = None;
        for (t, p) in self.triangles.iter().zip(&self.triangle_parts) {
            if current != Some(p.as_str()) {
                let _ = writeln!(s, "g {}", p.replace(' ', "_"));
                current = Some(p.as_str());
            }
            let _ = writeln!(s, "f {} {} {}", t[0] + 1, t[1] + 1, t[2] + 1);
        }
        s
    }

    /// Writes the mesh in `format`.
    pub fn save(&self, path: impl AsRef<Path>, format: MeshFormat) -> Result<(), SimError> {
        let path = path.as_ref();
        let text = match format {
            MeshFormat::Ply => self.to_ply(),
            MeshFormat::Obj => self.to_obj(),
        };
        std::fs::write(path, text).map_err(|e| io_err(path, e))
    }
}

fn piece_mesh(shape: &parry3d::shape::SharedShape) -> Option<(Vec<Vector>, Vec<[u32; 3]>)> {
    let s = &*shape.0;
    if let Some(c) = s.as_cuboid() {
        Some(c.to_trimesh())
    } else if let Some(b) = s.as_ball() {
        Some(b.to_trimesh(24, 12))
    } else if let Some(c) = s.as_cylinder() {
        Some(c.to_trimesh(24))
    } else if let Some(c) = s.as_capsule() {
        Some(c.to_trimesh(16, 8))
    } else {
        s.as_convex_polyhedron().map(|c| c.to_trimesh())
    }
}

impl SimWorld {
    /// The triangle mesh of an item at its current pose, in `frame`.
    pub fn object_mesh(&self, instance: usize, frame: MeshFrame) -> Result<Mesh, SimError> {
        let o = self.object(instance)?;
        let model = self.model(instance)?;
        let to_frame = match frame {
            MeshFrame::World => o.pose,
            MeshFrame::Camera(c2w) => c2w.inverse() * o.pose,
        };
        let mut mesh = Mesh::default();
        for piece in &model.pieces {
            let Some((vs, ts)) = piece_mesh(&piece.shape) else {
                continue;
            };
            let base = mesh.vertices.len() as u32;
            let pose = convert::iso(&piece.pose);
            for v in vs {
                mesh.vertices.push(to_frame * (pose * convert::na_pt(v)));
                mesh.colors.push(piece.color);
            }
            for t in ts {
                mesh.triangles.push([t[0] + base, t[1] + base, t[2] + base]);
                mesh.triangle_parts
                    .push(model.parts()[piece.part].to_string());
            }
        }
        Ok(mesh)
    }

    /// Writes one mesh file per item still in the scene (or held), named
    /// `{instance:02}_{name}.ply|obj` (spaces as `_`), and returns the paths.
    pub fn export_meshes(
        &self,
        dir: impl AsRef<Path>,
        frame: MeshFrame,
        format: MeshFormat,
    ) -> Result<Vec<PathBuf>, SimError> {
        let dir = dir.as_ref();
        std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
        let ext = match format {
            MeshFormat::Ply => "ply",
            MeshFormat::Obj => "obj",
        };
        let mut out = Vec::new();
        for o in self.objects() {
            if o.status == ObjectStatus::WithUser {
                continue;
            }
            let path = dir.join(format!(
                "{:02}_{}.{ext}",
                o.instance,
                o.name.replace(' ', "_")
            ));
            self.object_mesh(o.instance, frame)?.save(&path, format)?;
            out.push(path);
        }
        Ok(out)
    }
}
