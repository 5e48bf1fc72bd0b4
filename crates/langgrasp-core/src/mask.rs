//! Binary image masks.

use crate::camera::{encode_png, read_bytes, rename_image_error, write_file};
use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// An axis-aligned pixel rectangle, inclusive of `min` and exclusive of `max`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct PixelBox {
    /// First column inside.
    pub u_min: u32,
    /// First row inside.
    pub v_min: u32,
    /// One past the last column inside.
    pub u_max: u32,
    /// One past the last row inside.
    pub v_max: u32,
}

impl PixelBox {
    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.u_max - self.u_min
    }
    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.v_max - self.v_min
    }
    /// Grows the box by `r` pixels on every side, clipped to a `width × height` image.
    pub fn grow(&self, r: u32, width: u32, height: u32) -> PixelBox {
        PixelBox {
            u_min: self.u_min.saturating_sub(r),
            v_min: self.v_min.saturating_sub(r),
            u_max: self.u_max.saturating_add(r).min(width),
            v_max: self.v_max.saturating_add(r).min(height),
        }
    }
    /// Centre in continuous pixel coordinates.
    pub fn centre(&self) -> (f32, f32) {
        (
            (self.u_min + self.u_max) as f32 * 0.5 - 0.5,
            (self.v_min + self.v_max) as f32 * 0.5 - 0.5,
        )
    }
}

/// A binary mask the size of an image: one byte per pixel, row-major,
/// `0` = outside, `1` = inside.
#[derive(Clone, PartialEq, Eq)]
pub struct Mask {
    width: u32,
    height: u32,
    data: Vec<u8>,
}

impl std::fmt::Debug for Mask {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Mask")
            .field("width", &self.width)
            .field("height", &self.height)
            .field("count", &self.count())
            .field("bbox", &self.bbox())
            .finish()
    }
}

impl Mask {
    /// An empty mask.
    pub fn new(width: u32, height: u32) -> Self {
        Mask {
            width,
            height,
            data: vec![0; width as usize * height as usize],
        }
    }

    /// A mask from bytes (any non-zero byte is inside).
    pub fn from_vec(width: u32, height: u32, mut data: Vec<u8>) -> Result<Self> {
        if data.len() != width as usize * height as usize {
            return Err(Error::invalid(
                "mask",
                format!("{} values for {}x{} pixels", data.len(), width, height),
            ));
        }
        for b in &mut data {
            *b = u8::from(*b != 0);
        }
        Ok(Mask {
            width,
            height,
            data,
        })
    }

    /// A mask from a predicate on `(u, v)`.
    pub fn from_fn(width: u32, height: u32, mut inside: impl FnMut(u32, u32) -> bool) -> Self {
        let mut data = Vec::with_capacity(width as usize * height as usize);
        for v in 0..height {
            for u in 0..width {
                data.push(u8::from(inside(u, v)));
            }
        }
        Mask {
            width,
            height,
            data,
        }
    }

    /// Width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }
    /// Height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }
    /// The bytes (0 or 1), row-major.
    pub fn data(&self) -> &[u8] {
        &self.data
    }
    /// Whether `(u, v)` is inside (false outside the image).
    #[inline]
    pub fn get(&self, u: u32, v: u32) -> bool {
        u < self.width
            && v < self.height
            && self.data[v as usize * self.width as usize + u as usize] != 0
    }
    /// Sets `(u, v)`; pixels outside the image are ignored.
    #[inline]
    pub fn set(&mut self, u: u32, v: u32, inside: bool) {
        if u < self.width && v < self.height {
            self.data[v as usize * self.width as usize + u as usize] = u8::from(inside);
        }
    }
    /// Number of pixels inside.
    pub fn count(&self) -> usize {
        self.data.iter().map(|&b| b as usize).sum()
    }
    /// Whether no pixel is inside.
    pub fn is_empty(&self) -> bool {
        self.data.iter().all(|&b| b == 0)
    }
    /// The tight bounding box of the inside pixels, `None` for an empty mask.
    pub fn bbox(&self) -> Option<PixelBox> {
        let w = self.width as usize;
        let mut b: Option<PixelBox> = None;
        for (v, row) in self.data.chunks_exact(w.max(1)).enumerate() {
            let Some(first) = row.iter().position(|&x| x != 0) else {
                continue;
            };
            let last = row.iter().rposition(|&x| x != 0).unwrap_or(first);
            let (v, first, last) = (v as u32, first as u32, last as u32);
            b = Some(match b {
                None => PixelBox {
                    u_min: first,
                    v_min: v,
                    u_max: last + 1,
                    v_max: v + 1,
                },
                Some(bb) => PixelBox {
                    u_min: bb.u_min.min(first),
                    v_min: bb.v_min,
                    u_max: bb.u_max.max(last + 1),
                    v_max: v + 1,
                },
            });
        }
        b
    }
    /// Row-major indices of the inside pixels.
    pub fn indices(&self) -> impl Iterator<Item = u32> + '_ {
        self.data
            .iter()
            .enumerate()
            .filter(|(_, b)| **b != 0)
            .map(|(i, _)| i as u32)
    }
    /// Intersection over union with another mask of the same size.
    pub fn iou(&self, other: &Mask) -> Result<f32> {
        self.check_same_size(other, "mask")?;
        let (mut inter, mut union) = (0usize, 0usize);
        for (a, b) in self.data.iter().zip(&other.data) {
            inter += (a & b) as usize;
            union += (a | b) as usize;
        }
        Ok(if union == 0 {
            1.0
        } else {
            inter as f32 / union as f32
        })
    }
    /// Pixel-wise OR with another mask of the same size.
    pub fn union_with(&mut self, other: &Mask) -> Result<()> {
        self.check_same_size(other, "mask")?;
        for (a, b) in self.data.iter_mut().zip(&other.data) {
            *a |= b;
        }
        Ok(())
    }

    /// The pixels of `window` as a mask of the window's size (pixels of the
    /// window outside this mask are outside).
    pub fn crop(&self, window: &PixelBox) -> Mask {
        Mask::from_fn(window.width(), window.height(), |u, v| {
            self.get(u + window.u_min, v + window.v_min)
        })
    }

    /// A `width × height` mask holding this one with its corner at
    /// `(u_min, v_min)`: the inverse of [`Mask::crop`] (pixels that fall
    /// outside are dropped).
    pub fn placed_at(&self, u_min: u32, v_min: u32, width: u32, height: u32) -> Mask {
        let mut out = Mask::new(width, height);
        for v in 0..self.height {
            for u in 0..self.width {
                if self.get(u, v) {
                    out.set(u + u_min, v + v_min, true);
                }
            }
        }
        out
    }

    /// Fails with [`Error::SizeMismatch`] unless `other` has this mask's size.
    pub fn check_same_size(&self, other: &Mask, what: &str) -> Result<()> {
        self.check_size(other.width, other.height, what)
    }

    /// Fails with [`Error::SizeMismatch`] unless this mask is `width × height`.
    pub fn check_size(&self, width: u32, height: u32, what: &str) -> Result<()> {
        if (self.width, self.height) != (width, height) {
            return Err(Error::SizeMismatch {
                what: what.into(),
                expected_width: width,
                expected_height: height,
                got_width: self.width,
                got_height: self.height,
            });
        }
        Ok(())
    }

    /// Decodes a PNG mask: any colour type; a pixel is inside when its first
    /// channel (or luma) is at least 128.
    pub fn from_png_bytes(bytes: &[u8]) -> Result<Self> {
        let img =
            image::load_from_memory_with_format(bytes, image::ImageFormat::Png).map_err(|e| {
                Error::Image {
                    what: "mask".into(),
                    reason: e.to_string(),
                }
            })?;
        let g = img.into_luma8();
        let (w, h) = g.dimensions();
        let data = g
            .into_raw()
            .into_iter()
            .map(|x| u8::from(x >= 128))
            .collect();
        Ok(Mask {
            width: w,
            height: h,
            data,
        })
    }

    /// Reads a PNG mask.
    pub fn load_png(path: impl AsRef<Path>) -> Result<Self> {
        let path = path.as_ref();
        Self::from_png_bytes(&read_bytes(path)?).map_err(|e| rename_image_error(e, path))
    }

    /// Encodes as an 8-bit PNG (255 = inside).
    pub fn to_png_bytes(&self) -> Result<Vec<u8>> {
        let img = image::GrayImage::from_raw(
            self.width,
            self.height,
            self.data.iter().map(|&b| b * 255).collect(),
        )
        .ok_or_else(|| Error::invalid("mask", "buffer size"))?;
        encode_png(&image::DynamicImage::ImageLuma8(img), "mask")
    }

    /// Writes an 8-bit PNG (255 = inside).
    pub fn save_png(&self, path: impl AsRef<Path>) -> Result<()> {
        write_file(path.as_ref(), &self.to_png_bytes()?)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bbox_and_count() {
        let m = Mask::from_fn(10, 8, |u, v| (2..5).contains(&u) && (3..7).contains(&v));
        assert_eq!(m.count(), 12);
        assert_eq!(
            m.bbox(),
            Some(PixelBox {
                u_min: 2,
                v_min: 3,
                u_max: 5,
                v_max: 7
            })
        );
        assert_eq!(Mask::new(4, 4).bbox(), None);
        let g = m.bbox().unwrap().grow(3, 10, 8);
        assert_eq!((g.u_min, g.v_min, g.u_max, g.v_max), (0, 0, 8, 8));
    }

    #[test]
    fn crop_and_place_back() {
        let m = Mask::from_fn(10, 8, |u, v| (u + 2 * v) % 3 == 0);
        let w = PixelBox {
            u_min: 3,
            v_min: 2,
            u_max: 9,
            v_max: 7,
        };
        let c = m.crop(&w);
        assert_eq!((c.width(), c.height()), (6, 5));
        assert_eq!(c.get(0, 0), m.get(3, 2));
        assert_eq!(c.get(5, 4), m.get(8, 6));
        let back = c.placed_at(w.u_min, w.v_min, 10, 8);
        let window = |u: u32, v: u32| (3..9).contains(&u) && (2..7).contains(&v);
        assert_eq!(
            back,
            Mask::from_fn(10, 8, |u, v| window(u, v) && m.get(u, v))
        );
        // a window past the edge reads outside; placing past it drops
        let edge = m.crop(&PixelBox {
            u_min: 8,
            v_min: 6,
            u_max: 12,
            v_max: 9,
        });
        assert!(!edge.get(3, 2));
        assert_eq!(
            edge.placed_at(8, 6, 10, 8),
            Mask::from_fn(10, 8, |u, v| u >= 8 && v >= 6 && m.get(u, v))
        );
    }

    #[test]
    fn png_round_trip_and_iou() {
        let m = Mask::from_fn(7, 5, |u, v| u + v < 5);
        let back = Mask::from_png_bytes(&m.to_png_bytes().unwrap()).unwrap();
        assert_eq!(m, back);
        assert_eq!(m.iou(&back).unwrap(), 1.0);
        let e = m.iou(&Mask::new(5, 5)).unwrap_err();
        assert!(matches!(e, Error::SizeMismatch { .. }));
        assert!(Mask::from_vec(2, 2, vec![1, 0, 3]).is_err());
    }
}
