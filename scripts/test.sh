#!/usr/bin/env bash
# Runs every test of the workspace, the way CI does.
#
# 1. Fetches the ONNX Runtime shared library from its PyPI wheel (the ONNX
#    segmenter and grasp-network tests run against the real runtime).
# 2. Builds and runs `cargo test` over the whole workspace with all features.
# 3. Runs each fuzz target for a few seconds (skipped when cargo-fuzz cannot
#    be installed).
set -euo pipefail
cd "$(dirname "$0")/.."

if lib=$(bash scripts/fetch-onnxruntime.sh); then
    export LANGGRASP_ORT_DYLIB="$lib"
    echo "ONNX Runtime: $LANGGRASP_ORT_DYLIB"
elif [ -n "${CI:-}" ]; then
    echo "error: could not fetch the ONNX Runtime wheel from PyPI" >&2
    exit 1
else
    echo "warning: no ONNX Runtime; the ONNX tests will be skipped" >&2
fi

cargo test --workspace --all-features

if [ -f scripts/fuzz-smoke.sh ]; then
    bash scripts/fuzz-smoke.sh
fi
