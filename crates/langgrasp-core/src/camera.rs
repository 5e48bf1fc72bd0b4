//! Pinhole cameras and RGB-D frames.
//!
//! Pixel `(u, v)`: `u` is the column (0 at the left), `v` the row (0 at the
//! top); pixel centres sit at integer coordinates, as in OpenCV and Open3D.
//! The camera frame is the optical frame: `x` right, `y` down, `z` forward
//! (out of the lens), in metres.
//!
//! Deprojection (pinhole model, no distortion):
//!
//! ```text
//! z = depth · scale,   x = (u − cx) · z / fx,   y = (v − cy) · z / fy
//! ```
//!
//! and projection is its inverse, `u = fx · x / z + cx`, `v = fy · y / z + cy`.

use crate::error::{Error, Result};
use nalgebra::{Isometry3, Point3};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// An 8-bit RGB image (the `image` crate's type).
pub type RgbImage = image::RgbImage;

/// Pinhole intrinsics of a camera at one resolution.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CameraIntrinsics {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Focal length along `u`, in pixels.
    pub fx: f64,
    /// Focal length along `v`, in pixels.
    pub fy: f64,
    /// Principal point column, in pixels.
    pub cx: f64,
    /// Principal point row, in pixels.
    pub cy: f64,
}

impl CameraIntrinsics {
    /// Builds and validates intrinsics.
    pub fn new(width: u32, height: u32, fx: f64, fy: f64, cx: f64, cy: f64) -> Result<Self> {
        let k = CameraIntrinsics {
            width,
            height,
            fx,
            fy,
            cx,
            cy,
        };
        k.validate()?;
        Ok(k)
    }

    /// Intel RealSense D455 colour-aligned intrinsics at 1280×720 (the
    /// simulated camera's default; close to a factory calibration).
    pub fn realsense_d455_1280x720() -> Self {
        CameraIntrinsics {
            width: 1280,
            height: 720,
            fx: 644.0,
            fy: 643.5,
            cx: 640.5,
            cy: 361.0,
        }
    }

    /// Checks that the numbers describe a camera: non-zero size, finite
    /// positive focal lengths, principal point inside the image.
    pub fn validate(&self) -> Result<()> {
        let bad = |reason: String| Err(Error::InvalidIntrinsics { reason });
        if self.width == 0 || self.height == 0 {
            return bad(format!(
                "image size {}x{} is empty",
                self.width, self.height
            ));
        }
        // The kernels compute in f32: the numbers must be finite there too.
        let f32_finite = |v: f64| (v as f32).is_finite();
        if !(f32_finite(self.fx)
            && f32_finite(self.fy)
            && f32_finite(self.cx)
            && f32_finite(self.cy))
        {
            return bad(format!(
                "fx, fy, cx, cy = {}, {}, {}, {} must be finite in single precision",
                self.fx, self.fy, self.cx, self.cy
            ));
        }
        if !(self.fx.is_finite() && self.fx > 0.0) {
            return bad(format!("fx = {} must be finite and positive", self.fx));
        }
        if !(self.fy.is_finite() && self.fy > 0.0) {
            return bad(format!("fy = {} must be finite and positive", self.fy));
        }
        if !(self.cx.is_finite() && self.cx >= 0.0 && self.cx < f64::from(self.width)) {
            return bad(format!(
                "cx = {} is outside the image width {}",
                self.cx, self.width
            ));
        }
        if !(self.cy.is_finite() && self.cy >= 0.0 && self.cy < f64::from(self.height)) {
            return bad(format!(
                "cy = {} is outside the image height {}",
                self.cy, self.height
            ));
        }
        Ok(())
    }

    /// Deprojects pixel `(u, v)` at depth `z_m` (metres along the optical axis).
    #[inline]
    pub fn deproject(&self, u: f32, v: f32, z_m: f32) -> Point3<f32> {
        Point3::new(
            (u - self.cx as f32) * z_m / self.fx as f32,
            (v - self.cy as f32) * z_m / self.fy as f32,
            z_m,
        )
    }

    /// Projects a camera-frame point to continuous pixel coordinates, or
    /// `None` when it is not in front of the camera.
    #[inline]
    pub fn project(&self, p: &Point3<f32>) -> Option<(f32, f32)> {
        if !p.coords.iter().all(|c| c.is_finite()) || p.z <= 0.0 {
            return None;
        }
        Some((
            self.fx as f32 * p.x / p.z + self.cx as f32,
            self.fy as f32 * p.y / p.z + self.cy as f32,
        ))
    }

    /// Projects to the nearest pixel, or `None` when outside the image.
    pub fn project_to_pixel(&self, p: &Point3<f32>) -> Option<(u32, u32)> {
        let (u, v) = self.project(p)?;
        let (u, v) = (u.round(), v.round());
        if u < 0.0 || v < 0.0 || u >= self.width as f32 || v >= self.height as f32 {
            return None;
        }
        Some((u as u32, v as u32))
    }

    /// Number of pixels.
    pub fn pixel_count(&self) -> usize {
        self.width as usize * self.height as usize
    }
}

/// The intrinsics file every file-based tool reads and writes:
/// `{"width", "height", "fx", "fy", "cx", "cy", "depth_scale"}`, with
/// `depth_scale` in metres per depth unit (0.001 for millimetre PNGs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CameraInfo {
    /// The pinhole intrinsics.
    #[serde(flatten)]
    pub intrinsics: CameraIntrinsics,
    /// Metres per depth-image unit.
    pub depth_scale: f32,
}

impl CameraInfo {
    /// Parses and validates an intrinsics JSON document.
    pub fn from_json_str(text: &str) -> Result<Self> {
        let info: CameraInfo = serde_json::from_str(text).map_err(|e| Error::Json {
            what: "intrinsics".into(),
            reason: e.to_string(),
        })?;
        info.intrinsics.validate()?;
        if !(info.depth_scale.is_finite() && info.depth_scale > 0.0) {
            return Err(Error::InvalidIntrinsics {
                reason: format!(
                    "depth_scale = {} must be finite and positive",
                    info.depth_scale
                ),
            });
        }
        Ok(info)
    }

    /// Reads an intrinsics JSON file.
    pub fn load(path: impl AsRef<Path>) -> Result<Self> {
        Self::from_json_str(&read_to_string(path.as_ref())?)
    }

    /// Writes the intrinsics JSON file.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        let text = serde_json::to_string_pretty(self).map_err(|e| Error::Json {
            what: "intrinsics".into(),
            reason: e.to_string(),
        })?;
        write_file(path.as_ref(), text.as_bytes())
    }
}

pub(crate) fn read_to_string(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|source| Error::Io {
        path: path.display().to_string(),
        source,
    })
}

pub(crate) fn read_bytes(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(|source| Error::Io {
        path: path.display().to_string(),
        source,
    })
}

pub(crate) fn write_file(path: &Path, bytes: &[u8]) -> Result<()> {
    std::fs::write(path, bytes).map_err(|source| Error::Io {
        path: path.display().to_string(),
        source,
    })
}

/// A depth image: one `u16` per pixel, row-major, `0` = no reading, metres =
/// value × `scale_m_per_unit` (a RealSense gives 0.001).
#[derive(Debug, Clone, PartialEq)]
pub struct DepthImage {
    width: u32,
    height: u32,
    data: Vec<u16>,
    scale_m_per_unit: f32,
}

impl DepthImage {
    /// Wraps raw depth units. `data.len()` must be `width × height`.
    pub fn new(width: u32, height: u32, data: Vec<u16>, scale_m_per_unit: f32) -> Result<Self> {
        if width == 0 || height == 0 {
            return Err(Error::invalid("depth image", "empty size"));
        }
        if data.len() != width as usize * height as usize {
            return Err(Error::invalid(
                "depth image",
                format!("{} values for {}x{} pixels", data.len(), width, height),
            ));
        }
        if !(scale_m_per_unit.is_finite() && scale_m_per_unit > 0.0) {
            return Err(Error::invalid(
                "depth scale",
                format!("{scale_m_per_unit} must be finite and positive"),
            ));
        }
        Ok(DepthImage {
            width,
            height,
            data,
            scale_m_per_unit,
        })
    }

    /// Quantises metric depth (NaN, infinite, non-positive or out-of-range
    /// values become 0 = no reading).
    pub fn from_metres(
        width: u32,
        height: u32,
        depth_m: &[f32],
        scale_m_per_unit: f32,
    ) -> Result<Self> {
        if !(scale_m_per_unit.is_finite() && scale_m_per_unit > 0.0) {
            return Err(Error::invalid(
                "depth scale",
                format!("{scale_m_per_unit} must be finite and positive"),
            ));
        }
        let data = depth_m
            .iter()
            .map(|&z| {
                let q = (z / scale_m_per_unit).round();
                if q.is_finite() && q >= 1.0 && q <= f32::from(u16::MAX) {
                    q as u16
                } else {
                    0
                }
            })
            .collect();
        Self::new(width, height, data, scale_m_per_unit)
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }
    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }
    /// Metres per unit.
    pub fn scale_m_per_unit(&self) -> f32 {
        self.scale_m_per_unit
    }
    /// Raw units, row-major.
    pub fn data(&self) -> &[u16] {
        &self.data
    }
    /// Raw units, mutable.
    pub fn data_mut(&mut self) -> &mut [u16] {
        &mut self.data
    }
    /// Raw units at `(u, v)`, or `None` outside the image.
    pub fn get(&self, u: u32, v: u32) -> Option<u16> {
        (u < self.width && v < self.height)
            .then(|| self.data[v as usize * self.width as usize + u as usize])
    }
    /// Depth in metres at `(u, v)`, `None` outside the image or with no reading.
    pub fn depth_m(&self, u: u32, v: u32) -> Option<f32> {
        self.get(u, v)
            .filter(|&d| d != 0)
            .map(|d| f32::from(d) * self.scale_m_per_unit)
    }
    /// Number of pixels with a reading.
    pub fn valid_count(&self) -> usize {
        self.data.iter().filter(|&&d| d != 0).count()
    }

    /// Decodes a 16-bit greyscale PNG (8-bit PNGs are refused: they cannot hold depth).
    pub fn from_png_bytes(bytes: &[u8], scale_m_per_unit: f32) -> Result<Self> {
        let img =
            image::load_from_memory_with_format(bytes, image::ImageFormat::Png).map_err(|e| {
                Error::Image {
                    what: "depth".into(),
                    reason: e.to_string(),
                }
            })?;
        match img {
            image::DynamicImage::ImageLuma16(g) => {
                let (w, h) = g.dimensions();
                Self::new(w, h, g.into_raw(), scale_m_per_unit)
            }
            other => Err(Error::Image {
                what: "depth".into(),
                reason: format!("expected a 16-bit greyscale PNG, found {:?}", other.color()),
            }),
        }
    }

    /// Reads a 16-bit greyscale PNG.
    pub fn load_png(path: impl AsRef<Path>, scale_m_per_unit: f32) -> Result<Self> {
        let path = path.as_ref();
        Self::from_png_bytes(&read_bytes(path)?, scale_m_per_unit)
            .map_err(|e| rename_image_error(e, path))
    }

    /// Encodes as a 16-bit greyscale PNG.
    pub fn to_png_bytes(&self) -> Result<Vec<u8>> {
        let img = image::ImageBuffer::<image::Luma<u16>, _>::from_raw(
            self.width,
            self.height,
            self.data.clone(),
        )
        .ok_or_else(|| Error::invalid("depth image", "buffer size"))?;
        encode_png(&image::DynamicImage::ImageLuma16(img), "depth")
    }

    /// Writes a 16-bit greyscale PNG.
    pub fn save_png(&self, path: impl AsRef<Path>) -> Result<()> {
        write_file(path.as_ref(), &self.to_png_bytes()?)
    }
}

pub(crate) fn rename_image_error(e: Error, path: &Path) -> Error {
    match e {
        Error::Image { reason, .. } => Error::Image {
            what: path.display().to_string(),
            reason,
        },
        other => other,
    }
}

pub(crate) fn encode_png(img: &image::DynamicImage, what: &str) -> Result<Vec<u8>> {
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png)
        .map_err(|e| Error::Image {
            what: what.into(),
            reason: e.to_string(),
        })?;
    Ok(out.into_inner())
}

/// Decodes any PNG into 8-bit RGB.
pub fn rgb_from_png_bytes(bytes: &[u8]) -> Result<RgbImage> {
    image::load_from_memory_with_format(bytes, image::ImageFormat::Png)
        .map(|i| i.into_rgb8())
        .map_err(|e| Error::Image {
            what: "rgb".into(),
            reason: e.to_string(),
        })
}

/// Reads a PNG into 8-bit RGB.
pub fn load_rgb_png(path: impl AsRef<Path>) -> Result<RgbImage> {
    let path = path.as_ref();
    rgb_from_png_bytes(&read_bytes(path)?).map_err(|e| rename_image_error(e, path))
}

/// Writes an 8-bit RGB PNG.
pub fn save_rgb_png(img: &RgbImage, path: impl AsRef<Path>) -> Result<()> {
    let bytes = encode_png(&image::DynamicImage::ImageRgb8(img.clone()), "rgb")?;
    write_file(path.as_ref(), &bytes)
}

/// One RGB-D observation: colour, aligned depth, the intrinsics both share,
/// and where the camera was.
#[derive(Debug, Clone)]
pub struct RgbdFrame {
    /// Colour image.
    pub rgb: RgbImage,
    /// Depth aligned to the colour image.
    pub depth: DepthImage,
    /// Intrinsics of both images.
    pub intrinsics: CameraIntrinsics,
    /// Camera-to-world extrinsics: maps camera-frame points to the world
    /// (robot base) frame, whose `z` points up against gravity.
    pub camera_to_world: Isometry3<f32>,
    /// Ground-truth label maps, when the frame comes from a simulator or a
    /// labelled recording (see [`RgbdFrame::with_ground_truth`]).
    pub ground_truth: Option<std::sync::Arc<crate::labels::GroundTruth>>,
}

impl RgbdFrame {
    /// Bundles a frame, checking that the images and the intrinsics agree in size.
    pub fn new(
        rgb: RgbImage,
        depth: DepthImage,
        intrinsics: CameraIntrinsics,
        camera_to_world: Isometry3<f32>,
    ) -> Result<Self> {
        intrinsics.validate()?;
        let check = |what: &str, w: u32, h: u32| {
            if (w, h) != (intrinsics.width, intrinsics.height) {
                Err(Error::SizeMismatch {
                    what: what.into(),
                    expected_width: intrinsics.width,
                    expected_height: intrinsics.height,
                    got_width: w,
                    got_height: h,
                })
            } else {
                Ok(())
            }
        };
        check("rgb image", rgb.width(), rgb.height())?;
        check("depth image", depth.width(), depth.height())?;
        if !camera_to_world
            .translation
            .vector
            .iter()
            .all(|c| c.is_finite())
            || !camera_to_world
                .rotation
                .coords
                .iter()
                .all(|c| c.is_finite())
        {
            return Err(Error::invalid("camera extrinsics", "non-finite pose"));
        }
        Ok(RgbdFrame {
            rgb,
            depth,
            intrinsics,
            camera_to_world,
            ground_truth: None,
        })
    }

    /// Attaches ground-truth labels of the same size.
    pub fn with_ground_truth(mut self, gt: crate::labels::GroundTruth) -> Result<Self> {
        gt.validate()?;
        if (gt.width, gt.height) != (self.intrinsics.width, self.intrinsics.height) {
            return Err(Error::SizeMismatch {
                what: "ground truth".into(),
                expected_width: self.intrinsics.width,
                expected_height: self.intrinsics.height,
                got_width: gt.width,
                got_height: gt.height,
            });
        }
        self.ground_truth = Some(std::sync::Arc::new(gt));
        Ok(self)
    }

    /// Loads a recorded frame: colour PNG, 16-bit depth PNG and the intrinsics
    /// JSON (with its `depth_scale`); the extrinsics are `camera_to_world`.
    pub fn load(
        rgb_path: impl AsRef<Path>,
        depth_path: impl AsRef<Path>,
        intrinsics_path: impl AsRef<Path>,
        camera_to_world: Isometry3<f32>,
    ) -> Result<Self> {
        let info = CameraInfo::load(intrinsics_path)?;
        let rgb = load_rgb_png(rgb_path)?;
        let depth = DepthImage::load_png(depth_path, info.depth_scale)?;
        Self::new(rgb, depth, info.intrinsics, camera_to_world)
    }

    /// The gravity-up direction (world `+z`) expressed in the camera frame.
    pub fn up_in_camera(&self) -> nalgebra::Vector3<f32> {
        self.camera_to_world.rotation.inverse() * nalgebra::Vector3::z()
    }

    /// Whether the camera saw a surface nearer than the camera-frame point
    /// `p` by more than `tolerance_m` on its ray (`p` is behind it):
    /// `Some(true)`; at or beyond `p`: `Some(false)`; `None` where its pixel
    /// has no reading or `p` projects outside the image.
    pub fn seen_nearer(&self, p: &Point3<f32>, tolerance_m: f32) -> Option<bool> {
        let (u, v) = self.intrinsics.project_to_pixel(p)?;
        self.depth.depth_m(u, v).map(|d| d < p.z - tolerance_m)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intrinsics_validation() {
        assert!(CameraIntrinsics::new(640, 480, 525.0, 525.0, 319.5, 239.5).is_ok());
        for (fx, fy, cx, cy) in [
            (0.0, 525.0, 319.5, 239.5),
            (525.0, -1.0, 319.5, 239.5),
            (f64::NAN, 525.0, 319.5, 239.5),
            (525.0, 525.0, 640.0, 239.5),
            (525.0, 525.0, 319.5, -0.5),
            (525.0, 525.0, f64::INFINITY, 239.5),
        ] {
            let e = CameraIntrinsics::new(640, 480, fx, fy, cx, cy).unwrap_err();
            assert!(
                matches!(e, Error::InvalidIntrinsics { .. }),
                "{fx} {fy} {cx} {cy}"
            );
        }
        assert!(CameraIntrinsics::new(0, 480, 525.0, 525.0, 0.0, 239.5).is_err());
    }

    #[test]
    fn deproject_then_project_returns_the_pixel() {
        let k = CameraIntrinsics::realsense_d455_1280x720();
        for &(u, v, z) in &[
            (0.0f32, 0.0f32, 0.3f32),
            (1279.0, 719.0, 2.0),
            (640.5, 361.0, 1.0),
            (100.0, 600.0, 0.75),
        ] {
            let p = k.deproject(u, v, z);
            let (u2, v2) = k.project(&p).unwrap();
            assert!((u - u2).abs() < 1e-3 && (v - v2).abs() < 1e-3);
        }
        // x grows to the right, y downward.
        let p = k.deproject(k.cx as f32 + 100.0, k.cy as f32 + 50.0, 1.0);
        assert!(p.x > 0.0 && p.y > 0.0);
        assert!((p.x - 100.0 / 644.0).abs() < 1e-6);
    }

    #[test]
    fn depth_png_round_trip_and_8bit_refused() {
        let d = DepthImage::new(3, 2, vec![0, 1, 2, 500, 1000, 65535], 0.001).unwrap();
        let bytes = d.to_png_bytes().unwrap();
        let back = DepthImage::from_png_bytes(&bytes, 0.001).unwrap();
        assert_eq!(d, back);
        assert_eq!(back.depth_m(0, 1), Some(0.5));
        assert_eq!(back.depth_m(0, 0), None);
        let rgb = RgbImage::new(3, 2);
        let png = encode_png(&image::DynamicImage::ImageRgb8(rgb), "x").unwrap();
        assert!(matches!(
            DepthImage::from_png_bytes(&png, 0.001),
            Err(Error::Image { .. })
        ));
        assert!(matches!(
            DepthImage::from_png_bytes(b"not a png", 0.001),
            Err(Error::Image { .. })
        ));
    }

    #[test]
    fn from_metres_drops_bad_values() {
        let d = DepthImage::from_metres(4, 1, &[f32::NAN, -1.0, 0.5, 1e9], 0.001).unwrap();
        assert_eq!(d.data(), &[0, 0, 500, 0]);
        assert!(DepthImage::from_metres(2, 2, &[0.5; 3], 0.001).is_err());
    }

    #[test]
    fn frame_size_check() {
        let k = CameraIntrinsics::new(4, 3, 10.0, 10.0, 2.0, 1.5).unwrap();
        let depth = DepthImage::new(4, 3, vec![0; 12], 0.001).unwrap();
        let e = RgbdFrame::new(RgbImage::new(5, 3), depth.clone(), k, Isometry3::identity())
            .unwrap_err();
        assert!(matches!(e, Error::SizeMismatch { got_width: 5, .. }));
        assert!(RgbdFrame::new(RgbImage::new(4, 3), depth, k, Isometry3::identity()).is_ok());
    }

    #[test]
    fn camera_info_json() {
        let info = CameraInfo::from_json_str(
            r#"{"width":1280,"height":720,"fx":631.5,"fy":631.2,"cx":638.4,"cy":366.5,"depth_scale":0.001}"#,
        )
        .unwrap();
        assert_eq!(info.intrinsics.width, 1280);
        assert!(CameraInfo::from_json_str(r#"{"width":1280}"#).is_err());
        assert!(matches!(
            CameraInfo::from_json_str(
                r#"{"width":10,"height":10,"fx":0,"fy":1,"cx":1,"cy":1,"depth_scale":0.001}"#
            ),
            Err(Error::InvalidIntrinsics { .. })
        ));
    }
}
