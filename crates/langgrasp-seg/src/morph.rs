//! Binary morphology on [`Mask`]s: Euclidean distance transforms, erosion
//! and dilation by a disc, hole filling and connected components.
//!
//! The distance transform is the exact squared Euclidean transform of
//! Felzenszwalb & Huttenlocher ("Distance Transforms of Sampled Functions",
//! 2012): for a seed set `S`,
//!
//! ```text
//! D(p) = min_{q ∈ S} |p − q|²
//! ```
//!
//! computed separably, one lower envelope of parabolas per column and then
//! per row, in `O(width · height)`. Erosion and dilation by a disc of radius
//! `r` (pixels) follow from it:
//!
//! ```text
//! erode(M, r)  = { p ∈ M : D_outside(p) > r² }
//! dilate(M, r) = M ∪ { p : D_inside(p) ≤ r² }
//! ```
//!
//! Pixels beyond the image border count as neither inside nor outside: a
//! mask touching the border is not eroded from it (as OpenCV's default
//! border handling).

use langgrasp_core::Mask;

/// Which neighbours make two inside pixels connected.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Connectivity {
    /// Left, right, up, down.
    Four,
    /// The four plus the diagonals.
    #[default]
    Eight,
}

/// Squared Euclidean distance (pixels²) from every pixel to the nearest pixel
/// whose inside-ness equals `to_inside`; `f32::INFINITY` everywhere when no
/// pixel qualifies. Row-major, one value per pixel.
pub fn squared_distance_to(mask: &Mask, to_inside: bool) -> Vec<f32> {
    let (w, h) = (mask.width() as usize, mask.height() as usize);
    let target = u8::from(to_inside);
    let mut grid: Vec<f32> = mask
        .data()
        .iter()
        .map(|&b| if b == target { 0.0 } else { f32::INFINITY })
        .collect();
    if w == 0 || h == 0 {
        return grid;
    }
    let n = w.max(h);
    let mut f = vec![0.0f32; n];
    let mut d = vec![0.0f32; n];
    let mut v = vec![0usize; n];
    let mut z = vec![0.0f32; n + 1];
    // Columns.
    for x in 0..w {
        for y in 0..h {
            f[y] = grid[y * w + x];
        }
        edt_1d(&f[..h], &mut d[..h], &mut v, &mut z);
        for y in 0..h {
            grid[y * w + x] = d[y];
        }
    }
    // Rows.
    for y in 0..h {
        let row = &mut grid[y * w..(y + 1) * w];
        f[..w].copy_from_slice(row);
        edt_1d(&f[..w], &mut d[..w], &mut v, &mut z);
        row.copy_from_slice(&d[..w]);
    }
    grid
}

/// One-dimensional squared distance transform of a sampled function `f`
/// (`d[q] = min_p (q − p)² + f[p]`), by the lower envelope of parabolas.
fn edt_1d(f: &[f32], d: &mut [f32], v: &mut [usize], z: &mut [f32]) {
    let n = f.len();
    // Only finite samples start parabolas.
    let Some(first) = f.iter().position(|x| x.is_finite()) else {
        d.iter_mut().for_each(|x| *x = f32::INFINITY);
        return;
    };
    let mut k = 0usize;
    v[0] = first;
    z[0] = f32::NEG_INFINITY;
    z[1] = f32::INFINITY;
    for q in first + 1..n {
        if !f[q].is_finite() {
            continue;
        }
        loop {
            let p = v[k];
            let s = ((f[q] + (q * q) as f32) - (f[p] + (p * p) as f32)) / (2.0 * (q - p) as f32);
            if s <= z[k] && k > 0 {
                k -= 1;
                continue;
            }
            if s <= z[k] {
                // k == 0 and the new parabola dominates everywhere.
                v[0] = q;
                z[0] = f32::NEG_INFINITY;
                z[1] = f32::INFINITY;
            } else {
                k += 1;
                v[k] = q;
                z[k] = s;
                z[k + 1] = f32::INFINITY;
            }
            break;
        }
    }
    k = 0;
    for (q, out) in d.iter_mut().enumerate() {
        let qf = q as f32;
        while z[k + 1] < qf {
            k += 1;
        }
        let p = v[k];
        let dq = qf - p as f32;
        *out = dq * dq + f[p];
    }
}

/// Erosion by a disc of radius `radius_px`: an inside pixel stays inside when
/// no outside pixel lies within `radius_px` of it. `radius_px ≤ 0` returns the
/// mask unchanged.
pub fn erode(mask: &Mask, radius_px: f32) -> Mask {
    if radius_px.is_nan() || radius_px <= 0.0 {
        return mask.clone();
    }
    let d = squared_distance_to(mask, false);
    let r2 = radius_px * radius_px;
    let data = mask
        .data()
        .iter()
        .zip(&d)
        .map(|(&b, &dd)| u8::from(b != 0 && dd > r2))
        .collect();
    rebuild(mask, data)
}

/// Dilation by a disc of radius `radius_px`: a pixel is inside when an inside
/// pixel lies within `radius_px` of it. `radius_px ≤ 0` returns the mask
/// unchanged.
pub fn dilate(mask: &Mask, radius_px: f32) -> Mask {
    if radius_px.is_nan() || radius_px <= 0.0 {
        return mask.clone();
    }
    let d = squared_distance_to(mask, true);
    let r2 = radius_px * radius_px;
    let data = d.iter().map(|&dd| u8::from(dd <= r2)).collect();
    rebuild(mask, data)
}

/// Closing (dilation then erosion) by a disc: fills gaps and notches
/// narrower than `2 · radius_px` without growing the outline.
pub fn close(mask: &Mask, radius_px: f32) -> Mask {
    erode(&dilate(mask, radius_px), radius_px)
}

/// Opening (erosion then dilation) by a disc: removes specks and spurs
/// thinner than `2 · radius_px`.
pub fn open(mask: &Mask, radius_px: f32) -> Mask {
    dilate(&erode(mask, radius_px), radius_px)
}

/// Fills holes: outside pixels that are not 4-connected to the image border
/// through outside pixels become inside.
pub fn fill_holes(mask: &Mask) -> Mask {
    let (w, h) = (mask.width() as usize, mask.height() as usize);
    let src = mask.data();
    let mut reached = vec![false; w * h];
    let mut stack: Vec<usize> = Vec::new();
    let push = |i: usize, reached: &mut Vec<bool>, stack: &mut Vec<usize>| {
        if src[i] == 0 && !reached[i] {
            reached[i] = true;
            stack.push(i);
        }
    };
    for x in 0..w {
        push(x, &mut reached, &mut stack);
        push((h.saturating_sub(1)) * w + x, &mut reached, &mut stack);
    }
    for y in 0..h {
        push(y * w, &mut reached, &mut stack);
        push(y * w + w.saturating_sub(1), &mut reached, &mut stack);
    }
    while let Some(i) = stack.pop() {
        let (x, y) = (i % w, i / w);
        if x > 0 {
            push(i - 1, &mut reached, &mut stack);
        }
        if x + 1 < w {
            push(i + 1, &mut reached, &mut stack);
        }
        if y > 0 {
            push(i - w, &mut reached, &mut stack);
        }
        if y + 1 < h {
            push(i + w, &mut reached, &mut stack);
        }
    }
    let data = src
        .iter()
        .zip(&reached)
        .map(|(&b, &r)| u8::from(b != 0 || !r))
        .collect();
    rebuild(mask, data)
}

/// The connected components of a mask with at least `min_area_px` pixels,
/// each as an image-sized mask, largest first (ties: the component whose
/// first pixel in row-major order comes first).
pub fn connected_components(
    mask: &Mask,
    connectivity: Connectivity,
    min_area_px: usize,
) -> Vec<Mask> {
    let (w, h) = (mask.width() as usize, mask.height() as usize);
    let src = mask.data();
    let mut seen = vec![false; w * h];
    let mut comps: Vec<Vec<usize>> = Vec::new();
    let mut stack = Vec::new();
    for start in 0..w * h {
        if src[start] == 0 || seen[start] {
            continue;
        }
        seen[start] = true;
        stack.push(start);
        let mut pixels = Vec::new();
        while let Some(i) = stack.pop() {
            pixels.push(i);
            let (x, y) = ((i % w) as isize, (i / w) as isize);
            for (dx, dy) in NEIGHBOURS_8 {
                if connectivity == Connectivity::Four && dx != 0 && dy != 0 {
                    continue;
                }
                let (nx, ny) = (x + dx, y + dy);
                if nx < 0 || ny < 0 || nx >= w as isize || ny >= h as isize {
                    continue;
                }
                let j = ny as usize * w + nx as usize;
                if src[j] != 0 && !seen[j] {
                    seen[j] = true;
                    stack.push(j);
                }
            }
        }
        if pixels.len() >= min_area_px.max(1) {
            comps.push(pixels);
        }
    }
    // Stable sort keeps the row-major discovery order among equal areas.
    comps.sort_by_key(|c| std::cmp::Reverse(c.len()));
    comps
        .into_iter()
        .map(|pixels| {
            let mut data = vec![0u8; w * h];
            for i in pixels {
                data[i] = 1;
            }
            rebuild(mask, data)
        })
        .collect()
}

const NEIGHBOURS_8: [(isize, isize); 8] = [
    (-1, -1),
    (0, -1),
    (1, -1),
    (-1, 0),
    (1, 0),
    (-1, 1),
    (0, 1),
    (1, 1),
];

/// A mask of `like`'s size from 0/1 bytes of the right length.
pub(crate) fn rebuild(like: &Mask, data: Vec<u8>) -> Mask {
    let (w, h) = (like.width(), like.height());
    // The length is right by construction; fall back to an empty mask rather
    // than panic if it ever is not.
    Mask::from_vec(w, h, data).unwrap_or_else(|_| Mask::new(w, h))
}

/// Largest inscribed-disc diameter of a mask, in pixels: twice the largest
/// distance from an inside pixel to the nearest outside pixel (a measure of
/// how thick a part is). `0` for an empty mask; infinite for a full image.
pub fn max_thickness_px(mask: &Mask) -> f32 {
    // On the mask's box grown by one pixel (the nearest outside pixel of
    // an inside one is never further than the ring around the box), the
    // same values as on the whole image, at a fraction of the cost.
    let Some(b) = mask.bbox() else {
        return 0.0;
    };
    let crop = mask.crop(&b.grow(1, mask.width(), mask.height()));
    2.0 * largest_inside(&crop, &squared_distance_to(&crop, false)).sqrt()
}

/// The largest of `values` (one per pixel) over the mask's inside pixels, 0
/// when none.
fn largest_inside(mask: &Mask, values: &[f32]) -> f32 {
    mask.data()
        .iter()
        .zip(values)
        .filter(|(b, _)| **b != 0)
        .map(|(_, &x)| x)
        .fold(0.0f32, f32::max)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute_sq_dist(mask: &Mask, to_inside: bool) -> Vec<f32> {
        let (w, h) = (mask.width(), mask.height());
        let mut out = Vec::new();
        for v in 0..h {
            for u in 0..w {
                let mut best = f32::INFINITY;
                for q in 0..h {
                    for p in 0..w {
                        if mask.get(p, q) == to_inside {
                            let d = (p as f32 - u as f32).powi(2) + (q as f32 - v as f32).powi(2);
                            best = best.min(d);
                        }
                    }
                }
                out.push(best);
            }
        }
        out
    }

    #[test]
    fn distance_transform_matches_brute_force() {
        // A deterministic irregular pattern.
        let m = Mask::from_fn(23, 17, |u, v| {
            (u * 7 + v * 13) % 11 < 2 || (u == 5 && v > 3)
        });
        for to_inside in [true, false] {
            let fast = squared_distance_to(&m, to_inside);
            let slow = brute_sq_dist(&m, to_inside);
            for (a, b) in fast.iter().zip(&slow) {
                assert!((a - b).abs() < 1e-3, "{a} vs {b}");
            }
        }
        assert!(
            squared_distance_to(&Mask::new(4, 3), true)
                .iter()
                .all(|d| d.is_infinite())
        );
    }

    #[test]
    fn erode_and_dilate_a_rectangle() {
        let m = Mask::from_fn(40, 30, |u, v| (10..30).contains(&u) && (8..20).contains(&v));
        let e = erode(&m, 2.0);
        // A disc of radius 2 shrinks a rectangle by 2 px on every side.
        assert_eq!(e.count(), 16 * 8);
        let d = dilate(&m, 1.0);
        // Radius 1: the four edge-neighbours only, no corners.
        assert_eq!(d.count(), 20 * 12 + 2 * (20 + 12));
        assert_eq!(erode(&m, 0.0), m);
        assert_eq!(close(&m, 3.0), m);
        // A 3 x 3 square (radius 1.5) fits every corner of a rectangle; a
        // disc of radius 3 rounds the corners off and changes nothing else.
        assert_eq!(open(&m, 1.5), m);
        let o = open(&m, 3.0);
        assert!(o.count() < m.count());
        for v in 0..30 {
            for u in 0..40 {
                if m.get(u, v) != o.get(u, v) {
                    let near_u = !(13..27).contains(&u);
                    let near_v = !(11..17).contains(&v);
                    assert!(m.get(u, v) && near_u && near_v, "({u}, {v})");
                }
            }
        }
    }

    #[test]
    fn border_does_not_erode() {
        let m = Mask::from_fn(10, 10, |u, _| u < 5);
        let e = erode(&m, 1.0);
        assert!(e.get(0, 0) && e.get(3, 9) && !e.get(4, 5));
    }

    #[test]
    fn holes_and_components() {
        let ring = Mask::from_fn(12, 12, |u, v| {
            let (du, dv) = (u as i32 - 5, v as i32 - 5);
            let r2 = du * du + dv * dv;
            (4..=16).contains(&r2)
        });
        let filled = fill_holes(&ring);
        assert!(!ring.get(5, 5) && filled.get(5, 5));
        assert_eq!(filled.count(), ring.count() + 9); // the 9 pixels with r² < 4

        // Two blobs touching diagonally: one component with 8-connectivity,
        // two with 4-connectivity.
        let m = Mask::from_fn(10, 10, |u, v| {
            (u < 3 && v < 3) || ((3..5).contains(&u) && (3..6).contains(&v))
        });
        let c8 = connected_components(&m, Connectivity::Eight, 1);
        let c4 = connected_components(&m, Connectivity::Four, 1);
        assert_eq!(c8.len(), 1);
        assert_eq!(c4.len(), 2);
        assert_eq!(c4[0].count(), 9);
        assert_eq!(c4[1].count(), 6);
        assert_eq!(connected_components(&m, Connectivity::Four, 7).len(), 1);
    }

    #[test]
    fn thickness() {
        let bar = Mask::from_fn(30, 30, |u, v| (5..25).contains(&u) && (10..14).contains(&v));
        let t = max_thickness_px(&bar);
        assert!((3.0..=5.0).contains(&t), "{t}");
        assert_eq!(max_thickness_px(&Mask::new(3, 3)), 0.0);
        assert_eq!(
            max_thickness_px(&Mask::from_fn(4, 3, |_, _| true)),
            f32::INFINITY
        );
    }

    #[test]
    fn thickness_on_the_box_is_thickness_on_the_image() {
        // blobs of random discs, some across the image's edges
        let mut state = 12345u64;
        let mut next = move |n: u32| {
            state = state
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            ((state >> 33) % u64::from(n)) as i64
        };
        for _ in 0..40 {
            let discs: Vec<(i64, i64, i64)> = (0..1 + next(4))
                .map(|_| (next(70) - 5, next(50) - 5, 1 + next(9)))
                .collect();
            let m = Mask::from_fn(60, 40, |u, v| {
                discs
                    .iter()
                    .any(|&(x, y, r)| (u as i64 - x).pow(2) + (v as i64 - y).pow(2) <= r * r)
            });
            let whole = largest_inside(&m, &squared_distance_to(&m, false));
            assert_eq!(max_thickness_px(&m), 2.0 * whole.sqrt(), "{discs:?}");
        }
    }
}
