//! Combinators over any [`PartSegmenter`]: pick the instance the plan's
//! attributes describe ([`AttributeSelect`]), fall back from a part to the
//! whole object ([`PartFallback`]), try several segmenters in turn
//! ([`FirstNonEmpty`]).
//!
//! A typical stack: `AttributeSelect::new(PartFallback::new(PartByExclusion::new(segmenter, config)))`
//! ([`PartByExclusion`](crate::PartByExclusion): a missed part as the object less its other parts).

use crate::color::Palette;
use langgrasp_core::{PartSegmenter, Result, RgbdFrame, Segment, SegmentQuery};
use nalgebra::Point3;

/// One thing an attribute says about the wanted instance.
#[derive(Debug, Clone, PartialEq)]
pub enum Cue {
    /// Smallest image column of the mask centroid (the camera's left).
    Left,
    /// Largest image column.
    Right,
    /// Closest to the horizontal middle of the candidates.
    Centre,
    /// Highest: largest world `z` (gravity up) of the centroid, or smallest
    /// image row when depth is missing ("top shelf", "upper").
    Top,
    /// Lowest ("bottom shelf", "lower").
    Bottom,
    /// World height closest to the candidates' median ("middle shelf").
    MiddleShelf,
    /// Largest metric area (`Σ z² / (fx·fy)` over the mask's pixels with
    /// depth; pixel count without depth).
    Largest,
    /// Smallest metric area.
    Smallest,
    /// Smallest median depth.
    Nearest,
    /// Largest median depth.
    Farthest,
    /// Largest fraction of the mask's pixels in this palette colour.
    Color(String),
}

/// The cues in `attributes` (each attribute split into lower-case words;
/// unknown words are ignored). "middle"/"centre" with "shelf" (or "row")
/// in the same attribute is [`Cue::MiddleShelf`], otherwise [`Cue::Centre`].
pub fn parse_cues(attributes: &[String], palette: &Palette) -> Vec<Cue> {
    let mut cues = Vec::new();
    for attr in attributes {
        let lower = attr.to_lowercase();
        let words: Vec<&str> = lower
            .split(|c: char| !c.is_alphanumeric())
            .filter(|w| !w.is_empty())
            .collect();
        let shelf = words
            .iter()
            .any(|w| matches!(*w, "shelf" | "shelves" | "row" | "level"));
        for w in &words {
            let cue = match *w {
                "left" | "leftmost" => Some(Cue::Left),
                "right" | "rightmost" => Some(Cue::Right),
                "middle" | "center" | "centre" | "central" => {
                    Some(if shelf { Cue::MiddleShelf } else { Cue::Centre })
                }
                "top" | "upper" | "uppermost" | "highest" | "higher" | "above" => Some(Cue::Top),
                "bottom" | "lower" | "lowest" | "below" => Some(Cue::Bottom),
                "largest" | "biggest" | "big" | "large" | "bigger" | "larger" => Some(Cue::Largest),
                "smallest" | "small" | "little" | "smaller" | "tiny" => Some(Cue::Smallest),
                "nearest" | "closest" | "near" | "close" | "front" | "nearer" | "closer" => {
                    Some(Cue::Nearest)
                }
                "farthest" | "furthest" | "far" | "back" | "behind" | "farther" | "further" => {
                    Some(Cue::Farthest)
                }
                other => palette.get(other).map(|c| Cue::Color(c.name.clone())),
            };
            if let Some(c) = cue
                && !cues.contains(&c)
            {
                cues.push(c);
            }
        }
    }
    cues
}

/// The fraction of a mask in a colour at which a colour cue is fully met.
pub const COLOR_FRACTION_FULL: f32 = 0.5;

/// What a cue needs to know about one candidate mask.
#[derive(Debug, Clone)]
struct Features {
    u: f32,
    v: f32,
    world: Option<Point3<f32>>,
    depth_m: Option<f32>,
    area: f32,
}

fn features(frame: &RgbdFrame, seg: &Segment) -> Features {
    let w = seg.mask.width();
    let k = &frame.intrinsics;
    let (mut su, mut sv, mut n) = (0.0f64, 0.0f64, 0usize);
    let mut world_sum = nalgebra::Vector3::<f64>::zeros();
    let mut depths = Vec::new();
    let mut metric_area = 0.0f64;
    for i in seg.mask.indices() {
        let (u, v) = (i % w, i / w);
        su += f64::from(u);
        sv += f64::from(v);
        n += 1;
        if let Some(z) = frame.depth.depth_m(u, v) {
            let p = frame.camera_to_world * k.deproject(u as f32, v as f32, z);
            world_sum += p.coords.cast::<f64>();
            depths.push(z);
            metric_area += f64::from(z) * f64::from(z) / (k.fx * k.fy);
        }
    }
    let nf = n.max(1) as f64;
    let world =
        (!depths.is_empty()).then(|| Point3::from((world_sum / depths.len() as f64).cast::<f32>()));
    let depth_m = if depths.is_empty() {
        None
    } else {
        let mid = depths.len() / 2;
        depths.select_nth_unstable_by(mid, f32::total_cmp);
        Some(depths[mid])
    };
    Features {
        u: (su / nf) as f32,
        v: (sv / nf) as f32,
        world,
        depth_m,
        area: if depths.is_empty() {
            n as f32
        } else {
            metric_area as f32
        },
    }
}

/// Orders `segments` by how well they match `attributes`: every cue gives
/// each candidate a value in `[0, 1]` — positions, heights, depths and areas
/// min-max normalised across the candidates, colour cues as the fraction of
/// the mask in that colour over [`COLOR_FRACTION_FULL`], capped at 1; a
/// candidate a cue cannot judge (no depth) gets 0;
/// the candidates are sorted by the sum over cues, then by their own score.
/// Scores are left as they are. Without cues (or with one candidate) the
/// order is unchanged.
pub fn rank_by_attributes(
    frame: &RgbdFrame,
    mut segments: Vec<Segment>,
    attributes: &[String],
    palette: &Palette,
) -> Vec<Segment> {
    let cues = parse_cues(attributes, palette);
    if cues.is_empty() || segments.len() < 2 {
        return segments;
    }
    let feats: Vec<Features> = segments.iter().map(|s| features(frame, s)).collect();
    let all_world = feats.iter().all(|f| f.world.is_some());
    let mut total = vec![0.0f32; segments.len()];
    for cue in &cues {
        let values: Vec<Option<f32>> = feats
            .iter()
            .zip(&segments)
            .map(|(f, s)| match cue {
                Cue::Left => Some(-f.u),
                Cue::Right => Some(f.u),
                Cue::Centre => {
                    let mean = feats.iter().map(|g| g.u).sum::<f32>() / feats.len() as f32;
                    Some(-(f.u - mean).abs())
                }
                Cue::Top | Cue::Bottom => {
                    let up = if all_world {
                        f.world.map(|p| p.z)
                    } else {
                        Some(-f.v)
                    };
                    if *cue == Cue::Top { up } else { up.map(|x| -x) }
                }
                Cue::MiddleShelf => {
                    let h = |g: &Features| {
                        if all_world {
                            g.world.map(|p| p.z).unwrap_or(0.0)
                        } else {
                            -g.v
                        }
                    };
                    let mut hs: Vec<f32> = feats.iter().map(h).collect();
                    hs.sort_by(f32::total_cmp);
                    let median = hs[hs.len() / 2];
                    Some(-(h(f) - median).abs())
                }
                Cue::Largest => Some(f.area),
                Cue::Smallest => Some(-f.area),
                Cue::Nearest => f.depth_m.map(|d| -d),
                Cue::Farthest => f.depth_m,
                Cue::Color(name) => palette
                    .get(name)
                    .map(|c| Palette::fraction(c, &frame.rgb, &s.mask)),
            })
            .collect();
        if matches!(cue, Cue::Color(_)) {
            // A mask at least half in the colour "is" that colour: the
            // fraction saturates at 0.5, so that masks of the colour are not
            // told apart by how much else (printing, filled holes) they hold.
            for (t, v) in total.iter_mut().zip(&values) {
                *t += (v.unwrap_or(0.0) / COLOR_FRACTION_FULL).min(1.0);
            }
            continue;
        }
        let known: Vec<f32> = values.iter().flatten().copied().collect();
        let (Some(lo), Some(hi)) = (
            known.iter().copied().reduce(f32::min),
            known.iter().copied().reduce(f32::max),
        ) else {
            continue;
        };
        for (t, v) in total.iter_mut().zip(&values) {
            *t += match v {
                None => 0.0,
                Some(_) if hi - lo <= f32::EPSILON * hi.abs().max(1.0) => 1.0,
                Some(x) => (x - lo) / (hi - lo),
            };
        }
    }
    let mut order: Vec<usize> = (0..segments.len()).collect();
    order.sort_by(|&a, &b| {
        total[b]
            .total_cmp(&total[a])
            .then(segments[b].score.total_cmp(&segments[a].score))
    });
    let mut slots: Vec<Option<Segment>> = segments.drain(..).map(Some).collect();
    order.into_iter().filter_map(|i| slots[i].take()).collect()
}

/// Puts the instance that best matches the query's attributes first (see
/// [`rank_by_attributes`]); optionally keeps only that one.
#[derive(Debug, Clone)]
pub struct AttributeSelect<S> {
    inner: S,
    palette: Palette,
    best_only: bool,
    name: String,
}

impl<S: PartSegmenter> AttributeSelect<S> {
    /// Wraps `inner` with the default palette, keeping every instance.
    pub fn new(inner: S) -> Self {
        let name = format!("select({})", inner.name());
        AttributeSelect {
            inner,
            palette: Palette::default(),
            best_only: false,
            name,
        }
    }
    /// Uses `palette` for colour words.
    pub fn with_palette(mut self, palette: Palette) -> Self {
        self.palette = palette;
        self
    }
    /// Keeps only the best-matching instance.
    pub fn best_only(mut self, yes: bool) -> Self {
        self.best_only = yes;
        self
    }
}

impl<S: PartSegmenter> PartSegmenter for AttributeSelect<S> {
    fn name(&self) -> &str {
        &self.name
    }

    fn segment(&self, frame: &RgbdFrame, query: &SegmentQuery) -> Result<Vec<Segment>> {
        let found = self.inner.segment(frame, query)?;
        let mut ranked = rank_by_attributes(frame, found, &query.attributes, &self.palette);
        if self.best_only {
            ranked.truncate(1);
        }
        Ok(ranked)
    }
}

/// When a part is asked for and not found, answers with the whole object's
/// instances, marked `part: None, part_fallback: true`, so that the caller
/// knows it got the object rather than the part.
#[derive(Debug, Clone)]
pub struct PartFallback<S> {
    inner: S,
    name: String,
}

impl<S: PartSegmenter> PartFallback<S> {
    /// Wraps `inner`.
    pub fn new(inner: S) -> Self {
        let name = format!("part-fallback({})", inner.name());
        PartFallback { inner, name }
    }
}

impl<S: PartSegmenter> PartSegmenter for PartFallback<S> {
    fn name(&self) -> &str {
        &self.name
    }

    fn segment(&self, frame: &RgbdFrame, query: &SegmentQuery) -> Result<Vec<Segment>> {
        let found = self.inner.segment(frame, query)?;
        if !found.is_empty() || query.part.is_none() {
            return Ok(found);
        }
        let mut whole = self.inner.segment(frame, &query.whole_object())?;
        for s in &mut whole {
            s.part = None;
            s.part_fallback = true;
        }
        Ok(whole)
    }
}

/// Asks each segmenter in turn; the first non-empty answer wins. Errors are
/// skipped while a later segmenter may still answer: when none finds
/// anything, the first error is returned if there was one, else an empty
/// answer.
pub struct FirstNonEmpty {
    segmenters: Vec<Box<dyn PartSegmenter>>,
    name: String,
}

impl FirstNonEmpty {
    /// Tries `segmenters` in this order.
    pub fn new(segmenters: Vec<Box<dyn PartSegmenter>>) -> Self {
        let names: Vec<&str> = segmenters.iter().map(|s| s.name()).collect();
        let name = format!("first-non-empty({})", names.join(", "));
        FirstNonEmpty { segmenters, name }
    }
}

impl std::fmt::Debug for FirstNonEmpty {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("FirstNonEmpty")
            .field("name", &self.name)
            .finish()
    }
}

impl PartSegmenter for FirstNonEmpty {
    fn name(&self) -> &str {
        &self.name
    }

    fn segment(&self, frame: &RgbdFrame, query: &SegmentQuery) -> Result<Vec<Segment>> {
        let mut first_err = None;
        for s in &self.segmenters {
            match s.segment(frame, query) {
                Ok(found) if !found.is_empty() => return Ok(found),
                Ok(_) => {}
                Err(e) => {
                    if first_err.is_none() {
                        first_err = Some(e);
                    }
                }
            }
        }
        match first_err {
            Some(e) => Err(e),
            None => Ok(Vec::new()),
        }
    }
}
