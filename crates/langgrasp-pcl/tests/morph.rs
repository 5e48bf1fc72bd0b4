//! Dilation (eq. 0): the fast run-based path against the naive definition
//! and against OpenCV's own kernels and `cv2.dilate` results.

use langgrasp_core::Mask;
use langgrasp_pcl::morph::{KernelShape, MAX_KERNEL_SIZE, RunMask, StructuringElement, fast_bbox};
use langgrasp_pcl::{PclError, dilate, dilate_reference, dilate_runs};
use proptest::prelude::*;

fn shape_of(s: &str) -> KernelShape {
    match s {
        "R" => KernelShape::Square,
        "E" => KernelShape::Ellipse,
        other => panic!("unknown shape {other}"),
    }
}

#[test]
fn kernels_match_opencv_get_structuring_element() {
    let text = include_str!("fixtures/cv2_kernels.txt");
    let mut lines = text.lines().filter(|l| !l.starts_with('#'));
    let mut checked = 0;
    while let Some(head) = lines.next() {
        let mut it = head.split_whitespace();
        let shape = shape_of(it.next().unwrap());
        let k: u32 = it.next().unwrap().parse().unwrap();
        let se = StructuringElement::new(shape, k).unwrap();
        let m = se.to_matrix();
        for i in 0..k as usize {
            let row = lines.next().unwrap();
            let v: Vec<usize> = row.split_whitespace().map(|x| x.parse().unwrap()).collect();
            let expect: Vec<u8> = (0..k as usize)
                .map(|j| u8::from(j >= v[0] && j < v[1]))
                .collect();
            assert_eq!(
                &m[i * k as usize..(i + 1) * k as usize],
                &expect[..],
                "{shape:?} k={k} row {i}"
            );
        }
        checked += 1;
    }
    assert_eq!(checked, 2 * 36);
}

fn unpack(hex: &str, w: u32, h: u32) -> Mask {
    let bytes: Vec<u8> = (0..hex.len() / 2)
        .map(|i| u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).unwrap())
        .collect();
    let n = (w * h) as usize;
    let data = (0..n).map(|i| (bytes[i / 8] >> (7 - i % 8)) & 1).collect();
    Mask::from_vec(w, h, data).unwrap()
}

#[test]
fn dilation_matches_cv2_dilate() {
    let text = include_str!("fixtures/cv2_dilate.txt");
    let mut n = 0;
    for line in text.lines().filter(|l| !l.starts_with('#')) {
        let f: Vec<&str> = line.split_whitespace().collect();
        let shape = shape_of(f[0]);
        let k: u32 = f[1].parse().unwrap();
        let (w, h): (u32, u32) = (f[2].parse().unwrap(), f[3].parse().unwrap());
        let input = unpack(f[4], w, h);
        let expect = unpack(f[5], w, h);
        let se = StructuringElement::new(shape, k).unwrap();
        assert_eq!(dilate(&input, &se), expect, "{line}");
        assert_eq!(dilate_reference(&input, &se), expect, "reference: {line}");
        n += 1;
    }
    assert_eq!(n, 16 * 2 * 5);
}

#[test]
fn bad_kernel_sizes_are_typed_errors() {
    for k in [0, 2, 14, MAX_KERNEL_SIZE + 1, MAX_KERNEL_SIZE + 2] {
        for shape in [KernelShape::Square, KernelShape::Ellipse] {
            let e = StructuringElement::new(shape, k).unwrap_err();
            assert!(
                matches!(e, PclError::InvalidKernel { size, .. } if size == k),
                "{k}"
            );
        }
    }
    assert!(StructuringElement::ellipse(MAX_KERNEL_SIZE).is_ok());
}

#[test]
fn ellipse_15_is_the_papers_kernel() {
    let se = StructuringElement::ellipse(15).unwrap();
    assert_eq!(se.radius(), 7);
    let widths: Vec<u32> = (-7..=7).map(|dy| se.half_width(dy).unwrap()).collect();
    // Row lengths 1, 9, 11, 13, 13, 15 ×5, 13, 13, 11, 9, 1 of cv2's 15×15 ellipse.
    assert_eq!(widths, vec![0, 4, 5, 6, 6, 7, 7, 7, 7, 7, 6, 6, 5, 4, 0]);
    assert_eq!(se.half_width(8), None);
    assert_eq!(se.to_matrix().iter().map(|&b| b as u32).sum::<u32>(), 169);
}

#[test]
fn empty_mask_and_full_mask() {
    let se = StructuringElement::ellipse(5).unwrap();
    let empty = Mask::new(9, 7);
    assert!(dilate_runs(&empty, &se).is_empty());
    assert_eq!(dilate(&empty, &se), empty);
    let full = Mask::from_fn(9, 7, |_, _| true);
    assert_eq!(dilate(&full, &se), full);
    // A zero-sized image is fine too.
    let none = Mask::new(0, 0);
    assert_eq!(dilate(&none, &se), none);
}

#[test]
fn kernel_larger_than_the_image() {
    let m = Mask::from_fn(6, 4, |u, v| u == 5 && v == 0);
    let se = StructuringElement::square(61).unwrap();
    assert_eq!(dilate(&m, &se), Mask::from_fn(6, 4, |_, _| true));
    let se = StructuringElement::ellipse(201).unwrap();
    assert_eq!(dilate(&m, &se), dilate_reference(&m, &se));
}

#[test]
fn run_mask_round_trip_and_queries() {
    let m = Mask::from_fn(37, 11, |u, v| (u * 7 + v * 3) % 5 < 2 || (u > 20 && v == 4));
    let runs = RunMask::from_mask(&m);
    assert_eq!(runs.to_mask(), m);
    assert_eq!(runs.count(), m.count());
    assert_eq!(runs.bbox(), m.bbox());
    assert_eq!(fast_bbox(&m), m.bbox());
    for v in 0..12 {
        for u in 0..38 {
            assert_eq!(runs.get(u, v), m.get(u, v), "{u} {v}");
        }
    }
    let full = RunMask::full(5, 3);
    assert_eq!(full.count(), 15);
    let rect = RunMask::rect(5, 3, 1, 1, 9, 2);
    assert_eq!(rect.to_mask(), Mask::from_fn(5, 3, |u, v| u >= 1 && v == 1));
}

fn mask_strategy(max_w: u32, max_h: u32) -> impl Strategy<Value = Mask> {
    (1..=max_w, 1..=max_h, 0usize..5, any::<u64>(), any::<bool>()).prop_map(
        |(w, h, density, seed, touch)| {
            // A small xorshift stream: cheap, deterministic per case.
            let mut s = seed | 1;
            let mut next = move || {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                s
            };
            let thresholds = [0u64, 1 << 58, 1 << 60, 1 << 62, 3 << 62];
            let t = thresholds[density];
            let mut m = Mask::from_fn(w, h, |_, _| next() < t);
            if touch {
                // Force pixels on all four borders and in the corners.
                let (a, b) = (
                    (next() % u64::from(w)) as u32,
                    (next() % u64::from(h)) as u32,
                );
                m.set(a, 0, true);
                m.set(a, h - 1, true);
                m.set(0, b, true);
                m.set(w - 1, b, true);
                m.set(w - 1, h - 1, true);
            }
            m
        },
    )
}

fn element_strategy(max_k: u32) -> impl Strategy<Value = StructuringElement> {
    (0..=max_k / 2, any::<bool>()).prop_map(|(r, ellipse)| {
        let shape = if ellipse {
            KernelShape::Ellipse
        } else {
            KernelShape::Square
        };
        StructuringElement::new(shape, 2 * r + 1).unwrap()
    })
}

/// Eq. (0) written out from the kernel matrix (OpenCV's layout, checked
/// against `cv2.getStructuringElement` above), independent of the crate's
/// own reference: `out(u, v) = max over M[i][j] = 1 of in(u + j - r, v + i - r)`.
fn naive_dilate(mask: &Mask, se: &StructuringElement) -> Mask {
    let k = se.size() as i64;
    let r = k / 2;
    let m = se.to_matrix();
    let (w, h) = (i64::from(mask.width()), i64::from(mask.height()));
    Mask::from_fn(mask.width(), mask.height(), |u, v| {
        (0..k).any(|i| {
            (0..k).any(|j| {
                let (x, y) = (i64::from(u) + j - r, i64::from(v) + i - r);
                m[(i * k + j) as usize] == 1
                    && (0..w).contains(&x)
                    && (0..h).contains(&y)
                    && mask.get(x as u32, y as u32)
            })
        })
    })
}

/// `a ⊆ b`, pixel by pixel.
fn subset(a: &Mask, b: &Mask) -> bool {
    a.data().iter().zip(b.data()).all(|(&x, &y)| x <= y)
}

fn shape(ellipse: bool) -> KernelShape {
    if ellipse {
        KernelShape::Ellipse
    } else {
        KernelShape::Square
    }
}

// 1,000 cases each; masks of at most 40 × 30 pixels keep the naive
// references (O(w · h · k²)) to a few seconds in the dev profile.
proptest! {
    #![proptest_config(ProptestConfig { cases: 1000, ..ProptestConfig::default() })]

    /// The main property: the fast path equals eq. (0) computed naively,
    /// both by the crate's reference and by the kernel matrix.
    #[test]
    fn dilation_equals_naive(mask in mask_strategy(28, 22), se in element_strategy(21)) {
        let fast = dilate(&mask, &se);
        let slow = dilate_reference(&mask, &se);
        prop_assert_eq!(&fast, &slow);
        prop_assert_eq!(&fast, &naive_dilate(&mask, &se));
        let runs = dilate_runs(&mask, &se);
        prop_assert_eq!(runs.count(), slow.count());
        prop_assert_eq!(runs.to_mask(), slow);
        prop_assert_eq!(fast_bbox(&mask), mask.bbox());
    }

    /// Large kernels (up to 61 and past the image size) on small masks.
    #[test]
    fn large_kernels_equal_naive(mask in mask_strategy(40, 30), se in element_strategy(61)) {
        let fast = dilate(&mask, &se);
        prop_assert_eq!(&fast, &dilate_reference(&mask, &se));
        prop_assert_eq!(&fast, &naive_dilate(&mask, &se));
    }

    /// Dilation is extensive (`A ⊆ δ(A)`), monotone in the mask
    /// (`A ⊆ B ⇒ δ(A) ⊆ δ(B)`) and monotone in the kernel size for the same
    /// shape (`δ_k(A) ⊆ δ_{k+2}(A)`).
    #[test]
    fn extensive_and_monotone(
        mask in mask_strategy(30, 30),
        extra in mask_strategy(30, 30),
        r in 0u32..10,
        ellipse in any::<bool>(),
    ) {
        let se = StructuringElement::new(shape(ellipse), 2 * r + 1).unwrap();
        let bigger_se = StructuringElement::new(shape(ellipse), 2 * r + 3).unwrap();
        // B = A ∪ (extra, cropped / padded to A's size).
        let b = Mask::from_fn(mask.width(), mask.height(), |u, v| {
            mask.get(u, v) || (u < extra.width() && v < extra.height() && extra.get(u, v))
        });
        let da = dilate(&mask, &se);
        prop_assert!(subset(&mask, &da), "not extensive");
        prop_assert!(subset(&da, &dilate(&b, &se)), "not monotone in the mask");
        prop_assert!(subset(&da, &dilate(&mask, &bigger_se)), "not monotone in the kernel");
    }

    /// Idempotent exactly where it should be: the 1 × 1 element is the
    /// identity; the empty and the full mask are fixed points of every
    /// element; any other element grows a lone pixel again on a second
    /// pass (dilation is not idempotent in general); and two passes of a
    /// `k × k` square are one pass of the `(2k − 1) × (2k − 1)` square.
    #[test]
    fn idempotent_where_it_should_be(
        mask in mask_strategy(30, 24),
        r in 0u32..8,
        ellipse in any::<bool>(),
    ) {
        let (w, h) = (mask.width(), mask.height());
        let se = StructuringElement::new(shape(ellipse), 2 * r + 1).unwrap();
        let once = dilate(&mask, &se);
        let twice = dilate(&once, &se);
        prop_assert!(subset(&once, &twice));
        if r == 0 {
            prop_assert_eq!(&once, &mask);
            prop_assert_eq!(&twice, &once);
        }
        for fixed in [Mask::new(w, h), Mask::from_fn(w, h, |_, _| true)] {
            let d = dilate(&fixed, &se);
            prop_assert_eq!(&d, &fixed);
            prop_assert_eq!(&dilate(&d, &se), &d);
        }
        // A lone pixel in the middle of a (4r + 3)-square image: the second
        // pass reaches pixels 2r away, the first only r.
        if r > 0 {
            let n = 4 * r + 3;
            let c = 2 * r + 1;
            let dot = Mask::from_fn(n, n, |u, v| (u, v) == (c, c));
            let d1 = dilate(&dot, &se);
            let d2 = dilate(&d1, &se);
            prop_assert!(d2.count() > d1.count(), "a second pass did not grow a dot");
            prop_assert!(!d1.get(c + 2 * r, c) && d2.get(c + 2 * r, c));
        }
        if !ellipse {
            let double = StructuringElement::new(KernelShape::Square, 4 * r + 1).unwrap();
            prop_assert_eq!(&twice, &dilate(&mask, &double));
        }
    }
}
