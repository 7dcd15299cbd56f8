"""Frames/s of pose estimation (MediaPipe Pose, model_complexity 1, CPU) or of holistic
estimation (`--solution holistic`: the pose and both hands), skelfuse against MediaPipe's Python
(legacy mp.solutions.pose / mp.solutions.holistic) on the same frames, in static image mode and
in video mode (tracking, smoothing on), in alternating rounds.

    scripts/hand-models.sh
    python3 -m venv /tmp/mp && /tmp/mp/bin/pip install mediapipe==0.10.21
    scripts/dev cargo build --release -p skelfuse --all-features
    scripts/dev /tmp/mp/bin/python bench/pose_speed.py [--solution pose|holistic] [--rounds 3] [--runtime auto|tract|ort] [--json OUT]

MediaPipe's Holistic also runs its face landmark model on every frame (its Python solution has
no way to leave the face out); skelfuse holistic estimates no face. The ratio is against
MediaPipe Holistic as a user runs it.

The frames are the pose parity test's panning video (crates/skelfuse-hands/tests/fixtures/
pose_golden.json: 30 frames of 400 x 600 over the two photos, the pose lost for three grey
frames and found again), repeated --repeat times, as PNGs decoded from the PNGs
scripts/hand-models.sh writes. Ways, each timed in every round, the order rotating:
- skelfuse static: `skelfuse pose --frames DIR --no-tracking` (or `holistic`) (its reported frames/s: decode
  PNG, detector, landmark model, projection; model loading excluded; --threads default);
- skelfuse video: the same in video mode (the default);
- MediaPipe static / video: Pose(static_image_mode=True / False).process over the decoded
  frames (a new Pose per pass for video, warmed up on the first frame, model loading excluded);
- skelfuse recordings / MediaPipe recordings: video mode over --recordings folders of the
  30-frame sequence (skelfuse: `--videos`, recordings in flight; MediaPipe: one Pose per
  recording, one recording after another).
Each way's CPU time over wall time is reported too (the cores it keeps busy).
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
import numpy as np

from common import cpu_model, cpu_children, cpu_self

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def frame_of(spec, photos):
    """A golden frame as make_pose_golden.py makes it (RGB)."""
    if spec["photo"] == "grey":
        w, h = spec["size"]
        return np.full((h, w, 3), 128, dtype=np.uint8)
    img = photos[spec["photo"]]
    for op in spec.get("ops", []):
        _, x, y, w, h = op
        img = img[y:y + h, x:x + w]
    return np.ascontiguousarray(img)


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--bin", default=os.path.join(ROOT, "target", "release", "skelfuse"))
    p.add_argument("--models", default=os.environ.get("SKELFUSE_HAND_MODELS", os.path.expanduser("~/.cache/skelfuse/hand-models")))
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--repeat", type=int, default=2, help="passes over the 30-frame sequence per timing")
    p.add_argument("--runtime", default="auto", help="skelfuse's runtime: auto (its default: ort where it loads), tract or ort")
    p.add_argument("--recordings", type=int, default=4)
    p.add_argument("--solution", default="pose", choices=["pose", "holistic"])
    p.add_argument("--json", help="also write every round's figures here (BENCHMARKS.md keeps it in bench/results/)")
    a = p.parse_args()
    golden = json.load(open(os.path.join(ROOT, "crates", "skelfuse-hands", "tests", "fixtures", "pose_golden.json")))
    seq_specs = golden["video"]["smoothed"]
    photos = {n: cv2.cvtColor(cv2.imread(os.path.join(a.models, "photos", n)), cv2.COLOR_BGR2RGB) for n in ["bus.png", "zidane.png"]}
    seq = [frame_of(f, photos) for f in seq_specs]
    frames = seq * a.repeat
    opts = dict(model_complexity=1, enable_segmentation=False, min_detection_confidence=0.5, min_tracking_confidence=0.5)
    solution = mp.solutions.pose.Pose if a.solution == "pose" else mp.solutions.holistic.Holistic
    with tempfile.TemporaryDirectory() as d:
        seq_dir = os.path.join(d, "sequence")
        os.makedirs(seq_dir)
        for k, img in enumerate(frames):
            cv2.imwrite(os.path.join(seq_dir, f"frame_{k:04}.png"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        rec_root = os.path.join(d, "recordings")
        for r in range(a.recordings):
            os.makedirs(os.path.join(rec_root, f"rec{r:02}"))
            for k, img in enumerate(seq):
                cv2.imwrite(os.path.join(rec_root, f"rec{r:02}", f"frame_{k:04}.png"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        ways = ["skelfuse static", "skelfuse video", "mediapipe static", "mediapipe video", "skelfuse recordings", "mediapipe recordings"]
        fps = {w: [] for w in ways}
        busy = {w: [] for w in ways}
        static = solution(static_image_mode=True, **opts)
        static.process(frames[0])
        for r in range(a.rounds):
            order = ways[r % len(ways):] + ways[:r % len(ways)]
            for way in order:
                if way == "skelfuse recordings":
                    out_dir = os.path.join(d, "recordings-out")
                    subprocess.run(["rm", "-rf", out_dir], check=True)
                    c0, t0 = cpu_children(), time.perf_counter()
                    out = subprocess.run([a.bin, a.solution, "--videos", rec_root, "--out", out_dir, "--quiet", "--models", a.models, "--runtime", a.runtime],
                                         capture_output=True, text=True, check=True).stdout
                    wall, cpu = time.perf_counter() - t0, cpu_children() - c0
                    fps[way].append(float(re.search(r"([0-9.]+) frames/s", out).group(1)))
                elif way == "mediapipe recordings":
                    trackers = []
                    for _ in range(a.recordings):
                        t = solution(static_image_mode=False, **opts)
                        t.process(seq[0])
                        t.reset()
                        trackers.append(t)
                    c0, t0 = cpu_self(), time.perf_counter()
                    for t in trackers:
                        for f in seq:
                            t.process(f)
                    wall, cpu = time.perf_counter() - t0, cpu_self() - c0
                    fps[way].append(a.recordings * len(seq) / wall)
                    for t in trackers:
                        t.close()
                elif way.startswith("skelfuse"):
                    extra = ["--no-tracking"] if way.endswith("static") else []
                    c0, t0 = cpu_children(), time.perf_counter()
                    out = subprocess.run([a.bin, a.solution, "--frames", seq_dir, "--out", os.path.join(d, "out.jsonl"), "--quiet", "--models", a.models, "--runtime", a.runtime] + extra,
                                         capture_output=True, text=True, check=True).stdout
                    wall, cpu = time.perf_counter() - t0, cpu_children() - c0
                    fps[way].append(float(re.search(r"([0-9.]+) frames/s", out).group(1)))
                else:
                    pose = static
                    if way.endswith("video"):
                        pose = solution(static_image_mode=False, **opts)
                        pose.process(frames[0])
                        pose.reset()  # start the timed pass untracked, as skelfuse does
                    c0, t0 = cpu_self(), time.perf_counter()
                    for f in frames:
                        pose.process(f)
                    wall, cpu = time.perf_counter() - t0, cpu_self() - c0
                    fps[way].append(len(frames) / wall)
                    if way.endswith("video"):
                        pose.close()
                busy[way].append(cpu / wall)
            print(f"round {r + 1}: " + ", ".join(f"{w} {fps[w][-1]:.1f}" for w in ways) + " frames/s", flush=True)
        static.close()
    med = {w: statistics.median(fps[w]) for w in ways}
    cores = {w: statistics.median(busy[w]) for w in ways}
    ratio = {"static": med["skelfuse static"] / med["mediapipe static"], "video": med["skelfuse video"] / med["mediapipe video"],
             "video_recordings": med["skelfuse recordings"] / med["mediapipe recordings"]}
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"solution": a.solution, "frames": len(frames), "recordings": a.recordings, "recording_frames": len(seq), "rounds": a.rounds, "runtime": a.runtime, "cores": os.cpu_count(),
                       "cpu": cpu_model(), "frames_per_s": fps, "cpu_over_wall": busy, "median": med, "median_cpu_over_wall": cores, "ratio": ratio}, f, indent=1)
    print(f"\n| {len(frames)} frames of 400 x 600, {a.solution}, median of {a.rounds} rounds | skelfuse ({a.runtime}) | MediaPipe 0.10.21 Python | skelfuse / MediaPipe |")
    print("|---|---|---|---|")
    print(f"| static image mode, frames/s (cores busy) | {med['skelfuse static']:.1f} ({cores['skelfuse static']:.1f}) | {med['mediapipe static']:.1f} ({cores['mediapipe static']:.1f}) | {ratio['static']:.2f} |")
    print(f"| video mode, frames/s (cores busy) | {med['skelfuse video']:.1f} ({cores['skelfuse video']:.1f}) | {med['mediapipe video']:.1f} ({cores['mediapipe video']:.1f}) | {ratio['video']:.2f} |")
    print(f"| video mode over {a.recordings} recordings of {len(seq)} frames | {med['skelfuse recordings']:.1f} ({cores['skelfuse recordings']:.1f}) | {med['mediapipe recordings']:.1f} ({cores['mediapipe recordings']:.1f}) | {ratio['video_recordings']:.2f} |")


if __name__ == "__main__":
    main()
