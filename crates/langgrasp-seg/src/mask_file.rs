//! [`MaskFileSegmenter`]: masks a user produced elsewhere — any segmenter,
//! SAM, VLPart in Python, or by hand — read from PNG files. This is what
//! makes the pipeline usable on a real robot today.
//!
//! Two layouts are understood.
//!
//! **A folder of masks named by label** ([`MaskFileSegmenter::from_dir`]).
//! One 8-bit (or any) PNG per mask, the frame's size, a pixel inside when its
//! first channel is ≥ 128 (write 255 = inside, 0 = outside). The file name is
//!
//! ```text
//! <object>[_<k>][.<part>].png
//! ```
//!
//! * `<object>`: the canonical object name; a space may be written as `-` or `_`
//!   (`water-bottle.png` is "water bottle"); case does not matter;
//! * `_<k>`: the instance number for a second, third, … instance
//!   (`banana.png` is instance 0, `banana_1.png` instance 1, …);
//! * `.<part>`: the mask of that part of the instance
//!   (`hammer.handle.png`, `hammer_1.head.png`).
//!
//! A whole-object query answers each instance's `<object>[_k].png`, or the
//! union of its part masks when only those exist. A part query answers the
//! instances' `.<part>` files; when the object has files but none for the
//! part the answer is empty (the part was not found, so [`PartFallback`]
//! can fall back to the whole object). Every score is `1.0`, instances in
//! order of `k`. Files are read on every query, so another process may
//! rewrite them between frames. A PNG whose name breaks the scheme is a
//! [`SegError::BadMaskName`].
//!
//! **A label map and a JSON legend** ([`MaskFileSegmenter::from_label_map`]).
//! An 8- or 16-bit greyscale PNG whose pixel values are label ids (`0` =
//! background), and a legend listing what each id is:
//!
//! ```json
//! [
//!   {"id": 1, "object": "banana"},
//!   {"id": 2, "object": "banana", "instance": 1},
//!   {"id": 3, "object": "hammer", "part": "handle"},
//!   {"id": 4, "object": "hammer", "part": "head"}
//! ]
//! ```
//!
//! An instance's whole mask is the union of all its ids (with or without a
//! part), a part's mask the union of the ids naming that part. A pixel value
//! missing from the legend, a repeated or zero id are [`SegError::BadLegend`].
//!
//! In both layouts, asking for an object that has no mask at all is, by
//! default, a [`SegError::MissingLabel`] error (the files name what is in
//! view, so this is most likely a wrong name or a frame whose masks were not
//! written); [`MissingLabel::Empty`] turns it into "not in view". A mask of
//! the wrong size is [`langgrasp_core::Error::SizeMismatch`], an unreadable
//! file [`langgrasp_core::Error::Io`], a PNG that does not decode
//! [`langgrasp_core::Error::Image`].
//!
//! [`PartFallback`]: crate::PartFallback

use crate::error::SegError;
use langgrasp_core::{Error, Mask, PartSegmenter, Result, RgbdFrame, Segment, SegmentQuery};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// What a query for an object without any mask gives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MissingLabel {
    /// A [`SegError::MissingLabel`] error.
    #[default]
    Error,
    /// An empty answer (the object is not in view).
    Empty,
}

/// One id of a label-map legend.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LegendEntry {
    /// The pixel value (`1..=65535`).
    pub id: u16,
    /// Canonical object name.
    pub object: String,
    /// Instance number among the object's instances (default 0).
    #[serde(default)]
    pub instance: u32,
    /// The part these pixels show, absent for the object (or a part-less area).
    #[serde(default)]
    pub part: Option<String>,
}

#[derive(Debug, Clone)]
enum Source {
    Dir(PathBuf),
    LabelMap { map: PathBuf, legend: PathBuf },
}

/// Reads masks from PNG files (see the [module docs](self) for the layouts).
#[derive(Debug, Clone)]
pub struct MaskFileSegmenter {
    source: Source,
    missing: MissingLabel,
}

/// A parsed mask file name.
#[derive(Debug, Clone, PartialEq, Eq)]
struct MaskName {
    object: String,
    instance: u32,
    part: Option<String>,
}

/// Canonical form of a name for comparison: trimmed, lower case, `-` and `_`
/// as spaces, runs of spaces collapsed.
fn canon(s: &str) -> String {
    s.trim()
        .to_lowercase()
        .replace(['-', '_'], " ")
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
}

fn parse_name(file_name: &str) -> Result<Option<MaskName>, SegError> {
    let Some(stem) = file_name
        .strip_suffix(".png")
        .or_else(|| file_name.strip_suffix(".PNG"))
    else {
        return Ok(None);
    };
    let bad = |reason: &str| SegError::BadMaskName {
        name: file_name.into(),
        reason: reason.into(),
    };
    let mut pieces = stem.split('.');
    let head = pieces.next().unwrap_or_default();
    let part = pieces.next();
    if pieces.next().is_some() {
        return Err(bad(
            "more than one '.' before .png (use <object>[_<k>][.<part>].png)",
        ));
    }
    let (object, instance) = match head.rsplit_once('_') {
        Some((o, k)) if !k.is_empty() && k.bytes().all(|b| b.is_ascii_digit()) => {
            let k: u32 = k.parse().map_err(|_| bad("instance number too large"))?;
            (o, k)
        }
        _ => (head, 0),
    };
    let object = canon(object);
    if object.is_empty() {
        return Err(bad("empty object name"));
    }
    let part = match part {
        Some(p) => {
            let p = canon(p);
            if p.is_empty() {
                return Err(bad("empty part name after '.'"));
            }
            Some(p)
        }
        None => None,
    };
    Ok(Some(MaskName {
        object,
        instance,
        part,
    }))
}

impl MaskFileSegmenter {
    /// Masks from a folder of PNGs named `<object>[_<k>][.<part>].png`.
    pub fn from_dir(dir: impl Into<PathBuf>) -> Self {
        MaskFileSegmenter {
            source: Source::Dir(dir.into()),
            missing: MissingLabel::Error,
        }
    }

    /// Masks from a label-map PNG and its JSON legend.
    pub fn from_label_map(map_png: impl Into<PathBuf>, legend_json: impl Into<PathBuf>) -> Self {
        MaskFileSegmenter {
            source: Source::LabelMap {
                map: map_png.into(),
                legend: legend_json.into(),
            },
            missing: MissingLabel::Error,
        }
    }

    /// Sets what a query for an object without any mask gives.
    pub fn with_missing_label(mut self, missing: MissingLabel) -> Self {
        self.missing = missing;
        self
    }

    fn missing(&self, query: &SegmentQuery, where_: &Path) -> Result<Vec<Segment>> {
        match self.missing {
            MissingLabel::Empty => Ok(Vec::new()),
            MissingLabel::Error => Err(SegError::MissingLabel {
                label: query.object.clone(),
                source_name: where_.display().to_string(),
            }
            .into()),
        }
    }

    fn segment_dir(
        &self,
        dir: &Path,
        frame: &RgbdFrame,
        query: &SegmentQuery,
    ) -> Result<Vec<Segment>> {
        let (w, h) = (frame.intrinsics.width, frame.intrinsics.height);
        let entries = std::fs::read_dir(dir).map_err(|source| Error::Io {
            path: dir.display().to_string(),
            source,
        })?;
        let want_obj = canon(&query.object);
        let want_part = query.part.as_deref().map(canon);
        // instance -> (whole mask file, part files (all parts of the instance))
        let mut whole: BTreeMap<u32, PathBuf> = BTreeMap::new();
        let mut parts: BTreeMap<u32, Vec<(String, PathBuf)>> = BTreeMap::new();
        for entry in entries {
            let entry = entry.map_err(|source| Error::Io {
                path: dir.display().to_string(),
                source,
            })?;
            let file_name = entry.file_name();
            let Some(file_name) = file_name.to_str() else {
                continue;
            };
            let Some(name) = parse_name(file_name)? else {
                continue;
            };
            if name.object != want_obj {
                continue;
            }
            let path = entry.path();
            match name.part {
                None => {
                    whole.insert(name.instance, path);
                }
                Some(p) => parts.entry(name.instance).or_default().push((p, path)),
            }
        }
        if whole.is_empty() && parts.is_empty() {
            return self.missing(query, dir);
        }
        let load = |path: &Path| -> Result<Mask> {
            let m = Mask::load_png(path)?;
            m.check_size(w, h, &path.display().to_string())?;
            Ok(m)
        };
        let mut instances: Vec<u32> = whole.keys().chain(parts.keys()).copied().collect();
        instances.sort_unstable();
        instances.dedup();
        let mut out = Vec::new();
        for k in instances {
            let mask = match &want_part {
                Some(p) => {
                    let files: Vec<&PathBuf> = parts
                        .get(&k)
                        .into_iter()
                        .flatten()
                        .filter(|(name, _)| name == p)
                        .map(|(_, path)| path)
                        .collect();
                    if files.is_empty() {
                        continue;
                    }
                    union_of(files.into_iter().map(|f| load(f)), w, h)?
                }
                None => match whole.get(&k) {
                    Some(f) => load(f)?,
                    None => union_of(
                        parts.get(&k).into_iter().flatten().map(|(_, f)| load(f)),
                        w,
                        h,
                    )?,
                },
            };
            if !mask.is_empty() {
                out.push(segment(query, mask, 1.0));
            }
        }
        Ok(out)
    }

    fn segment_label_map(
        &self,
        map: &Path,
        legend_path: &Path,
        frame: &RgbdFrame,
        query: &SegmentQuery,
    ) -> Result<Vec<Segment>> {
        let (w, h) = (frame.intrinsics.width, frame.intrinsics.height);
        let legend = load_legend(legend_path)?;
        let want_obj = canon(&query.object);
        let mine: Vec<&LegendEntry> = legend
            .iter()
            .filter(|e| canon(&e.object) == want_obj)
            .collect();
        if mine.is_empty() {
            return self.missing(query, legend_path);
        }
        let (mw, mh, ids) = load_label_map(map)?;
        if (mw, mh) != (w, h) {
            return Err(Error::SizeMismatch {
                what: map.display().to_string(),
                expected_width: w,
                expected_height: h,
                got_width: mw,
                got_height: mh,
            });
        }
        let mut known = vec![false; 65536];
        known[0] = true;
        for e in &legend {
            known[e.id as usize] = true;
        }
        if let Some(bad) = ids.iter().find(|&&id| !known[id as usize]) {
            return Err(SegError::BadLegend {
                path: legend_path.display().to_string(),
                reason: format!(
                    "label map {} holds id {bad}, which the legend does not list",
                    map.display()
                ),
            }
            .into());
        }
        let want_part = query.part.as_deref().map(canon);
        let mut instances: Vec<u32> = mine.iter().map(|e| e.instance).collect();
        instances.sort_unstable();
        instances.dedup();
        let mut out = Vec::new();
        for k in instances {
            let mut sel = vec![false; 65536];
            let mut any = false;
            for e in mine.iter().filter(|e| e.instance == k) {
                let ok = match &want_part {
                    None => true,
                    Some(p) => e.part.as_deref().map(canon).as_ref() == Some(p),
                };
                if ok {
                    sel[e.id as usize] = true;
                    any = true;
                }
            }
            if !any {
                continue;
            }
            let mask = Mask::from_vec(
                w,
                h,
                ids.iter().map(|&id| u8::from(sel[id as usize])).collect(),
            )?;
            if !mask.is_empty() {
                out.push(segment(query, mask, 1.0));
            }
        }
        Ok(out)
    }
}

fn segment(query: &SegmentQuery, mask: Mask, score: f32) -> Segment {
    Segment {
        object: query.object.clone(),
        part: query.part.clone(),
        mask,
        score,
        part_fallback: false,
    }
}

fn union_of(masks: impl Iterator<Item = Result<Mask>>, w: u32, h: u32) -> Result<Mask> {
    let mut acc = Mask::new(w, h);
    for m in masks {
        acc.union_with(&m?)?;
    }
    Ok(acc)
}

/// Reads and checks a legend: ids non-zero and unique, names non-empty.
pub fn load_legend(path: &Path) -> Result<Vec<LegendEntry>> {
    let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
        path: path.display().to_string(),
        source,
    })?;
    let legend: Vec<LegendEntry> = serde_json::from_str(&text).map_err(|e| Error::Json {
        what: path.display().to_string(),
        reason: e.to_string(),
    })?;
    let bad = |reason: String| -> Error {
        SegError::BadLegend {
            path: path.display().to_string(),
            reason,
        }
        .into()
    };
    let mut seen = std::collections::BTreeSet::new();
    for e in &legend {
        if e.id == 0 {
            return Err(bad("id 0 is the background and cannot be listed".into()));
        }
        if !seen.insert(e.id) {
            return Err(bad(format!("id {} is listed twice", e.id)));
        }
        if canon(&e.object).is_empty() || e.part.as_deref().is_some_and(|p| canon(p).is_empty()) {
            return Err(bad(format!("id {} has an empty name", e.id)));
        }
    }
    Ok(legend)
}

/// Reads an 8- or 16-bit greyscale label map: `(width, height, ids)`.
pub fn load_label_map(path: &Path) -> Result<(u32, u32, Vec<u16>)> {
    let bytes = std::fs::read(path).map_err(|source| Error::Io {
        path: path.display().to_string(),
        source,
    })?;
    let img =
        image::load_from_memory_with_format(&bytes, image::ImageFormat::Png).map_err(|e| {
            Error::Image {
                what: path.display().to_string(),
                reason: e.to_string(),
            }
        })?;
    match img {
        image::DynamicImage::ImageLuma8(g) => {
            let (w, h) = g.dimensions();
            Ok((w, h, g.into_raw().into_iter().map(u16::from).collect()))
        }
        image::DynamicImage::ImageLuma16(g) => {
            let (w, h) = g.dimensions();
            Ok((w, h, g.into_raw()))
        }
        other => Err(Error::Image {
            what: path.display().to_string(),
            reason: format!(
                "a label map must be 8- or 16-bit greyscale, found {:?}",
                other.color()
            ),
        }),
    }
}

impl PartSegmenter for MaskFileSegmenter {
    fn name(&self) -> &str {
        "mask-files"
    }

    fn segment(&self, frame: &RgbdFrame, query: &SegmentQuery) -> Result<Vec<Segment>> {
        match &self.source {
            Source::Dir(d) => self.segment_dir(d, frame, query),
            Source::LabelMap { map, legend } => self.segment_label_map(map, legend, frame, query),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names() {
        let p = |s: &str| parse_name(s).unwrap().unwrap();
        assert_eq!(
            p("banana.png"),
            MaskName {
                object: "banana".into(),
                instance: 0,
                part: None
            }
        );
        assert_eq!(p("banana_1.png").instance, 1);
        let h = p("Hammer_2.handle.png");
        assert_eq!(
            (h.object.as_str(), h.instance, h.part.as_deref()),
            ("hammer", 2, Some("handle"))
        );
        assert_eq!(p("water-bottle.cap.png").object, "water bottle");
        assert_eq!(p("fruit knife.png").object, "fruit knife");
        // A trailing non-number is part of the name.
        assert_eq!(p("cell_phone.png").object, "cell phone");
        assert!(parse_name("notes.txt").unwrap().is_none());
        assert!(matches!(
            parse_name("a.b.c.png"),
            Err(SegError::BadMaskName { .. })
        ));
        assert!(matches!(
            parse_name("_1.png"),
            Err(SegError::BadMaskName { .. })
        ));
        assert!(matches!(
            parse_name("mug..png"),
            Err(SegError::BadMaskName { .. })
        ));
    }
}
