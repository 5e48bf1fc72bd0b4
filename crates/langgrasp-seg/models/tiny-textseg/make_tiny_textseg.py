#!/usr/bin/env python3
"""Writes tiny-textseg: a ~1 kB ONNX model with CLIPSeg's interface, and its
WordPiece tokenizer.json, for testing langgrasp-seg's OnnxTextSegmenter with
the real ONNX Runtime.

Interface (the same as an exported CLIPSeg, smaller):
  input_ids       int64   [1, 8]
  attention_mask  int64   [1, 8]
  pixel_values    float32 [1, 3, 32, 32]   (RGB, NCHW, (x/255 - 0.5) / 0.5)
  logits          float32 [1, 16, 16]

What it computes: a colour matcher. Each token has an embedding
(r, g, b, w) in normalised pixel space; w = 1 for words that name a colour
(colour words, and objects with a typical colour: banana = yellow, apple =
red, ...), 0 for the rest (special tokens, "of", "a", parts). The prompt's
colour is the mean over the colour-carrying tokens,
    c = sum_t m_t E[id_t, :3] / max(sum_t m_t E[id_t, 3], 1e-3),
and each output pixel is
    logit = clip(GAIN * (TAU - avgpool2x2(|x - c|^2)), -GAIN * TAU, GAIN * TAU),
so pixels of the prompt's colour come out positive and the rest negative,
symmetric about 0 (so a threshold at probability 0.5 falls on the edges),
at half the input resolution (exercising the upsampling). A prompt without
any colour-carrying word gets PENALTY * (min(sum_t m_t E[id_t, 3], 1) - 1)
added, so it finds nothing.

Run:  python3 make_tiny_textseg.py   (needs `pip install onnx numpy`)
"""
import json
import os

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

HERE = os.path.dirname(os.path.abspath(__file__))
L, H, W = 8, 32, 32
GAIN, TAU, PENALTY = 8.0, 0.5, 100.0

# Normalised colours: 255 -> 1, 0 -> -1, 128 -> ~0.
YELLOW, RED, ORANGE = (1, 1, -1), (1, -1, -1), (1, 0, -1)
BLUE, GREEN = (-1, -1, 1), (-1, 1, -1)
VOCAB = [
    ("[PAD]", None), ("[UNK]", None), ("[CLS]", None), ("[SEP]", None),
    ("a", None), ("of", None), ("the", None), ("photo", None),
    ("banana", YELLOW), ("apple", RED), ("orange", ORANGE), ("hammer", None),
    ("handle", None), ("head", None), ("yellow", YELLOW), ("red", RED),
    ("blue", BLUE), ("green", GREEN), ("cup", BLUE), ("drill", ORANGE),
    ("##s", None), ("sponge", YELLOW), ("body", None), ("cap", None),
]


def embedding():
    e = np.zeros((len(VOCAB), 4), dtype=np.float32)
    for i, (_, colour) in enumerate(VOCAB):
        if colour is not None:
            e[i, :3] = colour
            e[i, 3] = 1.0
    return e


def model():
    const = lambda name, arr: numpy_helper.from_array(np.asarray(arr), name)
    inits = [
        const("emb", embedding()),
        const("axis1", np.array([1], dtype=np.int64)),
        const("s0", np.array([0], dtype=np.int64)),
        const("s3", np.array([3], dtype=np.int64)),
        const("s4", np.array([4], dtype=np.int64)),
        const("eps", np.array(1e-3, dtype=np.float32)),
        const("tau", np.array(TAU, dtype=np.float32)),
        const("gain", np.array(GAIN, dtype=np.float32)),
        const("one", np.array(1.0, dtype=np.float32)),
        const("clip_lo", np.array(-GAIN * TAU, dtype=np.float32)),
        const("clip_hi", np.array(GAIN * TAU, dtype=np.float32)),
        const("penalty", np.array(PENALTY, dtype=np.float32)),
        const("scalar_shape", np.array([1, 1, 1, 1], dtype=np.int64)),
        const("colour_shape", np.array([1, 3, 1, 1], dtype=np.int64)),
        const("out_shape", np.array([1, H // 2, W // 2], dtype=np.int64)),
    ]
    n = helper.make_node
    nodes = [
        n("Gather", ["emb", "input_ids"], ["tok"], axis=0),                 # [1, L, 4]
        n("Cast", ["attention_mask"], ["m"], to=TensorProto.FLOAT),         # [1, L]
        n("Unsqueeze", ["m", "s_last"], ["m3"]),                           # [1, L, 1]
        n("Mul", ["tok", "m3"], ["tok_m"]),
        n("ReduceSum", ["tok_m", "axis1"], ["pooled"], keepdims=0),        # [1, 4]
        n("Slice", ["pooled", "s0", "s3", "axis1"], ["rgb_sum"]),          # [1, 3]
        n("Slice", ["pooled", "s3", "s4", "axis1"], ["w_sum"]),            # [1, 1]
        n("Max", ["w_sum", "eps"], ["w_safe"]),
        n("Div", ["rgb_sum", "w_safe"], ["colour"]),
        n("Reshape", ["colour", "colour_shape"], ["c4"]),                   # [1, 3, 1, 1]
        n("Sub", ["pixel_values", "c4"], ["diff"]),
        n("Mul", ["diff", "diff"], ["sq"]),
        n("ReduceSum", ["sq", "axis1"], ["dist"], keepdims=1),             # [1, 1, H, W]
        n("AveragePool", ["dist"], ["pooled_dist"], kernel_shape=[2, 2], strides=[2, 2]),
        n("Sub", ["tau", "pooled_dist"], ["margin"]),
        n("Mul", ["margin", "gain"], ["scaled"]),
        n("Clip", ["scaled", "clip_lo", "clip_hi"], ["clipped"]),
        n("Min", ["w_sum", "one"], ["w_cap"]),                             # [1, 1]
        n("Sub", ["w_cap", "one"], ["w_gap"]),
        n("Mul", ["w_gap", "penalty"], ["w_pen"]),
        n("Reshape", ["w_pen", "scalar_shape"], ["w_pen4"]),               # [1, 1, 1, 1]
        n("Add", ["clipped", "w_pen4"], ["gated"]),
        n("Reshape", ["gated", "out_shape"], ["logits"]),                  # [1, H/2, W/2]
    ]
    inits.append(const("s_last", np.array([2], dtype=np.int64)))
    graph = helper.make_graph(
        nodes,
        "tiny_textseg",
        [
            helper.make_tensor_value_info("input_ids", TensorProto.INT64, [1, L]),
            helper.make_tensor_value_info("attention_mask", TensorProto.INT64, [1, L]),
            helper.make_tensor_value_info("pixel_values", TensorProto.FLOAT, [1, 3, H, W]),
        ],
        [helper.make_tensor_value_info("logits", TensorProto.FLOAT, [1, H // 2, W // 2])],
        initializer=inits,
    )
    m = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 17)], producer_name="langgrasp")
    m.ir_version = 8
    onnx.checker.check_model(m, full_check=True)
    return m


def tokenizer():
    special = lambda i, t: {"id": i, "content": t, "single_word": False, "lstrip": False,
                            "rstrip": False, "normalized": False, "special": True}
    return {
        "version": "1.0",
        "truncation": None,
        "padding": None,
        "added_tokens": [special(i, t) for i, (t, _) in enumerate(VOCAB[:4])],
        "normalizer": {"type": "BertNormalizer", "clean_text": True, "handle_chinese_chars": True,
                       "strip_accents": None, "lowercase": True},
        "pre_tokenizer": {"type": "BertPreTokenizer"},
        "post_processor": {
            "type": "TemplateProcessing",
            "single": [{"SpecialToken": {"id": "[CLS]", "type_id": 0}},
                       {"Sequence": {"id": "A", "type_id": 0}},
                       {"SpecialToken": {"id": "[SEP]", "type_id": 0}}],
            "pair": [{"SpecialToken": {"id": "[CLS]", "type_id": 0}},
                     {"Sequence": {"id": "A", "type_id": 0}},
                     {"SpecialToken": {"id": "[SEP]", "type_id": 0}},
                     {"Sequence": {"id": "B", "type_id": 1}},
                     {"SpecialToken": {"id": "[SEP]", "type_id": 1}}],
            "special_tokens": {
                "[CLS]": {"id": "[CLS]", "ids": [2], "tokens": ["[CLS]"]},
                "[SEP]": {"id": "[SEP]", "ids": [3], "tokens": ["[SEP]"]},
            },
        },
        "decoder": {"type": "WordPiece", "prefix": "##", "cleanup": True},
        "model": {"type": "WordPiece", "unk_token": "[UNK]", "continuing_subword_prefix": "##",
                  "max_input_chars_per_word": 100,
                  "vocab": {t: i for i, (t, _) in enumerate(VOCAB)}},
    }


if __name__ == "__main__":
    onnx.save(model(), os.path.join(HERE, "model.onnx"))
    with open(os.path.join(HERE, "tokenizer.json"), "w") as f:
        json.dump(tokenizer(), f, indent=1)
        f.write("\n")
    print("wrote model.onnx and tokenizer.json in", HERE)
