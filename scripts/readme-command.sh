#!/usr/bin/env bash
# Prints one of the README's two commands as written there: the command lines (not comments)
# of the first ```sh block under "## Two commands", in order:
#   scripts/readme-command.sh first   the main job on the built-in default
#   scripts/readme-command.sh test    the tests
# .ci/run runs `first` as its first build, as a new user types it.
set -euo pipefail
cd "$(dirname "$0")/.."
case "${1:-}" in
first) n=1 ;;
test) n=2 ;;
*) echo "readme-command.sh: first or test, not ${1:-nothing}" >&2; exit 2 ;;
esac
cmd=$(awk -v n="$n" '
  /^## Two commands/ { inside = 1; next }
  inside && /^```sh/ { block = 1; next }
  block && /^```/ { exit }
  block && NF && $1 !~ /^#/ { if (++k == n) { print; exit } }
' README.md)
[ -n "$cmd" ] || { echo "readme-command.sh: README.md has no $1 command under '## Two commands'" >&2; exit 1; }
echo "$cmd"
