#!/usr/bin/env bash
# The PyTorch reference pipeline's own throw-away venv: exactly the paper's stack at the versions
# skelfuse builds against (torch 2.13.0 with torchvision, timm, numpy, safetensors), apart from
# skelfuse's development venv.
#   bench/setup.sh [VENV]      (default ~/.cache/skelfuse/bench-venv; remove it when done)
set -euo pipefail
VENV="${1:-$HOME/.cache/skelfuse/bench-venv}"
if "$VENV/bin/python" -c "import torch, torchvision, timm, numpy, safetensors, sys; sys.exit(0 if torch.__version__.split('+')[0] == '2.13.0' else 1)" 2>/dev/null; then
  echo "$VENV is ready"
  exit 0
fi
python3 -m venv "$VENV"
"$VENV/bin/pip" install -q torch==2.13.0 torchvision timm numpy safetensors
"$VENV/bin/python" -c "import torch, timm, numpy; print('reference venv', '$VENV', 'torch', torch.__version__, 'timm', timm.__version__, 'numpy', numpy.__version__)"
