# Sourced by scripts/dev: makes libtorch available for tch 0.26 (PyPI torch in a venv cached
# outside the repository), then exports what building and running need, and ONNX Runtime (PyPI
# onnxruntime, same venv) for the `ort` runtime (ORT_DYLIB_PATH).
#   SKELFUSE_TORCH_VENV  the venv (default ~/.cache/skelfuse/venv)
#   SKELFUSE_TORCH_SPEC  what pip installs (default torch==2.13.0)
#   SKELFUSE_ORT_SPEC    the ONNX Runtime wheel (default onnxruntime==1.24.4)
#   SKELFUSE_ONNX_SPEC   the onnx package `skelfuse export --format onnx` writes with (default onnx==1.24.0)
#   SKELFUSE_MMACTION_SPEC  MMAction2, the graph models' parity reference (default
#                        mmaction2==1.2.0 mmengine==0.10.7 mmcv-lite==2.1.0, installed with
#                        --no-deps, then the small packages their imports need, pinned)
# The Python checks (versions, library paths) run once: their answers are cached in
# $SKELFUSE_TORCH_VENV/skelfuse-env.sh, keyed by the specs and by the modification times of the
# venv's site-packages and of the torch and onnxruntime packages in it, so that any pip install
# or removal there (or a new venv) makes them run again.
SKELFUSE_TORCH_VENV="${SKELFUSE_TORCH_VENV:-$HOME/.cache/skelfuse/venv}"
SKELFUSE_TORCH_SPEC="${SKELFUSE_TORCH_SPEC:-torch==2.13.0}"
SKELFUSE_ORT_SPEC="${SKELFUSE_ORT_SPEC:-onnxruntime==1.24.4}"
SKELFUSE_ONNX_SPEC="${SKELFUSE_ONNX_SPEC:-onnx==1.24.0}"
SKELFUSE_MMACTION_SPEC="${SKELFUSE_MMACTION_SPEC:-mmaction2==1.2.0 mmengine==0.10.7 mmcv-lite==2.1.0}"
_skelfuse_cache="$SKELFUSE_TORCH_VENV/skelfuse-env.sh"
# What the cached answers depend on (empty where the venv is not there).
_skelfuse_key() {
  local site
  for site in "$SKELFUSE_TORCH_VENV"/lib/python3*/site-packages; do
    [ -d "$site" ] || return 0
    echo "$SKELFUSE_TORCH_SPEC $SKELFUSE_ORT_SPEC $SKELFUSE_ONNX_SPEC $SKELFUSE_MMACTION_SPEC $(stat -c %Y "$site" "$site/torch" "$site/onnxruntime" 2>/dev/null | tr '\n' ' ')"
  done
}
_skelfuse_want_key="$(_skelfuse_key)"
_skelfuse_have_key=""
if [ -n "$_skelfuse_want_key" ] && [ -f "$_skelfuse_cache" ]; then
  # shellcheck disable=SC1090
  source "$_skelfuse_cache"
  _skelfuse_have_key="${SKELFUSE_ENV_KEY:-}"
fi
if [ -z "$_skelfuse_want_key" ] || [ "$_skelfuse_have_key" != "$_skelfuse_want_key" ]; then
  want="${SKELFUSE_TORCH_SPEC#torch==}"
  # torchvision, timm and safetensors serve the parity tests' reference script.
  if ! "$SKELFUSE_TORCH_VENV/bin/python" -c "import torch, torchvision, timm, safetensors, numpy, sys; sys.exit(0 if torch.__version__.split('+')[0] == '$want' else 1)" 2>/dev/null; then
    echo "setting up $SKELFUSE_TORCH_SPEC in $SKELFUSE_TORCH_VENV (once; about a minute)" >&2
    python3 -m venv "$SKELFUSE_TORCH_VENV"
    "$SKELFUSE_TORCH_VENV/bin/pip" install -q --no-cache-dir "$SKELFUSE_TORCH_SPEC" torchvision timm safetensors numpy
  fi
  if ! "$SKELFUSE_TORCH_VENV/bin/python" -c "import onnxruntime, sys; sys.exit(0 if onnxruntime.__version__ == '${SKELFUSE_ORT_SPEC#onnxruntime==}' else 1)" 2>/dev/null; then
    echo "installing $SKELFUSE_ORT_SPEC into $SKELFUSE_TORCH_VENV (once)" >&2
    "$SKELFUSE_TORCH_VENV/bin/pip" install -q --no-cache-dir "$SKELFUSE_ORT_SPEC"
  fi
  if ! "$SKELFUSE_TORCH_VENV/bin/python" -c "import onnx, sys; sys.exit(0 if onnx.__version__ == '${SKELFUSE_ONNX_SPEC#onnx==}' else 1)" 2>/dev/null; then
    echo "installing $SKELFUSE_ONNX_SPEC into $SKELFUSE_TORCH_VENV (once; for skelfuse export --format onnx)" >&2
    "$SKELFUSE_TORCH_VENV/bin/pip" install -q --no-cache-dir "$SKELFUSE_ONNX_SPEC"
  fi
  # shellcheck disable=SC2086
  if ! "$SKELFUSE_TORCH_VENV/bin/python" - $SKELFUSE_MMACTION_SPEC <<'PY' 2>/dev/null; then
import importlib.metadata as m, sys
sys.exit(0 if all(m.version(n) == v for n, v in (s.split("==") for s in sys.argv[1:])) else 1)
PY
    echo "installing $SKELFUSE_MMACTION_SPEC into $SKELFUSE_TORCH_VENV (once; the graph models' parity reference)" >&2
    # shellcheck disable=SC2086
    "$SKELFUSE_TORCH_VENV/bin/pip" install -q --no-cache-dir --no-deps $SKELFUSE_MMACTION_SPEC
    "$SKELFUSE_TORCH_VENV/bin/pip" install -q --no-cache-dir addict==2.4.0 yapf==0.43.0 termcolor==3.4.0 rich==15.0.0 pyyaml==6.0.5 einops==0.8.2 importlib_metadata==10.2.0
  fi
  SKELFUSE_TORCH_LIB="$("$SKELFUSE_TORCH_VENV/bin/python" -c 'import os, torch; print(os.path.join(os.path.dirname(torch.__file__), "lib"))')"
  SKELFUSE_ORT_LIB="$("$SKELFUSE_TORCH_VENV/bin/python" -c 'import glob, os, onnxruntime; print(sorted(glob.glob(os.path.join(os.path.dirname(onnxruntime.__file__), "capi", "libonnxruntime.so*")))[0])')"
  SKELFUSE_ENV_KEY="$(_skelfuse_key)"
  printf 'SKELFUSE_TORCH_LIB=%q\nSKELFUSE_ORT_LIB=%q\nSKELFUSE_ENV_KEY=%q\n' "$SKELFUSE_TORCH_LIB" "$SKELFUSE_ORT_LIB" "$SKELFUSE_ENV_KEY" >"$_skelfuse_cache.tmp.$$"
  mv -f "$_skelfuse_cache.tmp.$$" "$_skelfuse_cache"
fi
unset -f _skelfuse_key
unset _skelfuse_cache _skelfuse_want_key _skelfuse_have_key
export PATH="$SKELFUSE_TORCH_VENV/bin:$PATH"
export LIBTORCH_USE_PYTORCH=1
export LD_LIBRARY_PATH="$SKELFUSE_TORCH_LIB${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
export SKELFUSE_PYTHON="${SKELFUSE_PYTHON:-$SKELFUSE_TORCH_VENV/bin/python}"
# The Python extension (crates/skelfuse-py, built in workspace builds and by maturin) builds
# against this venv's Python, as an extension module (not linked to libpython).
export PYO3_PYTHON="${PYO3_PYTHON:-$SKELFUSE_TORCH_VENV/bin/python}"
export PYO3_BUILD_EXTENSION_MODULE=1
# ONNX Runtime for the `ort` runtime and its parity tests (cargo feature `ort`, loaded at run
# time): the library inside the PyPI onnxruntime wheel, in the same venv. A build records it
# as the installed binary's default (crates/skelfuse/build.rs); ORT_DYLIB_PATH overrides it.
export SKELFUSE_ORT_LIB
if [ -z "${ORT_DYLIB_PATH:-}" ]; then
  export ORT_DYLIB_PATH="$SKELFUSE_ORT_LIB"
fi
