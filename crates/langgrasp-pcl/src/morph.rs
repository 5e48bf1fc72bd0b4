//! Binary dilation (the paper's eq. 0) with square and elliptical
//! structuring elements of any odd size.
//!
//! ```text
//! D(I, S)(x, y) = max over (m, n) ∈ S of I(x + m, y + n)
//! ```
//!
//! with pixels outside the image counting as 0 (OpenCV's default border for
//! `cv2.dilate`). The structuring elements are exactly OpenCV's
//! `getStructuringElement(MORPH_RECT | MORPH_ELLIPSE, (k, k))`.
//!
//! ## Algorithm (cost per pixel independent of the kernel size)
//!
//! Both shapes are symmetric "row-span" kernels: the kernel row at vertical
//! offset `dy` is the span `|dx| ≤ w(|dy|)`, with `w` non-increasing in
//! `|dy|` (`w ≡ r` for the square). For such a kernel
//!
//! ```text
//! D(x, y) = 1  ⇔  ∃ x' : d(x', y) ≤ r  and  |x − x'| ≤ w(d(x', y))
//! ```
//!
//! where `d(x', y)` is the vertical distance from `(x', y)` to the nearest
//! mask pixel in column `x'` (the best row offset for column `x'` is the
//! nearest one, because `w` only shrinks with `|dy|`). So:
//!
//! 1. work only in the mask's bounding box grown by the radius `r`
//!    (the ROI); outside it the result is 0;
//! 2. two vertical sweeps (up, then down) compute `d` for every ROI pixel:
//!    `O(1)` per pixel, vectorised across the row;
//! 3. per row, the columns with `d ≤ r` form runs `[s, e)`; each run dilates
//!    to the single span `[s − L, e + R)` with
//!    `L = max_{x' ∈ [s, s+r]} w(d(x')) − (x' − s)` (and `R` symmetrically),
//!    found by a scan of at most `r + 1` pixels that stops as soon as no
//!    later pixel can do better (for the square, and inside any mask, at
//!    the first pixel).
//!
//! The output is a run-length mask ([`RunMask`]): a few spans per row.
//! [`dilate`] paints them into a full-frame [`Mask`]; the fused localization
//! path ([`crate::deproject`]) deprojects the spans directly without ever
//! materialising the dilated image.

use crate::error::PclError;
use langgrasp_core::{Mask, PixelBox};
use serde::{Deserialize, Serialize};

/// The largest structuring element size accepted (`r ≤ 16383`, so vertical
/// distances fit in `u16`).
pub const MAX_KERNEL_SIZE: u32 = 32767;

/// The shape of a structuring element.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum KernelShape {
    /// A full `k × k` square (`cv2.MORPH_RECT`).
    Square,
    /// OpenCV's digital ellipse inscribed in the `k × k` box
    /// (`cv2.MORPH_ELLIPSE`).
    Ellipse,
}

/// A square or elliptical structuring element of odd size `k = 2r + 1`,
/// stored as the half-width `w(|dy|)` of each kernel row.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct StructuringElement {
    shape: KernelShape,
    size: u32,
    /// `half_widths[a]` = half-width of the kernel rows at `dy = ±a`, `a ∈ 0..=r`.
    half_widths: Vec<u16>,
}

impl StructuringElement {
    /// A structuring element of the given shape and odd size `k ≥ 1`.
    ///
    /// The ellipse reproduces OpenCV's `getStructuringElement(MORPH_ELLIPSE,
    /// (k, k))` exactly: with `r = c = k / 2`, the row at `dy` spans
    /// `|dx| ≤ round_half_even(c · sqrt((r² − dy²) / r²))`, evaluated in
    /// `f64` in OpenCV's order of operations; `k = 1` is the single pixel.
    ///
    /// # Errors
    /// [`PclError::InvalidKernel`] for `k = 0`, even `k`, or `k >`
    /// [`MAX_KERNEL_SIZE`].
    pub fn new(shape: KernelShape, size: u32) -> Result<Self, PclError> {
        let bad = |reason| Err(PclError::InvalidKernel { size, reason });
        if size == 0 {
            return bad("the size must be at least 1");
        }
        if size.is_multiple_of(2) {
            return bad("the size must be odd (the kernel is centred on its anchor)");
        }
        if size > MAX_KERNEL_SIZE {
            return bad("the size exceeds MAX_KERNEL_SIZE");
        }
        Ok(Self::build(shape, size))
    }

    /// Builds an element whose size is known to be valid (odd, ≤ MAX_KERNEL_SIZE).
    pub(crate) fn build(shape: KernelShape, size: u32) -> Self {
        let r = size / 2;
        let half_widths = match shape {
            _ if r == 0 => vec![0],
            KernelShape::Square => vec![r as u16; r as usize + 1],
            KernelShape::Ellipse => {
                let (rf, c) = (f64::from(r), f64::from(r));
                let inv_r2 = 1.0 / (rf * rf);
                (0..=r)
                    .map(|dy| {
                        let dy = i64::from(dy);
                        let ri = i64::from(r);
                        let dx = (c * (((ri * ri - dy * dy) as f64) * inv_r2).sqrt())
                            .round_ties_even()
                            .clamp(0.0, c);
                        dx as u16
                    })
                    .collect()
            }
        };
        StructuringElement {
            shape,
            size,
            half_widths,
        }
    }

    /// A `k × k` square.
    pub fn square(size: u32) -> Result<Self, PclError> {
        Self::new(KernelShape::Square, size)
    }

    /// OpenCV's `k × k` ellipse.
    pub fn ellipse(size: u32) -> Result<Self, PclError> {
        Self::new(KernelShape::Ellipse, size)
    }

    /// The shape.
    pub fn shape(&self) -> KernelShape {
        self.shape
    }

    /// The size `k` (width = height) in pixels.
    pub fn size(&self) -> u32 {
        self.size
    }

    /// The radius `r = k / 2`.
    pub fn radius(&self) -> u32 {
        self.size / 2
    }

    /// The half-width of the kernel row at vertical offset `dy`, `None` when
    /// `|dy| > r`.
    pub fn half_width(&self, dy: i32) -> Option<u32> {
        self.half_widths
            .get(dy.unsigned_abs() as usize)
            .map(|&w| u32::from(w))
    }

    /// Whether offset `(dx, dy)` belongs to the kernel.
    pub fn contains(&self, dx: i32, dy: i32) -> bool {
        self.half_width(dy).is_some_and(|w| dx.unsigned_abs() <= w)
    }

    /// The kernel as a `k × k` row-major 0/1 matrix (OpenCV's layout).
    pub fn to_matrix(&self) -> Vec<u8> {
        let k = self.size as i32;
        let r = k / 2;
        let mut m = Vec::with_capacity((k * k) as usize);
        for i in 0..k {
            for j in 0..k {
                m.push(u8::from(self.contains(j - r, i - r)));
            }
        }
        m
    }
}

/// A binary image stored as runs: for each row of `v_min..v_max`, sorted,
/// disjoint, non-touching spans `[start, end)` of inside columns.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct RunMask {
    width: u32,
    height: u32,
    v_min: u32,
    /// `row_starts[i]..row_starts[i + 1]` index the spans of row `v_min + i`.
    row_starts: Vec<u32>,
    spans: Vec<[u32; 2]>,
}

impl RunMask {
    /// An empty run mask of the given image size.
    pub fn empty(width: u32, height: u32) -> Self {
        RunMask {
            width,
            height,
            v_min: 0,
            row_starts: vec![0],
            spans: Vec::new(),
        }
    }

    /// The whole `width × height` image as one span per row.
    pub fn full(width: u32, height: u32) -> Self {
        if width == 0 || height == 0 {
            return Self::empty(width, height);
        }
        RunMask {
            width,
            height,
            v_min: 0,
            row_starts: (0..=height).collect(),
            spans: vec![[0, width]; height as usize],
        }
    }

    /// The rectangle `[u0, u1) × [v0, v1)` (clipped to the image) as one
    /// span per row.
    pub fn rect(width: u32, height: u32, u0: u32, v0: u32, u1: u32, v1: u32) -> Self {
        let (u1, v1) = (u1.min(width), v1.min(height));
        if u0 >= u1 || v0 >= v1 {
            return Self::empty(width, height);
        }
        RunMask {
            width,
            height,
            v_min: v0,
            row_starts: (0..=v1 - v0).collect(),
            spans: vec![[u0, u1]; (v1 - v0) as usize],
        }
    }

    /// Run-length encodes a mask (only its bounding box is scanned after a
    /// word-at-a-time search for the box).
    pub fn from_mask(mask: &Mask) -> Self {
        let (w, h) = (mask.width(), mask.height());
        let Some(bb) = fast_bbox(mask) else {
            return Self::empty(w, h);
        };
        let mut out = RunMask {
            width: w,
            height: h,
            v_min: bb.v_min,
            row_starts: Vec::with_capacity(bb.height() as usize + 1),
            spans: Vec::new(),
        };
        out.row_starts.push(0);
        let data = mask.data();
        for v in bb.v_min..bb.v_max {
            let row = v as usize * w as usize;
            let cols = &data[row + bb.u_min as usize..row + bb.u_max as usize];
            for_each_run(cols, |s, e| {
                out.spans.push([s as u32 + bb.u_min, e as u32 + bb.u_min]);
            });
            out.row_starts.push(out.spans.len() as u32);
        }
        out
    }

    /// Image width in pixels.
    pub fn width(&self) -> u32 {
        self.width
    }

    /// Image height in pixels.
    pub fn height(&self) -> u32 {
        self.height
    }

    /// The rows that hold spans, `(v, spans)`, top to bottom (rows without
    /// spans inside the range are yielded with an empty slice).
    pub fn rows(&self) -> impl Iterator<Item = (u32, &[[u32; 2]])> + '_ {
        self.row_starts.windows(2).enumerate().map(|(i, w)| {
            (
                self.v_min + i as u32,
                &self.spans[w[0] as usize..w[1] as usize],
            )
        })
    }

    /// All spans, row by row.
    pub fn span_count(&self) -> usize {
        self.spans.len()
    }

    /// Number of inside pixels.
    pub fn count(&self) -> usize {
        self.spans.iter().map(|s| (s[1] - s[0]) as usize).sum()
    }

    /// Whether no pixel is inside.
    pub fn is_empty(&self) -> bool {
        self.spans.is_empty()
    }

    /// Whether `(u, v)` is inside.
    pub fn get(&self, u: u32, v: u32) -> bool {
        let Some(i) = v.checked_sub(self.v_min) else {
            return false;
        };
        let i = i as usize;
        if i + 1 >= self.row_starts.len() {
            return false;
        }
        let row = &self.spans[self.row_starts[i] as usize..self.row_starts[i + 1] as usize];
        let j = row.partition_point(|s| s[1] <= u);
        row.get(j).is_some_and(|s| s[0] <= u)
    }

    /// The tight bounding box of the inside pixels.
    pub fn bbox(&self) -> Option<PixelBox> {
        let mut b: Option<PixelBox> = None;
        for (v, spans) in self.rows() {
            let (Some(first), Some(last)) = (spans.first(), spans.last()) else {
                continue;
            };
            b = Some(match b {
                None => PixelBox {
                    u_min: first[0],
                    v_min: v,
                    u_max: last[1],
                    v_max: v + 1,
                },
                Some(bb) => PixelBox {
                    u_min: bb.u_min.min(first[0]),
                    v_min: bb.v_min,
                    u_max: bb.u_max.max(last[1]),
                    v_max: v + 1,
                },
            });
        }
        b
    }

    /// Paints the runs into a full-frame [`Mask`].
    pub fn to_mask(&self) -> Mask {
        let w = self.width as usize;
        let mut data = vec![0u8; w * self.height as usize];
        for (v, spans) in self.rows() {
            let row = v as usize * w;
            for s in spans {
                data[row + s[0] as usize..row + s[1] as usize].fill(1);
            }
        }
        // The length is right by construction; fall back to an empty mask
        // rather than panic should that ever change.
        Mask::from_vec(self.width, self.height, data)
            .unwrap_or_else(|_| Mask::new(self.width, self.height))
    }
}

/// Dilates `mask` by `se` into a full-frame mask (see the module docs).
pub fn dilate(mask: &Mask, se: &StructuringElement) -> Mask {
    dilate_runs(mask, se).to_mask()
}

/// Dilates `mask` by `se`, returning the result as runs: only the mask's
/// bounding box grown by the kernel radius is touched.
pub fn dilate_runs(mask: &Mask, se: &StructuringElement) -> RunMask {
    let (w, h) = (mask.width(), mask.height());
    let Some(bb) = fast_bbox(mask) else {
        return RunMask::empty(w, h);
    };
    dilate_runs_in(mask, bb, se)
}

/// [`dilate_runs`] with the mask's bounding box already known.
pub(crate) fn dilate_runs_in(mask: &Mask, bb: PixelBox, se: &StructuringElement) -> RunMask {
    // Vertical distances only matter up to `r`: one byte each holds them
    // (twice the vector lanes, half the memory) for every kernel below 511.
    if se.radius() < u32::from(u8::MAX) {
        dilate_with::<u8>(mask, bb, se)
    } else {
        dilate_with::<u16>(mask, bb, se)
    }
}

/// A saturating vertical-distance counter (`u8` or `u16`).
trait Dist: Copy + Ord {
    const ZERO: Self;
    const MAX: Self;
    fn inc(self) -> Self;
    fn index(self) -> usize;
    /// `r` (known to fit).
    fn from_radius(r: u32) -> Self;
    /// Bit `i` set iff `x[i] ≤ lim` (`x` at most 64 long).
    fn le_bits(x: &[Self], lim: Self) -> u64;
}

impl Dist for u8 {
    const ZERO: Self = 0;
    const MAX: Self = u8::MAX;
    #[inline(always)]
    fn inc(self) -> Self {
        self.saturating_add(1)
    }
    #[inline(always)]
    fn index(self) -> usize {
        usize::from(self)
    }
    fn from_radius(r: u32) -> Self {
        u8::try_from(r).unwrap_or(u8::MAX)
    }
    #[inline(always)]
    fn le_bits(x: &[Self], lim: Self) -> u64 {
        chunk_bits(x, 0, x.len(), |c| le_bits_u8(c, lim))
    }
}

impl Dist for u16 {
    const ZERO: Self = 0;
    const MAX: Self = u16::MAX;
    #[inline(always)]
    fn inc(self) -> Self {
        self.saturating_add(1)
    }
    #[inline(always)]
    fn index(self) -> usize {
        usize::from(self)
    }
    fn from_radius(r: u32) -> Self {
        u16::try_from(r).unwrap_or(u16::MAX)
    }
    #[inline(always)]
    fn le_bits(x: &[Self], lim: Self) -> u64 {
        chunk_bits(x, 0, x.len(), |c| in_range_bits_u16(c, 0, lim))
    }
}

/// The dilation with distances of type `D` (which must count past `r`).
fn dilate_with<D: Dist>(mask: &Mask, bb: PixelBox, se: &StructuringElement) -> RunMask {
    let (w, h) = (mask.width(), mask.height());
    let r = se.radius();
    let roi = bb.grow(r, w, h);
    let bw = bb.width() as usize;
    let rows = roi.height() as usize;
    let data = mask.data();
    let wu = w as usize;
    let col0 = bb.u_min as usize;
    let mask_row = |v: u32| &data[v as usize * wu + col0..v as usize * wu + col0 + bw];

    // Sweep 1 (bottom-up): distance to the nearest mask pixel at or below.
    // Rows are `stride` apart, whole 64-cell chunks for the bit scan below;
    // the padding cells stay at `MAX` (beyond any radius), so their bits
    // are clear.
    let stride = bw.next_multiple_of(64);
    let mut dist = vec![D::MAX; rows * stride];
    let mut run = vec![D::MAX; bw];
    for v in (roi.v_min..roi.v_max).rev() {
        let i = (v - roi.v_min) as usize;
        let drow = &mut dist[i * stride..i * stride + bw];
        if v >= bb.v_min && v < bb.v_max {
            for ((d, up), &m) in drow.iter_mut().zip(run.iter_mut()).zip(mask_row(v)) {
                *up = if m != 0 { D::ZERO } else { up.inc() };
                *d = *up;
            }
        } else {
            for (d, up) in drow.iter_mut().zip(run.iter_mut()) {
                *up = up.inc();
                *d = *up;
            }
        }
    }

    // Sweep 2 (top-down): combine with the distance above, then turn each
    // row into spans.
    let hw = &se.half_widths;
    let rd = D::from_radius(r);
    let mut out = RunMask {
        width: w,
        height: h,
        v_min: roi.v_min,
        row_starts: Vec::with_capacity(rows + 1),
        spans: Vec::with_capacity(rows * 2),
    };
    out.row_starts.push(0);
    run.fill(D::MAX);
    for v in roi.v_min..roi.v_max {
        let i = (v - roi.v_min) as usize;
        let drow = &mut dist[i * stride..i * stride + bw];
        if v >= bb.v_min && v < bb.v_max {
            for ((d, up), &m) in drow.iter_mut().zip(run.iter_mut()).zip(mask_row(v)) {
                *up = if m != 0 { D::ZERO } else { up.inc() };
                *d = (*d).min(*up);
            }
        } else {
            for (d, up) in drow.iter_mut().zip(run.iter_mut()) {
                *up = up.inc();
                *d = (*d).min(*up);
            }
        }
        let padded = &dist[i * stride..(i + 1) * stride];
        let drow = &padded[..bw];
        let row_begin = out.spans.len();
        // The columns within reach (`d ≤ r`) as bits, 64 at a time (whole
        // chunks of the padded row: no partial-chunk copy).
        let mut chunks = padded.chunks_exact(64);
        let near = |_| chunks.next().map_or(0, |c| D::le_bits(c, rd));
        for_each_bit_run(bw, near, |s, e| {
            // Left reach: max over x' ∈ [s, min(e, s + r + 1)) of w(d(x')) − (x' − s).
            let mut left = 0u32;
            for (off, &d) in drow[s..e.min(s + r as usize + 1)].iter().enumerate() {
                let off = off as u32;
                if r.saturating_sub(off) <= left {
                    break;
                }
                left = left.max(u32::from(hw[d.index()]).saturating_sub(off));
            }
            let mut right = 0u32;
            let lo = s.max(e.saturating_sub(r as usize + 1));
            for (off, &d) in drow[lo..e].iter().rev().enumerate() {
                let off = off as u32;
                if r.saturating_sub(off) <= right {
                    break;
                }
                right = right.max(u32::from(hw[d.index()]).saturating_sub(off));
            }
            let a = (col0 + s) as u32;
            let a = a.saturating_sub(left);
            let b = ((col0 + e) as u32 + right).min(w);
            push_span(&mut out.spans, row_begin, [a, b]);
        });
        out.row_starts.push(out.spans.len() as u32);
    }
    out
}

/// Appends a span to the current row (`spans[row_begin..]`), merging it with
/// earlier spans of the row that it overlaps or touches.
fn push_span(spans: &mut Vec<[u32; 2]>, row_begin: usize, mut s: [u32; 2]) {
    while spans.len() > row_begin {
        let last = spans[spans.len() - 1];
        if s[0] <= last[1] {
            s = [s[0].min(last[0]), s[1].max(last[1])];
            spans.pop();
        } else {
            break;
        }
    }
    spans.push(s);
}

/// Calls `f(start, end)` for each maximal run of non-zero bytes of `row`:
/// 64 bytes at a time turned into a bit mask (SIMD compares), runs read
/// off it with `trailing_zeros` ([`for_each_bit_run`]).
#[inline]
pub(crate) fn for_each_run(row: &[u8], f: impl FnMut(usize, usize)) {
    for_each_run_in(row, 0, row.len(), f);
}

/// [`for_each_run`] over `data[lo..hi]` (offsets relative to `lo`), reading
/// whole 64-byte chunks of `data` past `hi` where `data` extends (no
/// padding copy for the last, partial chunk but at the very end).
#[inline]
pub(crate) fn for_each_run_in(data: &[u8], lo: usize, hi: usize, f: impl FnMut(usize, usize)) {
    let n = hi - lo;
    let chunk = |ci: usize| {
        let start = lo + 64 * ci;
        chunk_bits(data, start, (n - 64 * ci).min(64), |c| !le_bits_u8(c, 0))
    };
    for_each_bit_run(n, chunk, f);
}

/// `full(data[start .. start + 64])` masked to its first `len ≤ 64` bits,
/// or, where `data` ends before `start + 64`, of a zero-padded copy of
/// `data[start .. start + len]`.
#[inline(always)]
pub(crate) fn chunk_bits<T: Copy + Default>(
    data: &[T],
    start: usize,
    len: usize,
    full: impl Fn(&[T; 64]) -> u64,
) -> u64 {
    let bits = match data.get(start..).and_then(|s| s.first_chunk::<64>()) {
        Some(c) => full(c),
        None => {
            let mut pad = [T::default(); 64];
            pad[..len].copy_from_slice(&data[start..start + len]);
            full(&pad)
        }
    };
    bits & low_bits(len)
}

/// Calls `f(start, end)` for each maximal run of set bits of an `n`-bit
/// string handed over 64 bits at a time by `chunk(i)` (bits `64i ..
/// 64i + 64`, bits past `n` clear). Uniform chunks cost one test.
#[inline(always)]
pub(crate) fn for_each_bit_run(
    n: usize,
    mut chunk: impl FnMut(usize) -> u64,
    mut f: impl FnMut(usize, usize),
) {
    // `open`: the start of a run still going at the end of the last chunk.
    let mut open: Option<usize> = None;
    for ci in 0..n.div_ceil(64) {
        let off = 64 * ci;
        let bits = chunk(ci);
        let mut j = 0u32;
        loop {
            if let Some(s0) = open {
                // The run ends at the first clear bit at or after `j`.
                let e = (!bits & ones_from(j)).trailing_zeros();
                if e == 64 {
                    break; // goes on into the next chunk
                }
                f(s0, off + e as usize);
                open = None;
                j = e;
            }
            let next = bits & ones_from(j);
            if next == 0 {
                break;
            }
            j = next.trailing_zeros();
            open = Some(off + j as usize);
        }
    }
    if let Some(s0) = open {
        f(s0, n);
    }
}

/// `u64` with bits `j..64` set (`0` for `j ≥ 64`).
#[inline(always)]
pub(crate) fn ones_from(j: u32) -> u64 {
    u64::MAX.checked_shl(j).unwrap_or(0)
}

/// Bit `i` set iff `flag(x[i])` (`x` at most 64 long, later bits clear):
/// the flags as 0/1 bytes (a vectorised compare), gathered eight at a time
/// by a multiply that moves byte `k`'s low bit to bit `56 + k`.
#[cfg(not(target_arch = "x86_64"))]
#[inline(always)]
pub(crate) fn bits_where<T: Copy>(x: &[T], flag: impl Fn(T) -> bool) -> u64 {
    let mut flags = [0u8; 64];
    for (f, &v) in flags.iter_mut().zip(x) {
        *f = u8::from(flag(v));
    }
    let mut bits = 0u64;
    for (i, c) in flags.as_chunks::<8>().0.iter().enumerate() {
        let w = u64::from_le_bytes(*c);
        bits |= (w.wrapping_mul(0x0102_0408_1020_4080) >> 56) << (8 * i);
    }
    bits
}

/// `u64` with bits `0..n` set (`n ≤ 64`).
#[inline(always)]
fn low_bits(n: usize) -> u64 {
    u64::MAX.checked_shr(64 - n as u32).unwrap_or(0)
}

/// Bit `i` set iff `x[i] ≤ lim`.
#[inline(always)]
pub(crate) fn le_bits_u8(x: &[u8; 64], lim: u8) -> u64 {
    #[cfg(target_arch = "x86_64")]
    {
        simd::le_bits_u8(x, lim)
    }
    #[cfg(not(target_arch = "x86_64"))]
    bits_where(x, |v| v <= lim)
}

/// Bit `i` set iff `x[i] − off ≤ lim` in wrapping `u16` arithmetic, i.e.
/// `x[i] ∈ [off, off + lim]`.
#[inline(always)]
pub(crate) fn in_range_bits_u16(x: &[u16; 64], off: u16, lim: u16) -> u64 {
    #[cfg(target_arch = "x86_64")]
    {
        simd::in_range_bits_u16(x, off, lim)
    }
    #[cfg(not(target_arch = "x86_64"))]
    bits_where(x, |v| v.wrapping_sub(off) <= lim)
}

/// SSE2 compare-and-`movemask` kernels (SSE2 is part of every `x86_64`
/// target): 16 bytes or 8 words per compare, 16 bits per `movemask`.
#[cfg(target_arch = "x86_64")]
mod simd {
    use std::arch::x86_64::{
        __m128i, _mm_cmpeq_epi8, _mm_cmpeq_epi16, _mm_loadu_si128, _mm_movemask_epi8,
        _mm_packs_epi16, _mm_set1_epi8, _mm_set1_epi16, _mm_setzero_si128, _mm_sub_epi16,
        _mm_subs_epu8, _mm_subs_epu16,
    };

    /// Bit `i` set iff `x[i] ≤ lim`: `x ≤ lim ⇔ x −sat lim = 0`.
    #[inline(always)]
    pub(super) fn le_bits_u8(x: &[u8; 64], lim: u8) -> u64 {
        let mut bits = 0u64;
        // SAFETY: SSE2 is enabled on every `x86_64` target (the intrinsics
        // are `unsafe` only for their target-feature attribute); the four
        // unaligned 16-byte loads lie inside `x`.
        unsafe {
            let (l, zero) = (_mm_set1_epi8(lim as i8), _mm_setzero_si128());
            for i in 0..4 {
                let v = _mm_loadu_si128(x.as_ptr().add(16 * i).cast::<__m128i>());
                let le = _mm_cmpeq_epi8(_mm_subs_epu8(v, l), zero);
                bits |= u64::from(_mm_movemask_epi8(le) as u16) << (16 * i);
            }
        }
        bits
    }

    /// Bit `i` set iff `x[i] − off ≤ lim` (wrapping subtraction, unsigned
    /// compare as `(x − off) −sat lim = 0`).
    #[inline(always)]
    pub(super) fn in_range_bits_u16(x: &[u16; 64], off: u16, lim: u16) -> u64 {
        let mut bits = 0u64;
        // SAFETY: as above; the eight unaligned 16-byte loads lie inside `x`.
        unsafe {
            let (o, l) = (_mm_set1_epi16(off as i16), _mm_set1_epi16(lim as i16));
            let zero = _mm_setzero_si128();
            let ok = |p: *const u16| {
                let v = _mm_sub_epi16(_mm_loadu_si128(p.cast::<__m128i>()), o);
                _mm_cmpeq_epi16(_mm_subs_epu16(v, l), zero)
            };
            for i in 0..4 {
                let p = x.as_ptr().add(16 * i);
                // 0 / -1 words packed to 0 / -1 bytes, one bit per pixel.
                let both = _mm_packs_epi16(ok(p), ok(p.add(8)));
                bits |= u64::from(_mm_movemask_epi8(both) as u16) << (16 * i);
            }
        }
        bits
    }
}

/// The tight bounding box of a mask in straight streaming passes: the
/// first and last rows holding a pixel by OR-reducing rows from the top and
/// from the bottom (vectorised, stopping at the first hit), then the first
/// and last columns by scanning each row in between only outside the
/// columns already known to be inside (the same OR-reduction, a word scan
/// only where it hits): every byte of the mask is read at most once.
pub fn fast_bbox(mask: &Mask) -> Option<PixelBox> {
    let w = mask.width() as usize;
    if w == 0 {
        return None;
    }
    let data = mask.data();
    let v_min = data.chunks_exact(w).position(any_set)?;
    let v_max = data.chunks_exact(w).rposition(any_set)? + 1;
    let mut rows = data[v_min * w..v_max * w].chunks_exact(w);
    let top = rows.next()?;
    let (mut lo, mut hi) = (first_set(top)?, last_set(top)? + 1);
    for row in rows {
        let (left, right) = (&row[..lo], &row[hi..]);
        if any_set(left)
            && let Some(u) = first_set(left)
        {
            lo = u;
        }
        if any_set(right)
            && let Some(u) = last_set(right)
        {
            hi += u + 1;
        }
    }
    Some(PixelBox {
        u_min: lo as u32,
        v_min: v_min as u32,
        u_max: hi as u32,
        v_max: v_max as u32,
    })
}

/// Loads 8 bytes as a word (the caller passes exactly 8).
#[inline]
fn word(c: &[u8]) -> u64 {
    let mut b = [0u8; 8];
    b.copy_from_slice(c);
    u64::from_le_bytes(b)
}

/// Whether any byte is non-zero: an OR-reduction over 256-byte blocks
/// into eight lanes of 64-bit words (compiled to vector ORs with no
/// per-word branch), exiting at the first non-empty block.
#[inline]
fn any_set(row: &[u8]) -> bool {
    let mut blocks = row.chunks_exact(256);
    for blk in &mut blocks {
        let mut acc = [0u64; 8];
        for c in blk.chunks_exact(64) {
            for (a, w) in acc.iter_mut().zip(c.chunks_exact(8)) {
                *a |= word(w);
            }
        }
        if acc.iter().fold(0, |x, y| x | y) != 0 {
            return true;
        }
    }
    blocks.remainder().iter().fold(0u8, |a, &b| a | b) != 0
}

/// Index of the first non-zero byte, word by word.
#[inline]
fn first_set(row: &[u8]) -> Option<usize> {
    let mut words = row.chunks_exact(8);
    for (i, c) in (&mut words).enumerate() {
        let x = word(c);
        if x != 0 {
            return Some(8 * i + (x.trailing_zeros() / 8) as usize);
        }
    }
    let base = row.len() - words.remainder().len();
    words
        .remainder()
        .iter()
        .position(|&b| b != 0)
        .map(|p| base + p)
}

/// Index of the last non-zero byte, word by word from the end.
#[inline]
fn last_set(row: &[u8]) -> Option<usize> {
    let mut words = row.rchunks_exact(8);
    for (i, c) in (&mut words).enumerate() {
        let x = word(c);
        if x != 0 {
            return Some(row.len() - 8 * i - 1 - (x.leading_zeros() / 8) as usize);
        }
    }
    words.remainder().iter().rposition(|&b| b != 0)
}

/// The definition of eq. (0), pixel by pixel: `O(w · h · k²)`. The reference
/// the fast path is tested against; use [`dilate`] in real code.
pub fn dilate_reference(mask: &Mask, se: &StructuringElement) -> Mask {
    let (w, h) = (mask.width() as i64, mask.height() as i64);
    let r = i64::from(se.radius());
    Mask::from_fn(mask.width(), mask.height(), |u, v| {
        for dy in -r..=r {
            let y = i64::from(v) + dy;
            if y < 0 || y >= h {
                continue;
            }
            for dx in -r..=r {
                let x = i64::from(u) + dx;
                if x >= 0
                    && x < w
                    && se.contains(dx as i32, dy as i32)
                    && mask.get(x as u32, y as u32)
                {
                    return true;
                }
            }
        }
        false
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The bit-mask kernels agree with their scalar definitions at every
    /// length (partial chunks included) and on values around the limits.
    #[test]
    fn bit_kernels_match_their_definitions() {
        let mut s = 0x2545_f491_4f6c_dd1du64;
        let mut next = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            s
        };
        for len in 0..=64usize {
            for _ in 0..20 {
                // `len` values followed by 70 more: the kernels read whole
                // chunks past `len` where the data goes on (`big`) and pad
                // where it ends (`exact`); both must ignore what follows.
                let big: Vec<u8> = (0..len + 70).map(|_| (next() % 6) as u8).collect();
                let exact = &big[..len];
                let lim = (next() % 5) as u8;
                let want = |f: &dyn Fn(usize) -> bool| {
                    (0..len).fold(0u64, |m, i| m | (u64::from(f(i)) << i))
                };
                let le = want(&|i| big[i] <= lim);
                assert_eq!(chunk_bits(&big, 0, len, |c| le_bits_u8(c, lim)), le);
                assert_eq!(chunk_bits(exact, 0, len, |c| le_bits_u8(c, lim)), le);
                let runs_of = |d: &[u8], lo: usize, hi: usize| {
                    let mut runs = 0u64;
                    for_each_run_in(d, lo, hi, |s, e| runs |= low_bits(e - s) << s);
                    runs
                };
                let nz = want(&|i| big[i] != 0);
                assert_eq!(runs_of(&big, 0, len), nz);
                assert_eq!(runs_of(exact, 0, len), nz);
                if len > 3 {
                    let nz3 = want(&|i| i + 3 < len && big[i + 3] != 0);
                    assert_eq!(runs_of(&big, 3, len), nz3);
                    assert_eq!(runs_of(exact, 3, len), nz3);
                }
                let w: Vec<u16> = (0..len + 70)
                    .map(|_| match next() % 4 {
                        0 => 0,
                        1 => u16::MAX,
                        _ => (next() % 2000) as u16,
                    })
                    .collect();
                let (off, span) = ((next() % 1000) as u16, (next() % 1500) as u16);
                let inr = want(&|i| w[i].wrapping_sub(off) <= span);
                assert_eq!(
                    chunk_bits(&w, 0, len, |c| in_range_bits_u16(c, off, span)),
                    inr
                );
                assert_eq!(
                    chunk_bits(&w[..len], 0, len, |c| in_range_bits_u16(c, off, span)),
                    inr
                );
            }
        }
    }

    /// `for_each_run` finds exactly the maximal non-zero runs, across
    /// chunk boundaries and at both ends.
    #[test]
    fn runs_match_a_byte_scan() {
        let mut s = 7u64;
        for len in [0usize, 1, 63, 64, 65, 127, 128, 129, 300] {
            for density in [0u64, 1, 5, 9, 10] {
                let row: Vec<u8> = (0..len)
                    .map(|_| {
                        s = s.wrapping_mul(6364136223846793005).wrapping_add(1);
                        u8::from((s >> 33) % 10 < density) * 3
                    })
                    .collect();
                let mut got = Vec::new();
                for_each_run(&row, |a, b| got.push((a, b)));
                let mut want = Vec::new();
                let mut i = 0;
                while i < len {
                    if row[i] != 0 {
                        let a = i;
                        while i < len && row[i] != 0 {
                            i += 1;
                        }
                        want.push((a, i));
                    } else {
                        i += 1;
                    }
                }
                assert_eq!(got, want, "len {len} density {density}");
            }
        }
    }
}
