"""End-to-end frames/s of `skelfuse recognize` (decode, holistic estimation in video mode,
windows, a ResNet-18 stacked-s4 model, labels) against MediaPipe Holistic's Python alone
(decode with OpenCV, estimation only: no model, no labels) on the same 640 x 480 video, in
alternating rounds; and the live latency per stage of `skelfuse stream --video --realtime`
(the video played at its own frame rate, as a camera delivers it).

    scripts/hand-models.sh
    python3 -m venv /tmp/mp && /tmp/mp/bin/pip install mediapipe==0.10.21
    scripts/dev cargo build --release -p skelfuse --all-features
    scripts/dev /tmp/mp/bin/python bench/recognize_speed.py [--rounds 3] [--json OUT]

The video: 150 frames (5 s at 30 frames/s) of a 640 x 480 window panning over the
ultralytics bus photo (scripts/hand-models.sh fetches it), H.264 (yuv420p) through ffmpeg.
The run: ResNet-18, stacked-s4, 64 x 64 (configs/synthetic-small.toml), one epoch on BISINDO7
from ../shared/data (body and hands 2D, MediaPipe keypoints), so `recognize` runs holistic; or
--run RUN.

Ways, each timed in every round, the order rotating:
- skelfuse recognize: its own frames/s (from the first frame's decoding to the last label;
  loading the models excluded), window 48, stride 8;
- MediaPipe Holistic: Holistic(static_image_mode=False, model_complexity=1).process on every
  frame read by cv2.VideoCapture (converted to RGB), warmed up on the first frame and reset
  (model loading excluded). MediaPipe's Holistic also runs its face model (its Python solution
  cannot leave it out); skelfuse estimates no face.
Then `stream --video --realtime --http` once (the live view on, nobody watching): frames estimated and dropped at the video's rate, and
the median per-stage times and latency (frame decoded to label) of its predictions.
"""
import argparse
import json
import os
import re
import statistics
import subprocess
import tempfile
import time

import cv2
import mediapipe as mp

from bisindo7_run import train_run
from common import cpu_model

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def make_video(models, path, frames):
    bus = cv2.imread(os.path.join(models, "photos", "bus.png"))
    with tempfile.TemporaryDirectory() as d:
        for t in range(frames):
            # Right then back, 2 px a frame, rows 300-779 of the 810 x 1080 photo.
            x = min(t, frames - t) * 2
            cv2.imwrite(os.path.join(d, f"f{t:04}.png"), bus[300:780, x:x + 640])
        subprocess.run(["ffmpeg", "-loglevel", "error", "-y", "-framerate", "30", "-i", os.path.join(d, "f%04d.png"), "-c:v", "libx264", "-pix_fmt", "yuv420p", path], check=True)


def mediapipe_fps(video):
    opts = dict(model_complexity=1, enable_segmentation=False, min_detection_confidence=0.5, min_tracking_confidence=0.5)
    h = mp.solutions.holistic.Holistic(static_image_mode=False, **opts)
    cap = cv2.VideoCapture(video)
    ok, first = cap.read()
    h.process(cv2.cvtColor(first, cv2.COLOR_BGR2RGB))
    h.reset()
    cap.release()
    cap = cv2.VideoCapture(video)
    n, t0 = 0, time.perf_counter()
    while True:
        ok, f = cap.read()
        if not ok:
            break
        h.process(cv2.cvtColor(f, cv2.COLOR_BGR2RGB))
        n += 1
    wall = time.perf_counter() - t0
    h.close()
    return n / wall, n


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--bin", default=os.path.join(ROOT, "target", "release", "skelfuse"))
    p.add_argument("--models", default=os.environ.get("SKELFUSE_HAND_MODELS", os.path.expanduser("~/.cache/skelfuse/hand-models")))
    p.add_argument("--run", help="a trained run (default: ResNet-18 stacked-s4 on BISINDO7, one epoch, made here)")
    p.add_argument("--frames", type=int, default=150)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--json", help="also write every round's figures here (BENCHMARKS.md keeps it in bench/results/)")
    a = p.parse_args()
    with tempfile.TemporaryDirectory() as d:
        video = os.path.join(d, "pan.mp4")
        make_video(a.models, video, a.frames)
        run = a.run or train_run(a.bin, d)
        cfg = open(os.path.join(run, "config.toml")).read()
        ways = ["skelfuse recognize", "mediapipe holistic"]
        fps = {w: [] for w in ways}
        windows = None
        for r in range(a.rounds):
            for way in ways[r % 2:] + ways[:r % 2]:
                if way == "mediapipe holistic":
                    v, n = mediapipe_fps(video)
                else:
                    o = subprocess.run([a.bin, "recognize", "--run", run, "--video", video, "--models", a.models], capture_output=True, text=True, check=True)
                    v = float(re.search(r"([0-9.]+) frames/s from the first frame", o.stderr).group(1))
                    windows = len(o.stdout.splitlines())
                fps[way].append(v)
            print(f"round {r + 1}: " + ", ".join(f"{w} {fps[w][-1]:.1f}" for w in ways) + " frames/s", flush=True)
        live = subprocess.run([a.bin, "stream", "--run", run, "--video", video, "--realtime", "--models", a.models, "--http", "127.0.0.1:0"], capture_output=True, text=True, check=True)
        preds = [json.loads(line) for line in live.stdout.splitlines()]
        est, dropped = map(int, re.search(r"(\d+) frames estimated, (\d+) dropped", live.stderr).groups())
    stages = {k: statistics.median(v) for k in preds[-1]["stages_ms"] if (v := [p["stages_ms"][k] for p in preds if p["stages_ms"][k] is not None])}
    latency = statistics.median(p["latency_ms"] for p in preds)
    med = {w: statistics.median(fps[w]) for w in ways}
    ratio = med["skelfuse recognize"] / med["mediapipe holistic"]
    live_fps = est / (a.frames / 30.0)
    out = {"frames": a.frames, "size": [640, 480], "video_fps": 30, "rounds": a.rounds, "cores": os.cpu_count(), "cpu": cpu_model(), "run_config": cfg,
           "recognize_windows": windows, "frames_per_s": fps, "median": med, "ratio": ratio,
           "live": {"frames_estimated": est, "frames_dropped": dropped, "estimated_per_s": live_fps, "predictions": len(preds),
                    "median_stage_ms": stages, "median_latency_ms": latency, "holds_30_fps": dropped == 0}}
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)
    print(f"\n| {a.frames} frames of 640 x 480, median of {a.rounds} rounds | frames/s |")
    print("|---|---|")
    print(f"| skelfuse recognize (decode, holistic, ResNet-18 stacked-s4, labels) | {med['skelfuse recognize']:.1f} |")
    print(f"| MediaPipe Holistic 0.10.21 Python, estimation alone | {med['mediapipe holistic']:.1f} |")
    print(f"| skelfuse / MediaPipe | {ratio:.2f} |")
    print(f"\nlive at 30 frames/s: {est} of {a.frames} frames estimated ({live_fps:.1f}/s), {dropped} dropped; median latency {latency:.0f} ms; "
          + ", ".join(f"{k} {v:.1f} ms" for k, v in stages.items()))


if __name__ == "__main__":
    main()
