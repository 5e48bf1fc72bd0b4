//! Pre- and postprocessing for dense segmentation networks: the image
//! tensor a network wants, and instances from the per-pixel logits it gives.
//! Used by the ONNX segmenter; free of any runtime, so also usable with
//! another inference engine.
//!
//! Preprocessing (per channel `c`, with the network's input size):
//!
//! ```text
//! x[c, v, u] = (resize(rgb)[v, u, c] · scale − mean[c]) / std[c]
//! ```
//!
//! (CLIPSeg: `scale = 1/255`, CLIP's mean `(0.4815, 0.4578, 0.4082)` and std
//! `(0.2686, 0.2613, 0.2758)`, 352 × 352, NCHW, RGB.)
//!
//! Postprocessing: the logit map is upsampled to the frame with bilinear
//! interpolation at pixel centres (PyTorch's `align_corners = false`),
//! `u_src = (u + ½) · w_src / w_dst − ½`, turned into probabilities
//! `p = σ(logit) = 1 / (1 + e^{−logit})`, thresholded (`p ≥ threshold`),
//! split into connected components, and each component scored by its mean
//! probability.

use crate::morph::{self, Connectivity};
use langgrasp_core::{Mask, RgbImage};
use serde::{Deserialize, Serialize};

/// The order of the colour channels in the input tensor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ChannelOrder {
    /// Red, green, blue (PyTorch / Hugging Face models).
    #[default]
    Rgb,
    /// Blue, green, red (OpenCV-trained models).
    Bgr,
}

/// The memory layout of the image tensor.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Layout {
    /// `[1, 3, height, width]`.
    #[default]
    Nchw,
    /// `[1, height, width, 3]`.
    Nhwc,
}

/// Pixel normalisation: `(value · scale − mean[c]) / std[c]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Normalization {
    /// Multiplies the 8-bit value first (`1/255` maps to 0..1).
    pub scale: f32,
    /// Per-channel mean, in the tensor's channel order.
    pub mean: [f32; 3],
    /// Per-channel standard deviation, in the tensor's channel order.
    pub std: [f32; 3],
}

impl Normalization {
    /// CLIP's normalisation (CLIPSeg uses it).
    pub const CLIP: Normalization = Normalization {
        scale: 1.0 / 255.0,
        mean: [0.481_454_66, 0.457_827_5, 0.408_210_73],
        std: [0.268_629_54, 0.261_302_6, 0.275_777_1],
    };
    /// ImageNet's normalisation.
    pub const IMAGENET: Normalization = Normalization {
        scale: 1.0 / 255.0,
        mean: [0.485, 0.456, 0.406],
        std: [0.229, 0.224, 0.225],
    };

    /// Whether every number is finite and every std positive.
    pub fn is_valid(&self) -> bool {
        self.scale.is_finite()
            && self.mean.iter().all(|m| m.is_finite())
            && self.std.iter().all(|s| s.is_finite() && *s > 0.0)
    }
}

impl Default for Normalization {
    fn default() -> Self {
        Normalization::CLIP
    }
}

/// The network input: `rgb` resized to `width × height` (bilinear, the
/// `image` crate's triangle filter), normalised, in `order` and `layout`.
pub fn image_tensor(
    rgb: &RgbImage,
    width: u32,
    height: u32,
    norm: &Normalization,
    order: ChannelOrder,
    layout: Layout,
) -> Vec<f32> {
    let resized;
    let img = if rgb.dimensions() == (width, height) {
        rgb
    } else {
        resized =
            image::imageops::resize(rgb, width, height, image::imageops::FilterType::Triangle);
        &resized
    };
    let (w, h) = (width as usize, height as usize);
    let mut out = vec![0.0f32; 3 * w * h];
    for (i, px) in img.pixels().enumerate() {
        let rgb = px.0;
        let src = match order {
            ChannelOrder::Rgb => [rgb[0], rgb[1], rgb[2]],
            ChannelOrder::Bgr => [rgb[2], rgb[1], rgb[0]],
        };
        for c in 0..3 {
            let x = (f32::from(src[c]) * norm.scale - norm.mean[c]) / norm.std[c];
            match layout {
                Layout::Nchw => out[c * w * h + i] = x,
                Layout::Nhwc => out[i * 3 + c] = x,
            }
        }
    }
    out
}

/// Bilinear resampling of a row-major `src_w × src_h` map to `dst_w × dst_h`
/// at pixel centres (`align_corners = false`, edges clamped).
pub fn upsample_bilinear(
    src: &[f32],
    src_w: usize,
    src_h: usize,
    dst_w: usize,
    dst_h: usize,
) -> Vec<f32> {
    if src_w == 0 || src_h == 0 || src.len() < src_w * src_h {
        return vec![0.0; dst_w * dst_h];
    }
    let axis = |dst: usize, src_n: usize| -> Vec<(usize, usize, f32)> {
        let scale = src_n as f32 / dst as f32;
        (0..dst)
            .map(|i| {
                let x = ((i as f32 + 0.5) * scale - 0.5).clamp(0.0, (src_n - 1) as f32);
                let x0 = x.floor() as usize;
                let x1 = (x0 + 1).min(src_n - 1);
                (x0, x1, x - x0 as f32)
            })
            .collect()
    };
    let xs = axis(dst_w, src_w);
    let ys = axis(dst_h, src_h);
    let mut out = Vec::with_capacity(dst_w * dst_h);
    for &(y0, y1, fy) in &ys {
        let (r0, r1) = (&src[y0 * src_w..], &src[y1 * src_w..]);
        for &(x0, x1, fx) in &xs {
            let top = r0[x0] + (r0[x1] - r0[x0]) * fx;
            let bot = r1[x0] + (r1[x1] - r1[x0]) * fx;
            out.push(top + (bot - top) * fy);
        }
    }
    out
}

/// The logistic function `σ(x) = 1 / (1 + e^{−x})`.
#[inline]
pub fn sigmoid(x: f32) -> f32 {
    1.0 / (1.0 + (-x).exp())
}

/// How instances are cut out of a probability map.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct InstanceParams {
    /// A pixel is inside when its probability is at least this.
    pub threshold: f32,
    /// Components with fewer pixels (at frame resolution) are dropped.
    pub min_area_px: usize,
    /// Pixel connectivity of an instance.
    pub connectivity: Connectivity,
    /// Whether holes inside a component are filled.
    pub fill_holes: bool,
}

impl Default for InstanceParams {
    fn default() -> Self {
        InstanceParams {
            threshold: 0.5,
            min_area_px: 64,
            connectivity: Connectivity::Eight,
            fill_holes: false,
        }
    }
}

/// Instances of a frame-sized probability map: thresholded, split into
/// connected components, each with its mean probability as the score; best
/// score first.
pub fn instances_from_probabilities(
    prob: &[f32],
    width: u32,
    height: u32,
    params: &InstanceParams,
) -> Vec<(Mask, f32)> {
    let n = width as usize * height as usize;
    if prob.len() != n {
        return Vec::new();
    }
    let fg = Mask::from_fn(width, height, |u, v| {
        prob[v as usize * width as usize + u as usize] >= params.threshold
    });
    let mut out: Vec<(Mask, f32)> =
        morph::connected_components(&fg, params.connectivity, params.min_area_px)
            .into_iter()
            .map(|m| {
                let m = if params.fill_holes {
                    morph::fill_holes(&m)
                } else {
                    m
                };
                let (sum, cnt) = m.indices().fold((0.0f64, 0usize), |(s, c), i| {
                    (s + f64::from(prob[i as usize]), c + 1)
                });
                let score = if cnt == 0 {
                    0.0
                } else {
                    (sum / cnt as f64) as f32
                };
                (m, score)
            })
            .collect();
    out.sort_by(|a, b| b.1.total_cmp(&a.1));
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tensor_layout_and_channel_order() {
        let mut img = RgbImage::new(2, 1);
        img.put_pixel(0, 0, image::Rgb([255, 0, 0]));
        img.put_pixel(1, 0, image::Rgb([0, 0, 255]));
        let norm = Normalization {
            scale: 1.0 / 255.0,
            mean: [0.5; 3],
            std: [0.5; 3],
        };
        let nchw = image_tensor(&img, 2, 1, &norm, ChannelOrder::Rgb, Layout::Nchw);
        // R plane, G plane, B plane.
        assert_eq!(nchw, vec![1.0, -1.0, -1.0, -1.0, -1.0, 1.0]);
        let nhwc = image_tensor(&img, 2, 1, &norm, ChannelOrder::Bgr, Layout::Nhwc);
        // Pixel 0 as B, G, R; then pixel 1.
        assert_eq!(nhwc, vec![-1.0, -1.0, 1.0, 1.0, -1.0, -1.0]);
        let resized = image_tensor(&img, 4, 2, &norm, ChannelOrder::Rgb, Layout::Nchw);
        assert_eq!(resized.len(), 24);
    }

    #[test]
    fn upsampling_matches_align_corners_false() {
        // PyTorch: F.interpolate([[0, 1]], size=4, mode="linear",
        // align_corners=False) = [0, 0.25, 0.75, 1].
        let up = upsample_bilinear(&[0.0, 1.0], 2, 1, 4, 1);
        let want = [0.0, 0.25, 0.75, 1.0];
        for (a, b) in up.iter().zip(want) {
            assert!((a - b).abs() < 1e-6, "{up:?}");
        }
        let same = upsample_bilinear(&[1.0, 2.0, 3.0, 4.0], 2, 2, 2, 2);
        assert_eq!(same, vec![1.0, 2.0, 3.0, 4.0]);
    }

    #[test]
    fn instances_and_scores() {
        let (w, h) = (20u32, 10u32);
        let prob: Vec<f32> = (0..w * h)
            .map(|i| {
                let (u, v) = (i % w, i / w);
                if u < 5 && v < 5 {
                    0.9
                } else if u >= 12 && v >= 3 {
                    0.6
                } else {
                    0.1
                }
            })
            .collect();
        let params = InstanceParams {
            min_area_px: 4,
            ..InstanceParams::default()
        };
        let inst = instances_from_probabilities(&prob, w, h, &params);
        assert_eq!(inst.len(), 2);
        assert_eq!(inst[0].0.count(), 25);
        assert!((inst[0].1 - 0.9).abs() < 1e-6);
        assert_eq!(inst[1].0.count(), 8 * 7);
        assert!((sigmoid(0.0) - 0.5).abs() < 1e-7);
    }
}
