#!/usr/bin/env bash
# Proves the emitted Slurm scripts work: starts a single-node Slurm (munge, slurmctld, slurmd) on
# this machine, emits a tiny sweep (2 fusions x 2 LRs x 2 seeds, 1 epoch, on a small synthetic
# dataset), submits it, waits for the array and its report job, and checks the results; then
# does the same for `hands --videos --emit-slurm` over two short recordings (frames made from
# the hand-model photos of scripts/hand-models.sh, in SKELFUSE_HAND_MODELS or
# ~/.cache/skelfuse/hand-models).
# Needs root (it installs Debian's slurm-wlm and munge when missing and writes /etc/slurm).
#   scripts/dev scripts/slurm-check.sh [SKELFUSE_BINARY]
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
BIN=$(readlink -f "${1:-target/release/skelfuse}")
[ -x "$BIN" ] || { echo "slurm-check: no skelfuse binary at $BIN (cargo build --release first)" >&2; exit 1; }
if ! command -v slurmctld >/dev/null || ! command -v munged >/dev/null; then
  apt-get update -qq
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq slurm-wlm munge >/dev/null
fi

WORK=$(mktemp -d /tmp/skelfuse-slurm.XXXXXX)
cleanup() {
  scancel --user root >/dev/null 2>&1 || true
  pkill -x slurmd 2>/dev/null || true
  pkill -x slurmctld 2>/dev/null || true
  [ -f "$WORK/munged.pid" ] && kill "$(cat "$WORK/munged.pid")" 2>/dev/null || true
}
trap cleanup EXIT

# munge: a fresh key and a daemon on its own socket.
mkdir -p /etc/munge /var/lib/munge /var/log/munge /run/munge
[ -f /etc/munge/munge.key ] || dd if=/dev/urandom of=/etc/munge/munge.key bs=1024 count=1 status=none
chown -R munge:munge /etc/munge /var/lib/munge /var/log/munge /run/munge
chmod 0400 /etc/munge/munge.key
runuser -u munge -- /usr/sbin/munged --pid-file="$WORK/munged.pid" 2>/dev/null || true
sleep 1
munge -n | unmunge >/dev/null || { echo "slurm-check: munge does not work" >&2; exit 1; }

HOST=$(hostname -s)
CPUS=$(nproc)
MEM=$(( $(awk '/MemTotal/ {print $2}' /proc/meminfo) / 1024 - 1024 ))
mkdir -p /etc/slurm "$WORK/ctld" "$WORK/d"
cat > /etc/slurm/slurm.conf <<CONF
ClusterName=skelfuse-check
SlurmctldHost=$HOST
SlurmUser=root
SlurmdUser=root
AuthType=auth/munge
StateSaveLocation=$WORK/ctld
SlurmdSpoolDir=$WORK/d
SlurmctldPidFile=$WORK/slurmctld.pid
SlurmdPidFile=$WORK/slurmd.pid
SlurmctldLogFile=$WORK/slurmctld.log
SlurmdLogFile=$WORK/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
JobAcctGatherType=jobacct_gather/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core
ReturnToService=2
MpiDefault=none
NodeName=$HOST CPUs=$CPUS RealMemory=$MEM State=UNKNOWN
PartitionName=check Nodes=$HOST Default=YES MaxTime=INFINITE State=UP
CONF
slurmctld -c
slurmd -c
for _ in $(seq 60); do grep -q idle <<<"$(sinfo -h -o %T 2>/dev/null)" && break; sleep 1; done
sinfo

# A tiny sweep over a small synthetic dataset.
"$BIN" synth --out "$WORK/data" --persons 4 --clips-per-class 2 >/dev/null
cat > "$WORK/base.toml" <<CONF
name = "slurm-check"
seed = 0
device = "cpu"
[data]
dir = "$WORK/data"
[encoding]
fusion = "body"
size = 32
range = "byte"
[model]
arch = "resnet18"
[optim]
epochs = 1
batch_size = 8
[optim.schedule]
max_lr = 0.001
CONF
cat > "$WORK/sweep.toml" <<CONF
name = "slurm-check"
base = "base.toml"
models = ["resnet18"]
fusions = ["body", "stacked-s2"]
max_lrs = [0.001, 0.003]
seeds = [0, 1]
CONF
"$BIN" sweep --config "$WORK/sweep.toml" --out "$WORK/sweep" --emit-slurm "$WORK/sweep.sbatch" --sbatch "--cpus-per-task=1"
bash "$WORK/sweep.sbatch"

# Waits up to 10 minutes for every job to leave the queue.
wait_queue() {
  for _ in $(seq 600); do
    [ -z "$(squeue -h -o %i)" ] && return 0
    sleep 1
  done
  echo "slurm-check: $1 still queued after 10 minutes" >&2
  squeue
  exit 1
}
wait_queue "the sweep's jobs"

runs=$(ls "$WORK"/sweep/runs/*/results.json 2>/dev/null | wc -l)
[ "$runs" -eq 8 ] || { echo "slurm-check: $runs of 8 runs finished" >&2; tail -n 20 "$WORK"/sweep/slurm/* >&2 || true; exit 1; }
[ -f "$WORK/sweep/report/table.md" ] && [ -f "$WORK/sweep/report/index.html" ] || { echo "slurm-check: the report job wrote no report" >&2; cat "$WORK"/sweep/slurm/*report* >&2 || true; exit 1; }
grep -q "resnet18 stacked-s2 body3d" "$WORK/sweep/report/table.md"
cat "$WORK/sweep/report/table.md"
echo "slurm-check: 8 runs and the report made through Slurm on $HOST"

# Hand estimation over recordings, one array task per recording.
photos="${SKELFUSE_HAND_MODELS:-$HOME/.cache/skelfuse/hand-models}/photos"
[ -f "$photos/zidane.png" ] || { echo "slurm-check: no $photos/zidane.png (run scripts/hand-models.sh)" >&2; exit 1; }
# The photo's hand (a 300 px crop) on a plain frame, as the CLI test makes them (Pillow comes
# with the venv's torchvision).
python3 - "$photos/zidane.png" "$WORK/videos" <<'PY'
import os, sys
from PIL import Image
hand = Image.open(sys.argv[1]).convert("RGB").crop((900, 300, 1200, 600))
for r in ("rec1", "rec2"):
    os.makedirs(os.path.join(sys.argv[2], r), exist_ok=True)
    for t in range(2):
        f = Image.new("RGB", (480, 400), (90, 90, 90))
        f.paste(hand, (10 * t, 50))
        f.save(os.path.join(sys.argv[2], r, f"frame_{t}.png"))
PY
"$BIN" hands --videos "$WORK/videos" --out "$WORK/hands" --emit-slurm "$WORK/hands.sbatch" --sbatch "--cpus-per-task=1"
bash "$WORK/hands.sbatch"
wait_queue "the hand jobs"
for r in rec1 rec2; do
  n=$(wc -l < "$WORK/hands/$r.jsonl" 2>/dev/null || echo 0)
  [ "$n" -eq 2 ] || { echo "slurm-check: $r.jsonl has $n of 2 frames" >&2; tail -n 20 "$WORK"/hands/slurm/* >&2 || true; exit 1; }
  grep -q '"side"' "$WORK/hands/$r.jsonl" || { echo "slurm-check: no hand found in $r" >&2; exit 1; }
done
echo "slurm-check: hands of 2 recordings estimated through a Slurm job array on $HOST"
