#!/usr/bin/env bash
# Builds the Python package (crates/skelfuse-py, PyO3 + maturin) into the test venv and runs
# its pytest suite. Run through scripts/dev (which sets up the venv, libtorch for the
# reference checks and ONNX Runtime):
#   scripts/dev scripts/python-package.sh [pytest args]
set -euo pipefail
cd "$(dirname "$0")/.."
venv="${SKELFUSE_TORCH_VENV:-$HOME/.cache/skelfuse/venv}"
MATURIN_SPEC="${MATURIN_SPEC:-maturin==1.16.0}"
if ! "$venv/bin/python" -c "import pytest, safetensors" 2>/dev/null || ! grep -qF -- "${MATURIN_SPEC#maturin==}" <<<"$("$venv/bin/maturin" --version 2>/dev/null)"; then
  echo "installing $MATURIN_SPEC and pytest into $venv (once)" >&2
  "$venv/bin/pip" install -q --no-cache-dir "$MATURIN_SPEC" pytest safetensors
fi
# The release profile and target folder of the workspace build: the crates the tests built
# are reused.
echo "== building the Python package into $venv (maturin develop --release)"
built=$(date +%s)
( cd crates/skelfuse-py && VIRTUAL_ENV="$venv" "$venv/bin/maturin" develop --release --locked -q )
echo "== built in $(($(date +%s) - built)) s"
echo "== pytest crates/skelfuse-py/tests"
cd crates/skelfuse-py
exec "$venv/bin/python" -m pytest -q tests "$@"
