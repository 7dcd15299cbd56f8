#!/usr/bin/env bash
# Times the README's commands on a fresh clone of this checkout with empty caches (HOME and
# CARGO_HOME emptied; the rustup toolchain kept), as a new user or CI meets them:
#   bench/fresh_clone.sh first   the README's first command as written, split into the venv's
#                                 set-up and the rest (build and demo); prints one JSON line
#                                 (bench/results/first_command.json)
#   bench/fresh_clone.sh ci      CI=true .ci/run (its step times: bench/ci_times.py)
# The clone goes beside this checkout (../skelfuse-fresh, so that ../shared is found), HOME to
# /tmp/skelfuse-fresh-home; both are replaced.
set -euo pipefail
mode=${1:?first or ci}
src=$(cd "$(dirname "$0")/.." && pwd)
clone="$src/../skelfuse-fresh" home=/tmp/skelfuse-fresh-home
rm -rf "$clone" "$home"
mkdir -p "$home"
git clone -q "$src" "$clone"
cd "$clone"
export RUSTUP_HOME="${RUSTUP_HOME:-$HOME/.rustup}" PATH="$HOME/.cargo/bin:$PATH"
export HOME="$home" CARGO_HOME="$home/.cargo"
case "$mode" in
first)
  # The command exactly as README.md writes it (nothing built before it), after the venv's
  # set-up alone; build and demo are one step, as a user meets them.
  first=$(scripts/readme-command.sh first)
  t0=$(date +%s)
  scripts/dev true
  t1=$(date +%s)
  bash -c "$first" >&2
  t2=$(date +%s)
  echo "{\"commit\": \"$(git rev-parse --short HEAD)\", \"command\": \"$first\", \"setup_s\": $((t1 - t0)), \"build_and_demo_s\": $((t2 - t1)), \"total_s\": $((t2 - t0))}"
  ;;
ci) CI=true .ci/run ;;
*) echo "fresh_clone.sh: first or ci, not $mode" >&2; exit 2 ;;
esac
