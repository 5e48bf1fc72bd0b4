//! OnnxTextSegmenter end to end with the real ONNX Runtime and the committed
//! tiny model (models/tiny-textseg). The runtime comes from
//! LANGGRASP_ORT_DYLIB (scripts/fetch-onnxruntime.sh prints a path); without
//! it the runtime tests print a notice and pass without running.
#![cfg(feature = "onnx")]

mod common;
use common::*;
use langgrasp_core::{Error, Mask, PartSegmenter, RgbdFrame, SegmentQuery};
use langgrasp_seg::onnx::{self, OnnxTextSegmenter};
use langgrasp_seg::postprocess::{ChannelOrder, Layout, image_tensor};
use langgrasp_seg::{PartFallback, SegError};
use std::path::{Path, PathBuf};

fn model_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("models/tiny-textseg")
}

fn config() -> PathBuf {
    model_dir().join("tiny-textseg.json")
}

fn runtime() -> Option<PathBuf> {
    let r = onnx::runtime_from_env();
    if r.is_none() {
        eprintln!(
            "NOTICE: {} is unset; skipping the ONNX Runtime test (export {}=\"$(scripts/fetch-onnxruntime.sh)\")",
            onnx::ORT_DYLIB_ENV,
            onnx::ORT_DYLIB_ENV
        );
    }
    r
}

const W: u32 = 96;
const H: u32 = 64;

/// Grey background; two yellow patches ("banana"), one red ("apple").
fn scene() -> (RgbdFrame, Mask, Mask, Mask) {
    let mut frame = plain_frame(W, H);
    let y1 = rect(W, H, 6, 8, 36, 30);
    let y2 = rect(W, H, 54, 36, 90, 60);
    let red = rect(W, H, 60, 4, 84, 24);
    for (m, c) in [
        (&y1, [255u8, 255, 0]),
        (&y2, [255, 255, 0]),
        (&red, [255, 0, 0]),
    ] {
        for i in m.indices() {
            frame.rgb.put_pixel(i % W, i / W, image::Rgb(c));
        }
    }
    (frame, y1, y2, red)
}

#[test]
fn runs_the_real_runtime_end_to_end() {
    let Some(dylib) = runtime() else { return };
    let seg = OnnxTextSegmenter::load_with_runtime(config(), &dylib).unwrap();
    let (frame, y1, y2, red) = scene();

    // The runtime's logits equal the tiny model's formula, computed here
    // from the same preprocessed tensor:
    // logit = clamp(8 (0.5 − avgpool(|x − c|²)), −4, 4).
    let (logits, lw, lh) = seg.logits(&frame.rgb, "banana").unwrap();
    assert_eq!((lw, lh), (16, 16));
    let cfg = seg.config();
    let x = image_tensor(
        &frame.rgb,
        32,
        32,
        &cfg.normalization,
        ChannelOrder::Rgb,
        Layout::Nchw,
    );
    let c = [1.0f32, 1.0, -1.0];
    for oy in 0..16 {
        for ox in 0..16 {
            let mut d = 0.0;
            for (dy, dx) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
                let (yy, xx) = (2 * oy + dy, 2 * ox + dx);
                for ch in 0..3 {
                    let v = x[ch * 1024 + yy * 32 + xx] - c[ch];
                    d += v * v;
                }
            }
            let want = (8.0 * (0.5 - d / 4.0)).clamp(-4.0, 4.0);
            let got = logits[oy * 16 + ox];
            assert!((got - want).abs() < 1e-3, "({ox},{oy}): {got} vs {want}");
        }
    }

    let bananas = seg
        .segment(&frame, &SegmentQuery::object("banana"))
        .unwrap();
    assert_eq!(bananas.len(), 2, "two yellow patches, two instances");
    for s in &bananas {
        let iou = s.mask.iou(&y1).unwrap().max(s.mask.iou(&y2).unwrap());
        eprintln!("banana instance: IoU {iou:.3}, score {:.3}", s.score);
        // Symmetric logits put the 0.5 crossing on the true edges: only the
        // resize blur is left (a half-pixel misalignment of the upsampling
        // would cost more than this).
        assert!(iou > 0.85, "IoU {iou}");
        assert!(s.score > 0.5 && s.score <= 1.0);
        assert_eq!(s.object, "banana");
    }
    assert!(bananas[0].score >= bananas[1].score);
    let apple = seg.segment(&frame, &SegmentQuery::object("apple")).unwrap();
    assert_eq!(apple.len(), 1);
    assert!(apple[0].mask.iou(&red).unwrap() > 0.85);
    // A colour word in the prompt: "red apple" is still the red patch.
    let mut q = SegmentQuery::object("red apple");
    q.attributes.clear();
    assert!(seg.segment(&frame, &q).unwrap()[0].mask.iou(&red).unwrap() > 0.85);
    // Nothing blue in view.
    assert!(
        seg.segment(&frame, &SegmentQuery::object("cup"))
            .unwrap()
            .is_empty()
    );
    // The part prompt "handle of banana" carries banana's colour; "handle of
    // hammer" none, so nothing is found, and the fallback's "hammer" neither.
    assert_eq!(
        seg.segment(&frame, &SegmentQuery::part("banana", "handle"))
            .unwrap()
            .len(),
        2
    );
    let fb = PartFallback::new(seg);
    assert!(
        fb.segment(&frame, &SegmentQuery::part("hammer", "handle"))
            .unwrap()
            .is_empty()
    );
}

/// A copy of the tiny model folder with the config edited.
fn edited_config(tag: &str, from: &str, to: &str) -> PathBuf {
    let dir = temp_dir(tag);
    for f in ["model.onnx", "tokenizer.json"] {
        std::fs::copy(model_dir().join(f), dir.join(f)).unwrap();
    }
    let text = std::fs::read_to_string(config()).unwrap();
    assert!(text.contains(from), "{from}");
    let path = dir.join("cfg.json");
    std::fs::write(&path, text.replace(from, to)).unwrap();
    path
}

fn interface_error(cfg: &Path, dylib: &Path) -> String {
    let e = OnnxTextSegmenter::load_with_runtime(cfg, dylib).unwrap_err();
    match e.downcast_backend::<SegError>() {
        Some(SegError::ModelInterface { reason, .. }) => reason.clone(),
        other => panic!("expected a model interface error, got {other:?} ({e})"),
    }
}

#[test]
fn wrong_names_and_sizes_are_typed_errors() {
    let Some(dylib) = runtime() else { return };
    let r = interface_error(
        &edited_config("in-name", "\"pixel_values\"", "\"pixels\""),
        &dylib,
    );
    assert!(r.contains("pixels"), "{r}");
    let r = interface_error(
        &edited_config(
            "out-name",
            "\"output\": \"logits\"",
            "\"output\": \"masks\"",
        ),
        &dylib,
    );
    assert!(r.contains("masks"), "{r}");
    let r = interface_error(
        &edited_config("img-size", "\"image_width\": 32", "\"image_width\": 64"),
        &dylib,
    );
    assert!(r.contains("shape"), "{r}");
    let r = interface_error(
        &edited_config("txt-len", "\"text_length\": 8", "\"text_length\": 77"),
        &dylib,
    );
    assert!(r.contains("shape"), "{r}");
    let r = interface_error(
        &edited_config(
            "txt-type",
            "\"token_type\": \"int64\"",
            "\"token_type\": \"int32\"",
        ),
        &dylib,
    );
    assert!(r.contains("Int64"), "{r}");
    let r = interface_error(
        &edited_config("layout", "\"layout\": \"nchw\"", "\"layout\": \"nhwc\""),
        &dylib,
    );
    assert!(r.contains("shape"), "{r}");
    let r = interface_error(
        &edited_config(
            "no-mask",
            "\"attention_mask_input\": \"attention_mask\",",
            "",
        ),
        &dylib,
    );
    assert!(r.contains("inputs"), "{r}");
    // A file that is not an ONNX model.
    let cfg = edited_config("garbage", "\"model.onnx\"", "\"tokenizer.json\"");
    interface_error(&cfg, &dylib);
    // A model file that does not exist.
    let cfg = edited_config("missing", "\"model.onnx\"", "\"nope.onnx\"");
    let e = OnnxTextSegmenter::load_with_runtime(&cfg, &dylib).unwrap_err();
    assert!(matches!(e, Error::Io { .. }), "{e}");
}

#[test]
fn missing_runtime_library_is_a_typed_error() {
    // Runs with or without a runtime: a path that is not a library.
    let e = OnnxTextSegmenter::load_with_runtime(
        config(),
        Path::new("/nonexistent/libonnxruntime.so.1.31.1"),
    )
    .unwrap_err();
    assert!(
        matches!(
            e.downcast_backend::<SegError>(),
            Some(SegError::RuntimeLoad { .. })
        ),
        "{e}"
    );
    if onnx::runtime_from_env().is_none() {
        let e = OnnxTextSegmenter::load(config()).unwrap_err();
        assert!(
            matches!(
                e.downcast_backend::<SegError>(),
                Some(SegError::RuntimeNotConfigured)
            ),
            "{e}"
        );
    }
}

#[test]
fn a_file_that_is_not_a_library_is_a_typed_error() {
    // Only meaningful before any environment exists in this process, so it
    // runs in its own test binary order-independently: a non-library file
    // fails to dlopen either way (when an environment already exists the
    // file check passes and the shared environment is reused, so skip).
    if onnx::runtime_from_env().is_some() {
        return;
    }
    let e = OnnxTextSegmenter::load_with_runtime(config(), &model_dir().join("tokenizer.json"))
        .unwrap_err();
    assert!(
        matches!(
            e.downcast_backend::<SegError>(),
            Some(SegError::RuntimeLoad { .. })
        ),
        "{e}"
    );
}
