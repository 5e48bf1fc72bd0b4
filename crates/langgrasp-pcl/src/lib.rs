//! # langgrasp-pcl
//!
//! The point cloud localization kernel of LangGrasp and the point-cloud
//! toolkit grasp detection needs:
//!
//! - [`morph`]: binary dilation (the paper's eq. 0) with OpenCV's square
//!   and elliptical structuring elements, exact, `O(1)` per pixel in the
//!   kernel size, restricted to the mask's grown bounding box;
//! - [`deproject`]: pinhole deprojection, full frame or straight from the
//!   dilation's runs (the fused kernel); [`fill_colors`] adds colours to a
//!   cloud afterwards from its pixel indices;
//! - [`localize`]: the `Localizer`s (global, mask, expansion, box, scene
//!   context; colours opt-in with `with_colors`);
//! - [`normals`]: PCA normals from k-nearest or radius neighbourhoods
//!   (exact uniform-grid search, kiddo kd-tree for thinly spread clouds),
//!   oriented toward the camera;
//! - [`voxel`]: voxel-grid downsampling;
//! - [`outlier`]: statistical outlier removal;
//! - [`plane`]: seeded, deterministic RANSAC plane fitting (table removal);
//! - [`cluster`]: Euclidean clustering;
//! - [`ply`]: PLY read/write (ASCII and binary little-endian).

pub mod cluster;
pub mod deproject;
pub mod error;
mod grid;
pub mod localize;
pub mod morph;
pub mod normals;
pub mod outlier;
pub mod plane;
pub mod ply;
pub mod voxel;

pub use cluster::euclidean_clusters;
pub use deproject::{
    Deprojected, DepthRange, deproject_full, deproject_in_box, deproject_masked, deproject_runs,
    fill_colors,
};
pub use error::PclError;
pub use localize::{
    BoxLocalizer, ExpansionLocalizer, GlobalLocalizer, MaskLocalizer, SceneContextLocalizer,
};
pub use morph::{KernelShape, RunMask, StructuringElement, dilate, dilate_reference, dilate_runs};
pub use normals::{estimate_normals, estimate_normals_radius};
pub use outlier::remove_statistical_outliers;
pub use plane::{Plane, PlaneFit, RansacParams, fit_plane_least_squares, fit_plane_ransac};
pub use ply::{PlyFormat, read_ply, read_ply_bytes, write_ply, write_ply_bytes};
pub use voxel::voxel_downsample;
