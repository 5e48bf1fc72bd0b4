#!/usr/bin/env python3
"""Generates the tiny ONNX models used by langgrasp-grasp's OnnxGraspDetector tests.

Needs the PyPI `onnx` package (`pip install onnx`). Run from this directory:

    python3 make_tiny_grasp_model.py

Writes:
- tiny_grasp.onnx: input `points` float32 [1, 256, 3] (camera frame, metres),
  output `grasps` float32 [1, 256, 17] in the GraspNet layout
  [score, width, height, depth, R (3x3 row-major), t (3), object_id]:
  one grasp per input point, centred on it (t = point), approaching along
  camera +z, closing along camera +x (R's columns are approach, closing,
  height, so R = [[0,1,0],[0,0,1],[1,0,0]]), width 0.05, height 0.02,
  depth 0.02, object id 0, score = 1 - z (nearer points score higher).
- tiny_grasp_bad_output.onnx: the same with a 16-column output (the wrong
  interface, for the typed shape error).
"""
import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

N = 256


def build(cols: int) -> onnx.ModelProto:
    # constant middle block: width, height, depth, R row-major
    mid = np.array([[[0.05, 0.02, 0.02, 0, 1, 0, 0, 0, 1, 1, 0, 0]]], dtype=np.float32)
    ident = np.zeros((1, 1, cols - 16), dtype=np.float32)  # object id column(s)
    inits = [
        numpy_helper.from_array(mid, "mid"),
        numpy_helper.from_array(ident, "ident"),
        numpy_helper.from_array(np.array([1.0], dtype=np.float32), "one"),
        numpy_helper.from_array(np.array([2], dtype=np.int64), "z0"),
        numpy_helper.from_array(np.array([3], dtype=np.int64), "z1"),
        numpy_helper.from_array(np.array([2], dtype=np.int64), "axis2"),
        numpy_helper.from_array(np.array([1, N, 1], dtype=np.int64), "rows"),
    ]
    nodes = [
        helper.make_node("Slice", ["points", "z0", "z1", "axis2"], ["z"]),
        helper.make_node("Sub", ["one", "z"], ["score"]),
        helper.make_node("Expand", ["mid", "rows"], ["mid_n"]),
        helper.make_node("Expand", ["ident", "rows"], ["id_n"]),
        helper.make_node("Concat", ["score", "mid_n", "points", "id_n"], ["grasps"], axis=2),
    ]
    graph = helper.make_graph(
        nodes,
        "tiny_grasp",
        [helper.make_tensor_value_info("points", TensorProto.FLOAT, [1, N, 3])],
        [helper.make_tensor_value_info("grasps", TensorProto.FLOAT, [1, N, cols])],
        inits,
    )
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 13)])
    model.ir_version = 8
    onnx.checker.check_model(model)
    return model


if __name__ == "__main__":
    onnx.save(build(17), "tiny_grasp.onnx")
    onnx.save(build(16), "tiny_grasp_bad_output.onnx")
