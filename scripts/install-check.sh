#!/usr/bin/env bash
# The installed command, as a user gets it: `cargo install --path crates/skelfuse` into a
# temporary root (reusing the release build of the README's test command: same profile, same
# features), then the binary run from another folder with an environment holding only PATH and
# HOME: --version, layouts, and a tiny synth + train --epochs 1 (libtorch through the rpath,
# nothing from scripts/dev). The one binary `skelfuse` carries the
# venv's torch/lib as its run path.
#   scripts/dev scripts/install-check.sh
set -euo pipefail
cd "$(dirname "$0")/.."
root=$(mktemp -d "${TMPDIR:-/tmp}/skelfuse-install.XXXXXX")
trap 'rm -rf "$root"' EXIT
start=$(date +%s%N)
cargo install --quiet --locked --all-features --path crates/skelfuse --root "$root/prefix" --no-track
echo "install-check: cargo install took $((($(date +%s%N) - start) / 1000000)) ms"
bin="$root/prefix/bin/skelfuse"
test -x "$bin"
# One binary: nothing else is installed beside it.
[ "$(ls "$root/prefix/bin")" = skelfuse ] || { echo "install-check: installed $(ls "$root/prefix/bin" | tr '\n' ' ')" >&2; exit 1; }
# Outputs are read whole before they are matched: under pipefail, `cmd | grep -q` fails with
# SIGPIPE (141) whenever grep exits before cmd has written everything.
has() { grep -q -- "$1" <<<"$2"; }
has 'R[UN]*PATH.*torch/lib' "$(readelf -d "$bin")" || { echo "install-check: skelfuse has no run path to torch/lib" >&2; exit 1; }
mkdir -p "$root/home" "$root/work"
clean() { (cd "$root/work" && env -i PATH=/usr/bin:/bin HOME="$root/home" "$@"); }
has '^skelfuse ' "$(clean "$bin" --version)"
has azure_kinect_32 "$(clean "$bin" layouts)"
clean "$bin" synth --out data --persons 3 --clips-per-class 2 >/dev/null
sed -e 's/size = 64/size = 32/' -e 's/epochs = 24/epochs = 1/' -e 's/device = "auto"/device = "cpu"/' configs/synthetic-small.toml >"$root/work/tiny.toml"
clean "$bin" train --config tiny.toml --data data --out run --quiet >/dev/null
test -f "$root/work/run/results.json" || { ls "$root/work/run"; exit 1; }
echo "install-check: --version, layouts, synth and train ran with PATH and HOME only"
