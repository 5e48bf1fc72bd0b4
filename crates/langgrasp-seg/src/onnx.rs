//! [`OnnxTextSegmenter`]: a text-prompted segmentation network exported to
//! ONNX (CLIPSeg-style: an image and a tokenised prompt in, per-pixel logits
//! out), run by ONNX Runtime through the `ort` crate.
//!
//! # The model folder
//!
//! A JSON config ([`OnnxTextConfig`]) sits beside the model and names the
//! files, the tensor names and sizes, the preprocessing and the
//! postprocessing:
//!
//! ```json
//! {
//!   "model": "model.onnx",
//!   "tokenizer": "tokenizer.json",
//!   "image_input": "pixel_values",
//!   "text_input": "input_ids",
//!   "attention_mask_input": "attention_mask",
//!   "output": "logits",
//!   "image_width": 352,
//!   "image_height": 352,
//!   "text_length": 77,
//!   "pad_token_id": 49407,
//!   "normalization": {"scale": 0.00392157, "mean": [0.48145466, 0.4578275, 0.40821073],
//!                     "std": [0.26862954, 0.26130258, 0.27577711]},
//!   "channel_order": "rgb",
//!   "layout": "nchw",
//!   "instances": {"threshold": 0.4, "min_area_px": 400},
//!   "object_prompt": "a photo of a {object}",
//!   "part_prompt": "the {part} of a {object}"
//! }
//! ```
//!
//! The segmenter: renders the prompt from the query; tokenises it with the
//! `tokenizers` crate from `tokenizer.json` (special tokens added, then
//! truncated or padded with `pad_token_id` to `text_length`, attention mask
//! 1 on real tokens); resizes and normalises the frame
//! ([`postprocess::image_tensor`]); runs the model; takes the output's last
//! two dimensions as the logit map (`[H, W]`, `[1, H, W]` and `[1, 1, H, W]`
//! are accepted), upsamples it to the frame, applies the sigmoid (unless
//! `output_is_logits` is false), thresholds and splits it into instances
//! ([`postprocess::instances_from_probabilities`]).
//!
//! At load the model's declared inputs and outputs are checked against the
//! config: a missing name, a wrong element type, rank or static size is a
//! [`SegError::ModelInterface`].
//!
//! # The runtime
//!
//! `ort` is built with `load-dynamic`: the ONNX Runtime library (1.31 or
//! newer, the CPU build from PyPI's `onnxruntime` wheel will do) is opened
//! when the first model is loaded — from the path given, or from the
//! `LANGGRASP_ORT_DYLIB` environment variable. `scripts/fetch-onnxruntime.sh`
//! fetches it into `.runtime/`:
//!
//! ```sh
//! export LANGGRASP_ORT_DYLIB="$(scripts/fetch-onnxruntime.sh)"
//! ```
//!
//! A missing or unloadable library is [`SegError::RuntimeNotConfigured`] or
//! [`SegError::RuntimeLoad`], never a panic. ONNX Runtime allows one
//! environment per process: this crate creates it once and shares it; a
//! program that already made one (for another model) passes it to
//! [`OnnxTextSegmenter::load_with_environment`].
//!
//! # Exporting a real CLIPSeg
//!
//! With `pip install torch transformers onnx` (once, on any machine):
//!
//! ```python
//! import torch
//! from transformers import CLIPSegForImageSegmentation, CLIPSegProcessor
//! name = "CIDAS/clipseg-rd64-refined"
//! model = CLIPSegForImageSegmentation.from_pretrained(name).eval()
//! proc = CLIPSegProcessor.from_pretrained(name)
//! proc.tokenizer.save_pretrained("clipseg")          # writes clipseg/tokenizer.json
//!
//! class Wrap(torch.nn.Module):
//!     def __init__(self, m):
//!         super().__init__(); self.m = m
//!     def forward(self, input_ids, pixel_values, attention_mask):
//!         out = self.m(input_ids=input_ids, pixel_values=pixel_values,
//!                      attention_mask=attention_mask)
//!         return out.logits.reshape(1, 352, 352)
//!
//! ids = torch.zeros(1, 77, dtype=torch.long)
//! torch.onnx.export(Wrap(model), (ids, torch.zeros(1, 3, 352, 352), torch.ones_like(ids)),
//!                   "clipseg/model.onnx", opset_version=17,
//!                   input_names=["input_ids", "pixel_values", "attention_mask"],
//!                   output_names=["logits"])
//! ```
//!
//! then write the config above as `clipseg/clipseg.json` and load it with
//! `OnnxTextSegmenter::load("clipseg/clipseg.json")`. CLIPSeg's logits are
//! 352 × 352 for the whole frame; its masks are coarse, so a
//! [`crate::PartFallback`] and a generous `min_area_px` suit it.
//! `models/tiny-textseg/` in this crate is a 1 kB model with the same
//! interface, made by `make_tiny_textseg.py`, that the tests run.

use crate::error::SegError;
use crate::postprocess::{self, ChannelOrder, InstanceParams, Layout, Normalization};
use langgrasp_core::{Error, PartSegmenter, Result, RgbImage, RgbdFrame, Segment, SegmentQuery};
use ort::environment::Environment;
use ort::session::Session;
use ort::value::{Tensor, TensorElementType, ValueType};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

/// The `ort` crate this module is built on (for
/// [`OnnxTextSegmenter::load_with_environment`]).
pub use ort;

/// The environment variable naming the ONNX Runtime library.
pub const ORT_DYLIB_ENV: &str = "LANGGRASP_ORT_DYLIB";

/// The integer type of the token tensors.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TokenType {
    /// 64-bit (PyTorch exports).
    #[default]
    Int64,
    /// 32-bit.
    Int32,
}

/// The config beside a model (see the [module docs](self)). File names are
/// relative to the config's folder.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OnnxTextConfig {
    /// The ONNX model file.
    pub model: String,
    /// The Hugging Face `tokenizer.json`.
    pub tokenizer: String,
    /// Name of the image input (float32, `[1, 3, H, W]` or `[1, H, W, 3]`).
    pub image_input: String,
    /// Name of the token-id input (`[1, L]`).
    pub text_input: String,
    /// Name of the attention-mask input (`[1, L]`, same type as the ids), if the model has one.
    #[serde(default)]
    pub attention_mask_input: Option<String>,
    /// Name of the logit output.
    pub output: String,
    /// Network input width in pixels.
    pub image_width: u32,
    /// Network input height in pixels.
    pub image_height: u32,
    /// Token sequence length `L` (prompts are padded or truncated to it).
    pub text_length: usize,
    /// Padding token id (default: the tokenizer's padding id, else 0).
    #[serde(default)]
    pub pad_token_id: Option<u32>,
    /// Integer type of the token tensors.
    #[serde(default)]
    pub token_type: TokenType,
    /// Pixel normalisation (default CLIP's).
    #[serde(default)]
    pub normalization: Normalization,
    /// Channel order of the image tensor.
    #[serde(default)]
    pub channel_order: ChannelOrder,
    /// Layout of the image tensor.
    #[serde(default)]
    pub layout: Layout,
    /// Whether the output holds logits (sigmoid applied) or probabilities.
    #[serde(default = "yes")]
    pub output_is_logits: bool,
    /// Threshold, minimum area, connectivity of the instances.
    #[serde(default)]
    pub instances: InstanceParams,
    /// Prompt for a whole object; `{object}` is replaced.
    #[serde(default = "default_object_prompt")]
    pub object_prompt: String,
    /// Prompt for a part; `{object}` and `{part}` are replaced.
    #[serde(default = "default_part_prompt")]
    pub part_prompt: String,
    /// Threads for one inference (default: the runtime's choice, one per core).
    #[serde(default)]
    pub intra_threads: Option<usize>,
}

fn yes() -> bool {
    true
}
fn default_object_prompt() -> String {
    "{object}".into()
}
fn default_part_prompt() -> String {
    "{part} of {object}".into()
}

impl OnnxTextConfig {
    /// Parses and checks a config document (`path` only names it in errors).
    pub fn from_json_str(text: &str, path: &Path) -> Result<Self> {
        let cfg: OnnxTextConfig = serde_json::from_str(text).map_err(|e| Error::Json {
            what: path.display().to_string(),
            reason: e.to_string(),
        })?;
        let bad = |reason: &str| -> Error {
            SegError::BadConfig {
                path: path.display().to_string(),
                reason: reason.into(),
            }
            .into()
        };
        if cfg.image_width == 0 || cfg.image_height == 0 || cfg.text_length == 0 {
            return Err(bad(
                "image_width, image_height and text_length must be positive",
            ));
        }
        if !cfg.normalization.is_valid() {
            return Err(bad(
                "normalization: numbers must be finite and std positive",
            ));
        }
        let t = cfg.instances.threshold;
        if !(t.is_finite() && (0.0..=1.0).contains(&t)) {
            return Err(bad("instances.threshold must lie in 0..1"));
        }
        if !cfg.object_prompt.contains("{object}") {
            return Err(bad("object_prompt must contain {object}"));
        }
        if !cfg.part_prompt.contains("{part}") {
            return Err(bad("part_prompt must contain {part}"));
        }
        Ok(cfg)
    }

    /// Reads and checks a config file.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
            path: path.display().to_string(),
            source,
        })?;
        Self::from_json_str(&text, path)
    }

    /// The prompt for a query.
    pub fn prompt(&self, query: &SegmentQuery) -> String {
        match &query.part {
            None => self.object_prompt.replace("{object}", query.object.trim()),
            Some(p) => self
                .part_prompt
                .replace("{object}", query.object.trim())
                .replace("{part}", p.trim()),
        }
    }
}

static ENVIRONMENT: Mutex<Option<Environment>> = Mutex::new(None);

/// The process-wide ONNX Runtime environment, created on first use from the
/// library at `dylib` (later calls reuse it, whatever path they name).
pub fn runtime_environment(dylib: &Path) -> Result<Environment> {
    let load_err = |reason: String| SegError::RuntimeLoad {
        path: dylib.display().to_string(),
        reason,
    };
    // Checked even when the environment exists, so that a wrong path is
    // reported the same way whatever was loaded before.
    if !dylib.is_file() {
        return Err(load_err("no such file".into()).into());
    }
    let mut guard = ENVIRONMENT
        .lock()
        .map_err(|_| SegError::Runtime("environment lock poisoned".into()))?;
    if let Some(env) = guard.as_ref() {
        return Ok(env.clone());
    }
    let env = ort::init_from(dylib)
        .map_err(|e| load_err(e.to_string()))?
        .with_name("langgrasp")
        .build()
        .map_err(|e| SegError::Runtime(e.to_string()))?;
    *guard = Some(env.clone());
    Ok(env)
}

/// The runtime library named by `LANGGRASP_ORT_DYLIB`, if set and non-empty.
pub fn runtime_from_env() -> Option<PathBuf> {
    std::env::var_os(ORT_DYLIB_ENV)
        .filter(|s| !s.is_empty())
        .map(PathBuf::from)
}

/// A text-prompted ONNX segmenter (see the [module docs](self)).
pub struct OnnxTextSegmenter {
    session: Mutex<Session>,
    tokenizer: tokenizers::Tokenizer,
    config: OnnxTextConfig,
    model_path: PathBuf,
    pad_id: u32,
    name: String,
}

impl std::fmt::Debug for OnnxTextSegmenter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OnnxTextSegmenter")
            .field("model", &self.model_path)
            .field("config", &self.config)
            .finish()
    }
}

impl OnnxTextSegmenter {
    /// Loads the model a config names, with the runtime from `LANGGRASP_ORT_DYLIB`.
    pub fn load(config_path: impl AsRef<Path>) -> Result<Self> {
        let dylib = runtime_from_env().ok_or(SegError::RuntimeNotConfigured)?;
        Self::load_with_runtime(config_path, &dylib)
    }

    /// Loads the model a config names, with the runtime library at `dylib`.
    pub fn load_with_runtime(config_path: impl AsRef<Path>, dylib: &Path) -> Result<Self> {
        let env = runtime_environment(dylib)?;
        Self::load_with_environment(config_path, &env)
    }

    /// Loads the model a config names in an existing environment.
    pub fn load_with_environment(config_path: impl AsRef<Path>, env: &Environment) -> Result<Self> {
        let config_path = config_path.as_ref();
        let config = OnnxTextConfig::load(config_path)?;
        let dir = config_path.parent().unwrap_or(Path::new("."));
        let model_path = dir.join(&config.model);
        let tok_path = dir.join(&config.tokenizer);
        let tokenizer =
            tokenizers::Tokenizer::from_file(&tok_path).map_err(|e| SegError::Tokenizer {
                path: tok_path.display().to_string(),
                reason: e.to_string(),
            })?;
        if !model_path.is_file() {
            return Err(Error::Io {
                path: model_path.display().to_string(),
                source: std::io::Error::new(std::io::ErrorKind::NotFound, "model file not found"),
            });
        }
        let rt = |e: String| SegError::Runtime(e);
        let mut builder = Session::builder(env).map_err(|e| rt(e.to_string()))?;
        if let Some(n) = config.intra_threads {
            builder = builder
                .with_intra_threads(n)
                .map_err(|e| rt(e.to_string()))?;
        }
        let session =
            builder
                .commit_from_file(&model_path)
                .map_err(|e| SegError::ModelInterface {
                    model: model_path.display().to_string(),
                    reason: format!("the runtime cannot load it: {e}"),
                })?;
        check_interface(&session, &config, &model_path)?;
        let pad_id = config
            .pad_token_id
            .or_else(|| tokenizer.get_padding().map(|p| p.pad_id))
            .unwrap_or(0);
        let name = format!(
            "onnx-text({})",
            model_path
                .file_name()
                .and_then(|s| s.to_str())
                .unwrap_or("model")
        );
        Ok(OnnxTextSegmenter {
            session: Mutex::new(session),
            tokenizer,
            config,
            model_path,
            pad_id,
            name,
        })
    }

    /// The config.
    pub fn config(&self) -> &OnnxTextConfig {
        &self.config
    }

    /// Token ids and attention mask for a prompt, `text_length` long.
    pub fn tokens(&self, prompt: &str) -> Result<(Vec<i64>, Vec<i64>)> {
        encode_prompt(
            &self.tokenizer,
            prompt,
            self.config.text_length,
            self.pad_id,
        )
        .map_err(|reason| -> Error {
            SegError::Tokenizer {
                path: self.config.tokenizer.clone(),
                reason,
            }
            .into()
        })
    }

    /// The model's logit map for `prompt` on `rgb`: `(values, width, height)`
    /// at the model's output resolution.
    pub fn logits(&self, rgb: &RgbImage, prompt: &str) -> Result<(Vec<f32>, usize, usize)> {
        let c = &self.config;
        let (ids, mask) = self.tokens(prompt)?;
        let pixels = postprocess::image_tensor(
            rgb,
            c.image_width,
            c.image_height,
            &c.normalization,
            c.channel_order,
            c.layout,
        );
        let (w, h) = (c.image_width as usize, c.image_height as usize);
        let shape = match c.layout {
            Layout::Nchw => [1usize, 3, h, w],
            Layout::Nhwc => [1usize, h, w, 3],
        };
        let rt = |e: ort::Error| SegError::Runtime(e.to_string());
        let mut inputs: Vec<(
            std::borrow::Cow<'static, str>,
            ort::session::SessionInputValue<'static>,
        )> = Vec::new();
        inputs.push((
            c.image_input.clone().into(),
            Tensor::from_array((shape, pixels)).map_err(rt)?.into(),
        ));
        let l = c.text_length;
        let int_tensor =
            |v: Vec<i64>| -> Result<ort::session::SessionInputValue<'static>, SegError> {
                Ok(match c.token_type {
                    TokenType::Int64 => Tensor::from_array(([1usize, l], v)).map_err(rt)?.into(),
                    TokenType::Int32 => {
                        let v32: Vec<i32> = v
                            .iter()
                            .map(|&x| x.clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32)
                            .collect();
                        Tensor::from_array(([1usize, l], v32)).map_err(rt)?.into()
                    }
                })
            };
        inputs.push((c.text_input.clone().into(), int_tensor(ids)?));
        if let Some(name) = &c.attention_mask_input {
            inputs.push((name.clone().into(), int_tensor(mask)?));
        }
        let mut session = self
            .session
            .lock()
            .map_err(|_| SegError::Runtime("session lock poisoned".into()))?;
        let outputs = session.run(inputs).map_err(rt)?;
        let value = outputs
            .get(&c.output)
            .ok_or_else(|| SegError::ModelInterface {
                model: self.model_path.display().to_string(),
                reason: format!("no output '{}' after running", c.output),
            })?;
        let (oshape, data) = value.try_extract_tensor::<f32>().map_err(rt)?;
        let dims: Vec<i64> = oshape.iter().copied().collect();
        let iface = |reason: String| SegError::ModelInterface {
            model: self.model_path.display().to_string(),
            reason,
        };
        if dims.len() < 2 || dims[..dims.len() - 2].iter().any(|&d| d != 1) {
            return Err(iface(format!(
                "output '{}' has shape {dims:?}, expected [.., 1, H, W]",
                c.output
            ))
            .into());
        }
        let (oh, ow) = (dims[dims.len() - 2], dims[dims.len() - 1]);
        if oh <= 0 || ow <= 0 || data.len() != (oh * ow) as usize {
            return Err(iface(format!("output '{}' has shape {dims:?}", c.output)).into());
        }
        Ok((data.to_vec(), ow as usize, oh as usize))
    }
}

/// Tokenises `prompt` (special tokens added), truncates or pads it with
/// `pad_id` to `length`: `(ids, attention mask)`, the mask 1 on real tokens.
pub fn encode_prompt(
    tokenizer: &tokenizers::Tokenizer,
    prompt: &str,
    length: usize,
    pad_id: u32,
) -> Result<(Vec<i64>, Vec<i64>), String> {
    let enc = tokenizer.encode(prompt, true).map_err(|e| e.to_string())?;
    let mut ids: Vec<i64> = enc
        .get_ids()
        .iter()
        .take(length)
        .map(|&i| i64::from(i))
        .collect();
    let mut mask = vec![1i64; ids.len()];
    ids.resize(length, i64::from(pad_id));
    mask.resize(length, 0);
    Ok((ids, mask))
}

fn tensor_dims(vt: &ValueType) -> Option<(TensorElementType, Vec<i64>)> {
    match vt {
        ValueType::Tensor { ty, shape, .. } => Some((*ty, shape.iter().copied().collect())),
        _ => None,
    }
}

/// Checks the session's declared inputs and outputs against the config.
fn check_interface(session: &Session, c: &OnnxTextConfig, model: &Path) -> Result<(), SegError> {
    let err = |reason: String| SegError::ModelInterface {
        model: model.display().to_string(),
        reason,
    };
    let input_names: Vec<&str> = session.inputs().iter().map(|o| o.name()).collect();
    let find_input = |name: &str| {
        session
            .inputs()
            .iter()
            .find(|o| o.name() == name)
            .ok_or_else(|| err(format!("no input '{name}' (the model has {input_names:?})")))
    };
    let dim_ok = |got: i64, want: usize| got < 0 || got as usize == want;
    // Image.
    let img = find_input(&c.image_input)?;
    let (ty, dims) = tensor_dims(img.dtype())
        .ok_or_else(|| err(format!("input '{}' is not a tensor", c.image_input)))?;
    if ty != TensorElementType::Float32 {
        return Err(err(format!(
            "input '{}' is {ty:?}, expected Float32",
            c.image_input
        )));
    }
    let want = match c.layout {
        Layout::Nchw => [1, 3, c.image_height as usize, c.image_width as usize],
        Layout::Nhwc => [1, c.image_height as usize, c.image_width as usize, 3],
    };
    if dims.len() != 4 || !dims.iter().zip(want).all(|(&g, w)| dim_ok(g, w)) {
        return Err(err(format!(
            "input '{}' has shape {dims:?}, the config says {want:?}",
            c.image_input
        )));
    }
    // Tokens.
    let want_ty = match c.token_type {
        TokenType::Int64 => TensorElementType::Int64,
        TokenType::Int32 => TensorElementType::Int32,
    };
    let mut text_names = vec![c.text_input.as_str()];
    if let Some(m) = &c.attention_mask_input {
        text_names.push(m);
    }
    for name in text_names {
        let t = find_input(name)?;
        let (ty, dims) =
            tensor_dims(t.dtype()).ok_or_else(|| err(format!("input '{name}' is not a tensor")))?;
        if ty != want_ty {
            return Err(err(format!(
                "input '{name}' is {ty:?}, the config says {want_ty:?}"
            )));
        }
        if dims.len() != 2 || !dim_ok(dims[0], 1) || !dim_ok(dims[1], c.text_length) {
            return Err(err(format!(
                "input '{name}' has shape {dims:?}, the config says [1, {}]",
                c.text_length
            )));
        }
    }
    let named = 2 + usize::from(c.attention_mask_input.is_some());
    if session.inputs().len() != named {
        return Err(err(format!(
            "the model has inputs {input_names:?}, the config feeds {named} of them"
        )));
    }
    // Output.
    let out = session
        .outputs()
        .iter()
        .find(|o| o.name() == c.output)
        .ok_or_else(|| {
            let names: Vec<&str> = session.outputs().iter().map(|o| o.name()).collect();
            err(format!(
                "no output '{}' (the model has {names:?})",
                c.output
            ))
        })?;
    let (ty, dims) = tensor_dims(out.dtype())
        .ok_or_else(|| err(format!("output '{}' is not a tensor", c.output)))?;
    if ty != TensorElementType::Float32 {
        return Err(err(format!(
            "output '{}' is {ty:?}, expected Float32",
            c.output
        )));
    }
    if !(2..=4).contains(&dims.len()) || dims[..dims.len() - 2].iter().any(|&d| d > 1) {
        return Err(err(format!(
            "output '{}' has shape {dims:?}, expected [H, W], [1, H, W] or [1, 1, H, W]",
            c.output
        )));
    }
    Ok(())
}

impl PartSegmenter for OnnxTextSegmenter {
    fn name(&self) -> &str {
        &self.name
    }

    fn segment(&self, frame: &RgbdFrame, query: &SegmentQuery) -> Result<Vec<Segment>> {
        let prompt = self.config.prompt(query);
        let (logits, lw, lh) = self.logits(&frame.rgb, &prompt)?;
        let (w, h) = (frame.rgb.width(), frame.rgb.height());
        let mut up = postprocess::upsample_bilinear(&logits, lw, lh, w as usize, h as usize);
        if self.config.output_is_logits {
            up.iter_mut().for_each(|x| *x = postprocess::sigmoid(*x));
        }
        Ok(
            postprocess::instances_from_probabilities(&up, w, h, &self.config.instances)
                .into_iter()
                .map(|(mask, score)| Segment {
                    object: query.object.clone(),
                    part: query.part.clone(),
                    mask,
                    score,
                    part_fallback: false,
                })
                .collect(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn model_dir() -> PathBuf {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("models/tiny-textseg")
    }

    #[test]
    fn committed_tokenizer_encodes_prompts() {
        let tok = tokenizers::Tokenizer::from_file(model_dir().join("tokenizer.json")).unwrap();
        let (ids, mask) = encode_prompt(&tok, "Yellow banana", 8, 0).unwrap();
        // [CLS] yellow banana [SEP] and padding.
        assert_eq!(ids, vec![2, 14, 8, 3, 0, 0, 0, 0]);
        assert_eq!(mask, vec![1, 1, 1, 1, 0, 0, 0, 0]);
        // Unknown words become [UNK]; "apples" splits into apple + ##s.
        let (ids, _) = encode_prompt(&tok, "zebra apples", 8, 0).unwrap();
        assert_eq!(&ids[..5], &[2, 1, 9, 20, 3]);
        // Truncation to the sequence length.
        let (ids, mask) = encode_prompt(&tok, "a a a a a a a a a a", 4, 0).unwrap();
        assert_eq!((ids.len(), mask), (4, vec![1, 1, 1, 1]));
    }

    #[test]
    fn config_parsing_and_prompts() {
        let path = model_dir().join("tiny-textseg.json");
        let cfg = OnnxTextConfig::load(&path).unwrap();
        assert_eq!(
            (cfg.image_width, cfg.image_height, cfg.text_length),
            (32, 32, 8)
        );
        assert_eq!(cfg.prompt(&SegmentQuery::object("banana")), "banana");
        assert_eq!(
            cfg.prompt(&SegmentQuery::part("hammer", "handle")),
            "handle of hammer"
        );
        let text = std::fs::read_to_string(&path).unwrap();
        for (from, to) in [
            ("\"image_width\": 32", "\"image_width\": 0"),
            ("\"threshold\": 0.5", "\"threshold\": 1.5"),
            ("\"std\": [0.5, 0.5, 0.5]", "\"std\": [0.5, 0.0, 0.5]"),
            (
                "\"object_prompt\": \"{object}\"",
                "\"object_prompt\": \"thing\"",
            ),
        ] {
            assert!(text.contains(from), "{from}");
            let e = OnnxTextConfig::from_json_str(&text.replace(from, to), &path).unwrap_err();
            assert!(
                matches!(
                    e.downcast_backend::<SegError>(),
                    Some(SegError::BadConfig { .. })
                ),
                "{to}: {e}"
            );
        }
        let e = OnnxTextConfig::from_json_str(&text.replace("\"layout\"", "\"lay_out\""), &path)
            .unwrap_err();
        assert!(matches!(e, Error::Json { .. }));
    }
}
