"""Start-up of the installed-style `skelfuse` (one binary): the time from
launch to the first frame read, for `pose`, `recognize` and `stream`, and launch to exit for
`--version`, median of several runs each; and `scripts/dev true` once its Python checks are
cached (launch to exit).

    scripts/hand-models.sh
    scripts/dev cargo build --release -p skelfuse --all-features
    env -i PATH=/usr/bin:/bin HOME=$HOME python3 bench/startup.py [--runs 5] [--json OUT]

(run with nothing set, as an installed command runs: libtorch through the binary's run path,
ONNX Runtime from the build's default.) Timed with strace (-f -ttt, execve and openat only,
through seccomp-bpf so that other system calls run untraced): launch is the binary's execve;
the first frame read is the first openat of a file in the frame folder (pose, recognize), or
the execve of the ffmpeg that decodes the video (stream --video). The frames: 8 PNGs of a 640 x
480 window over the ultralytics bus photo (scripts/hand-models.sh fetches it). recognize and
stream use a run trained here (ResNet-18 stacked-s4 at 64 x 64, one epoch on BISINDO7 from
../shared/data: body and hands 2D, so estimation is holistic), or --run RUN.
"""
import argparse
import json
import os
import re
import statistics
import subprocess
import tempfile
import time

from bisindo7_run import train_run
from common import cpu_model

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def make_frames(models, d, n):
    from PIL import Image
    bus = Image.open(os.path.join(models, "photos", "bus.png")).convert("RGB")
    frames = os.path.join(d, "frames")
    os.makedirs(frames)
    for t in range(n):
        bus.crop((2 * t, 300, 2 * t + 640, 780)).save(os.path.join(frames, f"frame_{t:04}.png"))
    video = os.path.join(d, "frames.mkv")
    subprocess.run(["ffmpeg", "-loglevel", "error", "-y", "-framerate", "30", "-i", os.path.join(frames, "frame_%04d.png"), "-c:v", "ffv1", video], check=True)
    return frames, video


LINE = re.compile(r"^(\d+)\s+(\d+\.\d+)\s+(execve|openat)\((.*)$")


def traced(cmd, first, log):
    """Seconds from the first execve to the first event `first(kind, args)` accepts, and wall seconds."""
    t0 = time.perf_counter()
    subprocess.run(["strace", "-f", "-ttt", "--seccomp-bpf", "-e", "trace=execve,openat", "-o", log] + cmd, check=True, capture_output=True)
    wall = time.perf_counter() - t0
    start = hit = None
    for line in open(log):
        m = LINE.match(line)
        if not m:
            continue
        t, kind, args = float(m.group(2)), m.group(3), m.group(4)
        if start is None and kind == "execve":
            start = t
        if hit is None and first(kind, args) and "ENOENT" not in args:
            hit = t
    return (hit - start) if hit is not None else None, wall


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--bin", default=os.path.join(ROOT, "target", "release", "skelfuse"))
    p.add_argument("--models", default=os.environ.get("SKELFUSE_HAND_MODELS", os.path.expanduser("~/.cache/skelfuse/hand-models")))
    p.add_argument("--run", help="a trained run (default: ResNet-18 stacked-s4 on BISINDO7, one epoch, made here)")
    p.add_argument("--runs", type=int, default=5)
    p.add_argument("--json")
    a = p.parse_args()
    out = {"cores": os.cpu_count(), "cpu": cpu_model(), "runs": a.runs, "env": sorted(os.environ), "commands": {}}
    with tempfile.TemporaryDirectory() as d:
        frames, video = make_frames(a.models, d, 8)
        run = a.run or train_run(a.bin, d)
        in_frames = lambda kind, args: kind == "openat" and frames + "/frame_" in args
        ffmpeg = lambda kind, args: kind == "execve" and re.match(r'"[^"]*/ffmpeg"', args) is not None
        cases = {
            "pose": ([a.bin, "pose", "--frames", frames, "--out", os.path.join(d, "pose.jsonl")], in_frames),
            "recognize": ([a.bin, "recognize", "--run", run, "--frames", frames, "--window", "4", "--stride", "4", "--quiet", "--out", os.path.join(d, "rec.jsonl")], in_frames),
            "stream": ([a.bin, "stream", "--run", run, "--video", video, "--window", "4", "--stride", "4"], ffmpeg),
        }
        walls = []
        for _ in range(a.runs):
            t0 = time.perf_counter()
            subprocess.run([a.bin, "--version"], check=True, capture_output=True)
            walls.append(time.perf_counter() - t0)
        out["commands"]["--version"] = {"wall_s": walls, "median_wall_s": statistics.median(walls)}
        dev = os.path.join(ROOT, "scripts", "dev")
        subprocess.run([dev, "true"], check=True)  # the cache made, where it is not yet
        walls = []
        for _ in range(a.runs * 4):
            t0 = time.perf_counter()
            subprocess.run([dev, "true"], check=True)
            walls.append(time.perf_counter() - t0)
        out["scripts/dev true"] = {"wall_s": walls, "median_wall_s": statistics.median(walls), "max_wall_s": max(walls)}
        for name, (cmd, first) in cases.items():
            firsts, walls = [], []
            for k in range(a.runs):
                f, w = traced(cmd, first, os.path.join(d, f"{name}{k}.strace"))
                if f is None:
                    raise SystemExit(f"{name}: no first frame read in the trace of {' '.join(cmd)}")
                firsts.append(f)
                walls.append(w)
            out["commands"][name] = {"command": " ".join(os.path.basename(c) if c.startswith(d) else c for c in cmd), "first_frame_s": firsts, "median_first_frame_s": statistics.median(firsts), "wall_s": walls, "median_wall_s": statistics.median(walls)}
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)
    print(f"| command (median of {a.runs}) | launch to first frame read (s) | launch to exit (s) |")
    print("|---|---|---|")
    for name, v in out["commands"].items():
        print(f"| {name} | {v.get('median_first_frame_s', float('nan')):.3f} | {v['median_wall_s']:.3f} |")
    v = out["scripts/dev true"]
    print(f"\nscripts/dev true: median {v['median_wall_s'] * 1000:.0f} ms, at most {v['max_wall_s'] * 1000:.0f} ms over {len(v['wall_s'])} runs")


if __name__ == "__main__":
    main()
