# Sourced by scripts/dev: makes libtorch available for tch 0.26 (PyTorch 2.13.0 from PyPI, in a
# venv cached outside the repository), then exports what building and running need, and
# ONNX Runtime (PyPI onnxruntime, same venv) for the hands `ort` runtime (ORT_DYLIB_PATH).
#   SKELFUSE_TORCH_VENV  the venv (default ~/.cache/skelfuse/venv)
#   SKELFUSE_TORCH_SPEC  what pip installs (default torch==2.13.0)
SKELFUSE_TORCH_VENV="${SKELFUSE_TORCH_VENV:-$HOME/.cache/skelfuse/venv}"
SKELFUSE_TORCH_SPEC="${SKELFUSE_TORCH_SPEC:-torch==2.13.0}"
want="${SKELFUSE_TORCH_SPEC#torch==}"
# torchvision, timm and safetensors serve the parity tests' reference script.
if ! "$SKELFUSE_TORCH_VENV/bin/python" -c "import torch, torchvision, timm, safetensors, numpy, sys; sys.exit(0 if torch.__version__.split('+')[0] == '$want' else 1)" 2>/dev/null; then
  echo "setting up $SKELFUSE_TORCH_SPEC in $SKELFUSE_TORCH_VENV (once; about a minute)" >&2
  python3 -m venv "$SKELFUSE_TORCH_VENV"
  "$SKELFUSE_TORCH_VENV/bin/pip" install -q --no-cache-dir "$SKELFUSE_TORCH_SPEC" torchvision timm safetensors numpy
fi
torch_lib="$("$SKELFUSE_TORCH_VENV/bin/python" -c 'import os, torch; print(os.path.join(os.path.dirname(torch.__file__), "lib"))')"
export PATH="$SKELFUSE_TORCH_VENV/bin:$PATH"
export LIBTORCH_USE_PYTORCH=1
export LD_LIBRARY_PATH="$torch_lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
export SKELFUSE_PYTHON="${SKELFUSE_PYTHON:-$SKELFUSE_TORCH_VENV/bin/python}"
# The Python extension (crates/skelfuse-py, built in workspace builds and by maturin) builds
# against this venv's Python, as an extension module (not linked to libpython).
export PYO3_PYTHON="${PYO3_PYTHON:-$SKELFUSE_TORCH_VENV/bin/python}"
export PYO3_BUILD_EXTENSION_MODULE=1
# ONNX Runtime for `skelfuse hands --runtime ort` and its parity test (cargo feature `ort`,
# loaded at run time): the library inside the PyPI onnxruntime wheel, in the same venv.
SKELFUSE_ORT_SPEC="${SKELFUSE_ORT_SPEC:-onnxruntime==1.24.4}"
if ! "$SKELFUSE_TORCH_VENV/bin/python" -c "import onnxruntime, sys; sys.exit(0 if onnxruntime.__version__ == '${SKELFUSE_ORT_SPEC#onnxruntime==}' else 1)" 2>/dev/null; then
  echo "installing $SKELFUSE_ORT_SPEC into $SKELFUSE_TORCH_VENV (once)" >&2
  "$SKELFUSE_TORCH_VENV/bin/pip" install -q --no-cache-dir "$SKELFUSE_ORT_SPEC"
fi
if [ -z "${ORT_DYLIB_PATH:-}" ]; then
  ORT_DYLIB_PATH="$("$SKELFUSE_TORCH_VENV/bin/python" -c 'import glob, os, onnxruntime; print(sorted(glob.glob(os.path.join(os.path.dirname(onnxruntime.__file__), "capi", "libonnxruntime.so*")))[0])')"
  export ORT_DYLIB_PATH
fi
