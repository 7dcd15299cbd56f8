#!/usr/bin/env bash
# The deploy build: the `skelfuse` binary without libtorch (`--no-default-features --features
# deploy`: exported runs on ONNX Runtime, the pose, holistic and hand models, the live page),
# copied into DIR (default target/deploy/skelfuse), and checked
# to link no libtorch. It shares the target folder and every dependency build with the default
# build; target/release/skelfuse is the deploy build until the next default build or test run.
#
# Usage: scripts/dev scripts/deploy-build.sh [DIR]   (scripts/dev names the venv's ONNX Runtime as
# the program's default; on the target machine set ORT_DYLIB_PATH instead)
set -euo pipefail
cd "$(dirname "$0")/.."
out=${1:-target/deploy}
# Its code apart from the default build's (`cfg(not(feature = "torch"))`) is linted nowhere else:
# a warning fails it.
log=$(mktemp)
trap 'rm -f "$log"' EXIT
rc=0
cargo build --release --locked -p skelfuse --no-default-features --features deploy 2>&1 | tee "$log" || rc=$?
[ "$rc" = 0 ] || exit "$rc"
if grep -q '^warning' "$log"; then
  echo "deploy-build: the build has warnings (above)" >&2
  exit 1
fi
mkdir -p "$out"
# Copied without their symbol tables (a fifth of the program's size; backtraces keep function
# names only where the build has them).
cp target/release/skelfuse "$out/.skelfuse.tmp"
if command -v strip >/dev/null; then strip "$out/.skelfuse.tmp"; fi
mv "$out/.skelfuse.tmp" "$out/skelfuse"
if grep -E 'libtorch|libc10' <<<"$(ldd "$out/skelfuse")"; then
  echo "deploy-build: $out/skelfuse links libtorch" >&2
  exit 1
fi
echo "deploy build in $out: $(du -h "$out/skelfuse" | cut -f1), no libtorch"
