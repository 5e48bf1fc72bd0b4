#!/usr/bin/env bash
# Fetches the ONNX Runtime shared library that langgrasp's ONNX backends load
# at run time (the `ort` crate is built with `load-dynamic`: nothing is linked
# at build time, the library is opened when a model is first loaded).
#
# The library comes from PyPI's CPU wheel of onnxruntime (a registry package:
# no other download is needed). Idempotent: when the library is already in
# place nothing is fetched. Prints the library's absolute path on stdout, so
#
#   export LANGGRASP_ORT_DYLIB="$(scripts/fetch-onnxruntime.sh)"
#
# enables the tests that run the real runtime.
#
# Environment: PYTHON (default python3, needs pip), ORT_VERSION (default
# 1.31.1, the version ort 2.0.0-rc.15 is built against).
set -euo pipefail

ORT_VERSION="${ORT_VERSION:-1.31.1}"
PYTHON="${PYTHON:-python3}"
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
RUNTIME="$ROOT/.runtime"
LIB="$RUNTIME/onnxruntime/capi/libonnxruntime.so.$ORT_VERSION"

if [[ -f "$LIB" ]]; then
    echo "$LIB"
    exit 0
fi

case "$(uname -s)" in
    Linux) ;;
    *) echo "fetch-onnxruntime.sh: only Linux wheels are handled (found $(uname -s))" >&2; exit 1 ;;
esac

if ! command -v "$PYTHON" >/dev/null 2>&1; then
    echo "fetch-onnxruntime.sh: $PYTHON not found (set PYTHON to a Python 3 with pip)" >&2
    exit 1
fi
if "$PYTHON" -m pip --version >/dev/null 2>&1; then
    PIP=("$PYTHON" -m pip)
elif command -v pip3 >/dev/null 2>&1; then
    PIP=(pip3)
else
    echo "fetch-onnxruntime.sh: no pip for $PYTHON (apt-get install python3-pip)" >&2
    exit 1
fi

mkdir -p "$RUNTIME/wheels"
# --no-deps: only the runtime itself (numpy, protobuf ... are not needed to
# load the C library). pip picks the wheel for this machine's CPU and glibc.
"${PIP[@]}" download --quiet --disable-pip-version-check --no-deps \
    "onnxruntime==$ORT_VERSION" -d "$RUNTIME/wheels" >&2

WHEEL="$(ls -1 "$RUNTIME/wheels"/onnxruntime-"$ORT_VERSION"-*.whl 2>/dev/null | head -n 1 || true)"
if [[ -z "$WHEEL" ]]; then
    echo "fetch-onnxruntime.sh: pip left no onnxruntime-$ORT_VERSION wheel in $RUNTIME/wheels" >&2
    exit 1
fi

# A wheel is a zip file. Unpack only the runtime package (not the metadata),
# through a temporary folder so an interrupted run leaves no half library.
TMP="$(mktemp -d "$RUNTIME/unpack.XXXXXX")"
trap 'rm -rf "$TMP"' EXIT
"$PYTHON" - "$WHEEL" "$TMP" <<'PY'
import sys, zipfile
wheel, dest = sys.argv[1], sys.argv[2]
with zipfile.ZipFile(wheel) as z:
    members = [m for m in z.namelist() if m.startswith("onnxruntime/capi/")]
    z.extractall(dest, members)
PY
if [[ ! -f "$TMP/onnxruntime/capi/libonnxruntime.so.$ORT_VERSION" ]]; then
    echo "fetch-onnxruntime.sh: the wheel holds no onnxruntime/capi/libonnxruntime.so.$ORT_VERSION" >&2
    exit 1
fi
rm -rf "$RUNTIME/onnxruntime"
mkdir -p "$RUNTIME/onnxruntime"
mv "$TMP/onnxruntime/capi" "$RUNTIME/onnxruntime/capi"
echo "$LIB"
