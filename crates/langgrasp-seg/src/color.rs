//! [`ColorSegmenter`]: objects by colour, for real frames without a model.
//!
//! Each pixel's RGB is converted to HSV (hue `h` in degrees `[0, 360)`,
//! saturation `s` and value `v` in `[0, 1]`):
//!
//! ```text
//! v = max(r, g, b),   s = (v − min(r, g, b)) / v,
//! h = 60° · ((g − b)/Δ mod 6 | (b − r)/Δ + 2 | (r − g)/Δ + 4)   for max = r | g | b
//! ```
//!
//! A named colour is a union of [`HsvRange`]s; the pixels in it are cleaned
//! by a morphological opening (specks) and closing (cracks, printed text),
//! split into connected components, holes filled, and each component of at
//! least `min_area_px` pixels becomes an instance scored
//! `1 − exp(−area / area_scale_px)` (bigger blobs are more likely the object
//! than stray patches of the same colour).
//!
//! The colour of a query comes from, in order: a colour word among the
//! query's attributes (whole-object queries only), the object colour table
//! (`"banana" → "yellow"`, and `"object.part"` keys for parts), else the
//! query fails with [`SegError::NoColour`]. A part without an entry gives an
//! empty answer (the part is "not found"; [`PartFallback`] then falls back to
//! the whole object).
//!
//! The default palette was tuned on the shared RealSense frames (the yellow
//! banana, the orange drill, the red box of `graspnet_example`); colour
//! thresholds depend on camera and light, so every range can be replaced
//! ([`ColorSegmenter::from_json_str`]).
//!
//! [`PartFallback`]: crate::PartFallback

use crate::error::SegError;
use crate::morph::{self, Connectivity};
use langgrasp_core::{
    Error, Mask, PartSegmenter, Result, RgbImage, RgbdFrame, Segment, SegmentQuery,
};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// RGB (0..255 each) to HSV: hue in degrees `[0, 360)`, saturation and value
/// in `[0, 1]` (see the [module docs](self)). Greys have hue 0.
pub fn rgb_to_hsv(rgb: [u8; 3]) -> (f32, f32, f32) {
    let [r, g, b] = rgb.map(|c| f32::from(c) / 255.0);
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let d = max - min;
    let v = max;
    let s = if max > 0.0 { d / max } else { 0.0 };
    let h = if d <= 0.0 {
        0.0
    } else if max == r {
        60.0 * ((g - b) / d).rem_euclid(6.0)
    } else if max == g {
        60.0 * ((b - r) / d + 2.0)
    } else {
        60.0 * ((r - g) / d + 4.0)
    };
    (h.rem_euclid(360.0), s, v)
}

/// A box in HSV space. The hue interval is `[hue_min_deg, hue_max_deg)` and
/// wraps through 0° when `hue_min_deg > hue_max_deg` (reds); `0..360` is any hue.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HsvRange {
    /// First hue inside, degrees.
    pub hue_min_deg: f32,
    /// First hue outside, degrees.
    pub hue_max_deg: f32,
    /// Least saturation inside.
    #[serde(default)]
    pub sat_min: f32,
    /// Greatest saturation inside.
    #[serde(default = "one")]
    pub sat_max: f32,
    /// Least value (brightness) inside.
    #[serde(default)]
    pub val_min: f32,
    /// Greatest value inside.
    #[serde(default = "one")]
    pub val_max: f32,
}

fn one() -> f32 {
    1.0
}

impl HsvRange {
    /// A hue interval with saturation and value bounds from below.
    pub const fn hue(hue_min_deg: f32, hue_max_deg: f32, sat_min: f32, val_min: f32) -> Self {
        HsvRange {
            hue_min_deg,
            hue_max_deg,
            sat_min,
            sat_max: 1.0,
            val_min,
            val_max: 1.0,
        }
    }

    /// Whether an HSV triple lies inside.
    #[inline]
    pub fn contains(&self, h: f32, s: f32, v: f32) -> bool {
        let hue_ok = if self.hue_min_deg <= self.hue_max_deg {
            h >= self.hue_min_deg && h < self.hue_max_deg
        } else {
            h >= self.hue_min_deg || h < self.hue_max_deg
        };
        hue_ok && s >= self.sat_min && s <= self.sat_max && v >= self.val_min && v <= self.val_max
    }

    fn validate(&self, name: &str) -> Result<(), SegError> {
        let nums = [
            self.hue_min_deg,
            self.hue_max_deg,
            self.sat_min,
            self.sat_max,
            self.val_min,
            self.val_max,
        ];
        let bad = |reason: &str| {
            Err(SegError::BadColour {
                name: name.into(),
                reason: reason.into(),
            })
        };
        if !nums.iter().all(|x| x.is_finite()) {
            return bad("a bound is not finite");
        }
        if !(0.0..=360.0).contains(&self.hue_min_deg) || !(0.0..=360.0).contains(&self.hue_max_deg)
        {
            return bad("hue bounds must lie in 0..=360 degrees");
        }
        if self.sat_min > self.sat_max || self.val_min > self.val_max {
            return bad("a lower bound exceeds its upper bound");
        }
        Ok(())
    }
}

/// A colour name and the HSV ranges it covers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NamedColor {
    /// The colour word ("yellow").
    pub name: String,
    /// Other words for it ("gray" for "grey").
    #[serde(default)]
    pub aliases: Vec<String>,
    /// The union of these ranges is the colour.
    pub ranges: Vec<HsvRange>,
}

impl NamedColor {
    /// Whether an RGB pixel has this colour.
    pub fn contains_rgb(&self, rgb: [u8; 3]) -> bool {
        let (h, s, v) = rgb_to_hsv(rgb);
        self.ranges.iter().any(|r| r.contains(h, s, v))
    }

    fn answers_to(&self, word: &str) -> bool {
        self.name.eq_ignore_ascii_case(word)
            || self.aliases.iter().any(|a| a.eq_ignore_ascii_case(word))
    }
}

/// A set of named colours.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Palette {
    /// The colours.
    pub colors: Vec<NamedColor>,
}

impl Default for Palette {
    /// Red, orange, yellow, green, blue, purple, pink, brown, white, grey, black.
    fn default() -> Self {
        let c = |name: &str, aliases: &[&str], ranges: Vec<HsvRange>| NamedColor {
            name: name.into(),
            aliases: aliases.iter().map(|s| s.to_string()).collect(),
            ranges,
        };
        Palette {
            colors: vec![
                c("red", &[], vec![HsvRange::hue(330.0, 2.0, 0.4, 0.3)]),
                c("orange", &[], vec![HsvRange::hue(2.0, 22.0, 0.35, 0.8)]),
                c("yellow", &[], vec![HsvRange::hue(33.0, 65.0, 0.3, 0.45)]),
                c("green", &[], vec![HsvRange::hue(65.0, 165.0, 0.35, 0.25)]),
                c("blue", &[], vec![HsvRange::hue(195.0, 255.0, 0.6, 0.3)]),
                c(
                    "purple",
                    &["violet"],
                    vec![HsvRange::hue(255.0, 300.0, 0.3, 0.25)],
                ),
                c("pink", &[], vec![HsvRange::hue(300.0, 330.0, 0.25, 0.5)]),
                c(
                    "brown",
                    &[],
                    vec![HsvRange {
                        hue_min_deg: 10.0,
                        hue_max_deg: 40.0,
                        sat_min: 0.4,
                        sat_max: 1.0,
                        val_min: 0.15,
                        val_max: 0.6,
                    }],
                ),
                c(
                    "white",
                    &[],
                    vec![HsvRange {
                        hue_min_deg: 0.0,
                        hue_max_deg: 360.0,
                        sat_min: 0.0,
                        sat_max: 0.15,
                        val_min: 0.8,
                        val_max: 1.0,
                    }],
                ),
                c(
                    "grey",
                    &["gray", "silver"],
                    vec![HsvRange {
                        hue_min_deg: 0.0,
                        hue_max_deg: 360.0,
                        sat_min: 0.0,
                        sat_max: 0.15,
                        val_min: 0.2,
                        val_max: 0.8,
                    }],
                ),
                c(
                    "black",
                    &[],
                    vec![HsvRange {
                        hue_min_deg: 0.0,
                        hue_max_deg: 360.0,
                        sat_min: 0.0,
                        sat_max: 1.0,
                        val_min: 0.0,
                        val_max: 0.2,
                    }],
                ),
            ],
        }
    }
}

impl Palette {
    /// The colour a word names, if any.
    pub fn get(&self, word: &str) -> Option<&NamedColor> {
        let word = word.trim();
        self.colors.iter().find(|c| c.answers_to(word))
    }

    /// The first colour word among `attributes` (each split into words).
    pub fn find_in<'a>(&'a self, attributes: &[String]) -> Option<&'a NamedColor> {
        attributes
            .iter()
            .flat_map(|a| a.split(|c: char| !c.is_alphanumeric()))
            .find_map(|w| self.get(w))
    }

    /// The pixels of `rgb` that have `color`.
    pub fn mask_of(color: &NamedColor, rgb: &RgbImage) -> Mask {
        Mask::from_fn(rgb.width(), rgb.height(), |u, v| {
            color.contains_rgb(rgb.get_pixel(u, v).0)
        })
    }

    /// The fraction of `mask`'s pixels that have `color` (`0` for an empty
    /// mask or one of another size).
    pub fn fraction(color: &NamedColor, rgb: &RgbImage, mask: &Mask) -> f32 {
        if mask.width() != rgb.width() || mask.height() != rgb.height() {
            return 0.0;
        }
        let w = rgb.width();
        let (mut n, mut hit) = (0usize, 0usize);
        for i in mask.indices() {
            n += 1;
            let px = rgb.get_pixel(i % w, i / w).0;
            hit += usize::from(color.contains_rgb(px));
        }
        if n == 0 { 0.0 } else { hit as f32 / n as f32 }
    }

    fn validate(&self) -> Result<(), SegError> {
        for c in &self.colors {
            if c.ranges.is_empty() {
                return Err(SegError::BadColour {
                    name: c.name.clone(),
                    reason: "no HSV range".into(),
                });
            }
            for r in &c.ranges {
                r.validate(&c.name)?;
            }
        }
        Ok(())
    }
}

/// Segments objects by colour (see the [module docs](self)).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ColorSegmenter {
    /// The named colours.
    pub palette: Palette,
    /// Object (or `"object.part"`) → colour name.
    pub object_colors: BTreeMap<String, String>,
    /// Components smaller than this (pixels) are dropped.
    pub min_area_px: usize,
    /// Opening radius (pixels) against specks, `0` for none.
    pub open_radius_px: f32,
    /// Closing radius (pixels) against cracks, `0` for none.
    pub close_radius_px: f32,
    /// Whether holes in a component are filled.
    pub fill_holes: bool,
    /// Pixel connectivity of a component.
    pub connectivity: Connectivity,
    /// Area (pixels) at which the score reaches `1 − 1/e`.
    pub area_scale_px: f32,
}

impl Default for ColorSegmenter {
    fn default() -> Self {
        let object_colors = [
            ("banana", "yellow"),
            ("orange", "orange"),
            ("carrot", "orange"),
            ("apple", "red"),
            ("drill", "orange"),
            ("power drill", "orange"),
        ]
        .into_iter()
        .map(|(a, b)| (a.to_string(), b.to_string()))
        .collect();
        ColorSegmenter {
            palette: Palette::default(),
            object_colors,
            min_area_px: 200,
            open_radius_px: 1.5,
            close_radius_px: 2.0,
            fill_holes: true,
            connectivity: Connectivity::Eight,
            area_scale_px: 1500.0,
        }
    }
}

impl ColorSegmenter {
    /// The default palette and object colours.
    pub fn new() -> Self {
        ColorSegmenter::default()
    }

    /// A configuration from JSON (the fields of this struct; absent ones keep
    /// their defaults), validated.
    pub fn from_json_str(text: &str) -> Result<Self> {
        let s: ColorSegmenter = serde_json::from_str(text).map_err(|e| Error::Json {
            what: "colour segmenter config".into(),
            reason: e.to_string(),
        })?;
        s.validate()?;
        Ok(s)
    }

    /// Sets (or replaces) the colour of an object or `"object.part"`.
    pub fn with_object_color(
        mut self,
        object: impl Into<String>,
        color: impl Into<String>,
    ) -> Self {
        self.object_colors
            .insert(object.into().trim().to_lowercase(), color.into());
        self
    }

    /// Checks the palette and that every object colour names a palette colour.
    pub fn validate(&self) -> Result<(), SegError> {
        self.palette.validate()?;
        for (obj, col) in &self.object_colors {
            if self.palette.get(col).is_none() {
                return Err(SegError::BadColour {
                    name: col.clone(),
                    reason: format!("object '{obj}' names a colour the palette lacks"),
                });
            }
        }
        let sane = self.area_scale_px.is_finite()
            && self.area_scale_px > 0.0
            && self.open_radius_px.is_finite()
            && self.close_radius_px.is_finite();
        if !sane {
            return Err(SegError::BadColour {
                name: "(segmenter)".into(),
                reason: "area_scale_px must be positive, radii finite".into(),
            });
        }
        Ok(())
    }

    /// The colour used for `query`, `None` when a part has no colour entry.
    fn color_for(&self, query: &SegmentQuery) -> Result<Option<&NamedColor>, SegError> {
        let obj = query.object.trim().to_lowercase();
        let lookup = |key: &str| -> Result<Option<&NamedColor>, SegError> {
            match self.object_colors.get(key) {
                None => Ok(None),
                Some(c) => self
                    .palette
                    .get(c)
                    .map(Some)
                    .ok_or_else(|| SegError::BadColour {
                        name: c.clone(),
                        reason: format!("'{key}' names a colour the palette lacks"),
                    }),
            }
        };
        if let Some(part) = &query.part {
            return lookup(&format!("{obj}.{}", part.trim().to_lowercase()));
        }
        if let Some(c) = self.palette.find_in(&query.attributes) {
            return Ok(Some(c));
        }
        lookup(&obj)?.map(Some).ok_or(SegError::NoColour {
            object: query.object.clone(),
        })
    }

    /// The instances of one colour in an image, best first, as
    /// `(mask, score)`.
    pub fn instances_of(&self, color: &NamedColor, rgb: &RgbImage) -> Vec<(Mask, f32)> {
        let raw = Palette::mask_of(color, rgb);
        let cleaned = morph::close(
            &morph::open(&raw, self.open_radius_px),
            self.close_radius_px,
        );
        let mut out: Vec<(Mask, f32)> =
            morph::connected_components(&cleaned, self.connectivity, self.min_area_px)
                .into_iter()
                .map(|m| {
                    let m = if self.fill_holes {
                        morph::fill_holes(&m)
                    } else {
                        m
                    };
                    let score = 1.0 - (-(m.count() as f32) / self.area_scale_px).exp();
                    (m, score)
                })
                .collect();
        out.sort_by(|a, b| b.1.total_cmp(&a.1));
        out
    }
}

impl PartSegmenter for ColorSegmenter {
    fn name(&self) -> &str {
        "color"
    }

    fn segment(&self, frame: &RgbdFrame, query: &SegmentQuery) -> Result<Vec<Segment>> {
        let Some(color) = self.color_for(query)? else {
            return Ok(Vec::new());
        };
        Ok(self
            .instances_of(color, &frame.rgb)
            .into_iter()
            .map(|(mask, score)| Segment {
                object: query.object.clone(),
                part: query.part.clone(),
                mask,
                score,
                part_fallback: false,
            })
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hsv_conversion() {
        let close = |a: (f32, f32, f32), b: (f32, f32, f32)| {
            (a.0 - b.0).abs() < 0.5 && (a.1 - b.1).abs() < 1e-3 && (a.2 - b.2).abs() < 1e-3
        };
        assert!(close(rgb_to_hsv([255, 0, 0]), (0.0, 1.0, 1.0)));
        assert!(close(rgb_to_hsv([0, 255, 0]), (120.0, 1.0, 1.0)));
        assert!(close(rgb_to_hsv([0, 0, 255]), (240.0, 1.0, 1.0)));
        assert!(close(rgb_to_hsv([255, 255, 0]), (60.0, 1.0, 1.0)));
        assert!(close(rgb_to_hsv([255, 0, 128]), (329.9, 1.0, 1.0)));
        assert!(close(
            rgb_to_hsv([128, 128, 128]),
            (0.0, 0.0, 128.0 / 255.0)
        ));
        // Wrapping hue range.
        let red = HsvRange::hue(330.0, 10.0, 0.2, 0.2);
        assert!(red.contains(355.0, 0.5, 0.5) && red.contains(5.0, 0.5, 0.5));
        assert!(!red.contains(20.0, 0.5, 0.5) && !red.contains(355.0, 0.1, 0.5));
    }

    #[test]
    fn config_validation() {
        assert!(ColorSegmenter::from_json_str(r#"{"min_area_px": 10}"#).is_ok());
        let e =
            ColorSegmenter::from_json_str(r#"{"object_colors": {"banana": "mauve"}}"#).unwrap_err();
        assert!(matches!(
            e.downcast_backend::<SegError>(),
            Some(SegError::BadColour { .. })
        ));
        assert!(ColorSegmenter::from_json_str(r#"{"nonsense": 1}"#).is_err());
    }
}
