"""Frames/s of hand estimation (palm detection + hand landmarks, full models, CPU): skelfuse
against MediaPipe's Python (legacy mp.solutions.hands, max 2 hands) on the same frames, in
static image mode and in video mode (tracking), in alternating rounds.

    scripts/hand-models.sh
    python3 -m venv /tmp/mp && /tmp/mp/bin/pip install mediapipe==0.10.21
    scripts/dev cargo build --release -p skelfuse --all-features
    scripts/dev /tmp/mp/bin/python bench/hands_speed.py [--rounds 3] [--runtime auto|tract|ort] [--json OUT]

The frames are the video parity test's moving sequence (crates/skelfuse-hands/tests/fixtures/
golden_video.json: 35 windows of 300 x 300 sliding over the two photos, hands lost and found
again), repeated --repeat times, as PNGs decoded from the PNGs scripts/hand-models.sh writes.
Four ways, each timed in every round, the order rotating from round to round:
- skelfuse static: `skelfuse hands --frames DIR --no-tracking` (its reported frames/s: decode
  PNG, both models, projection; model loading excluded; --threads default, one per core);
- skelfuse tracking: the same with `--tracking`;
- MediaPipe static: Hands(static_image_mode=True).process over the decoded frames;
- MediaPipe video: Hands(static_image_mode=False).process, a new Hands per pass (model
  loading excluded, the first frame warms it up);
- skelfuse recordings: `skelfuse hands --videos DIR --tracking` over --recordings folders of
  the 35-frame sequence (dataset scale: recordings in flight, one per core by default; its
  reported frames/s over the set, model loading excluded);
- MediaPipe recordings: video mode over the same recordings one after another (a Hands per
  recording, built and warmed up before the timing), as a loop over a dataset runs it.
Each way's CPU time over wall time is reported too (the cores it keeps busy). Run it with the
mediapipe venv's Python; the skelfuse binary gets libtorch's path from scripts/dev's
environment, so prefer `scripts/dev /tmp/mp/bin/python bench/hands_speed.py`.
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

from common import cpu_model, cpu_children, cpu_self

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--bin", default=os.path.join(ROOT, "target", "release", "skelfuse"))
    p.add_argument("--models", default=os.environ.get("SKELFUSE_HAND_MODELS", os.path.expanduser("~/.cache/skelfuse/hand-models")))
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--repeat", type=int, default=2, help="passes over the 35-frame sequence per timing")
    p.add_argument("--runtime", default="auto", help="skelfuse's runtime: auto (its default: ort where it loads), tract or ort")
    p.add_argument("--recordings", type=int, default=4, help="recordings (folders of the 35-frame sequence) of the many-recordings ways")
    p.add_argument("--json", help="also write every round's figures here (BENCHMARKS.md keeps it in bench/results/)")
    a = p.parse_args()
    golden = json.load(open(os.path.join(ROOT, "crates", "skelfuse-hands", "tests", "fixtures", "golden_video.json")))
    photos = {n: cv2.imread(os.path.join(a.models, "photos", n)) for n in ["bus.png", "zidane.png"]}
    with tempfile.TemporaryDirectory() as d:
        frames = []
        seq_dir = os.path.join(d, "sequence")
        os.makedirs(seq_dir)
        for k, f in enumerate(golden["frames"] * a.repeat):
            img = photos[f["photo"]][f["y"]:f["y"] + f["size"], f["x"]:f["x"] + f["size"]]
            cv2.imwrite(os.path.join(seq_dir, f"frame_{k:04}.png"), img)
            frames.append(cv2.cvtColor(img, cv2.COLOR_BGR2RGB))
        # The many-recordings set: --recordings folders, each the sequence once.
        rec_root = os.path.join(d, "recordings")
        seq = frames[:len(golden["frames"])]
        for r in range(a.recordings):
            os.makedirs(os.path.join(rec_root, f"rec{r:02}"))
            for k, img in enumerate(seq):
                cv2.imwrite(os.path.join(rec_root, f"rec{r:02}", f"frame_{k:04}.png"), cv2.cvtColor(img, cv2.COLOR_RGB2BGR))
        ways = ["skelfuse static", "skelfuse tracking", "mediapipe static", "mediapipe video", "skelfuse recordings", "mediapipe recordings"]
        fps = {w: [] for w in ways}
        busy = {w: [] for w in ways}
        static = mp.solutions.hands.Hands(static_image_mode=True, max_num_hands=2, model_complexity=1)
        static.process(frames[0])
        for r in range(a.rounds):
            order = ways[r % len(ways):] + ways[:r % len(ways)]
            for way in order:
                if way == "skelfuse recordings":
                    out_dir = os.path.join(d, "recordings-out")
                    subprocess.run(["rm", "-rf", out_dir], check=True)
                    c0, t0 = cpu_children(), time.perf_counter()
                    out = subprocess.run([a.bin, "hands", "--videos", rec_root, "--out", out_dir, "--quiet", "--models", a.models, "--runtime", a.runtime, "--tracking"],
                                         capture_output=True, text=True, check=True).stdout
                    wall, cpu = time.perf_counter() - t0, cpu_children() - c0
                    fps[way].append(float(re.search(r"([0-9.]+) frames/s", out).group(1)))
                elif way == "mediapipe recordings":
                    trackers = []
                    for _ in range(a.recordings):
                        h = mp.solutions.hands.Hands(static_image_mode=False, max_num_hands=2, model_complexity=1)
                        h.process(seq[0])
                        if hasattr(h, "reset"):
                            h.reset()
                        trackers.append(h)
                    c0, t0 = cpu_self(), time.perf_counter()
                    for h in trackers:
                        for f in seq:
                            h.process(f)
                    wall, cpu = time.perf_counter() - t0, cpu_self() - c0
                    fps[way].append(a.recordings * len(seq) / wall)
                    for h in trackers:
                        h.close()
                elif way.startswith("skelfuse"):
                    flag = "--tracking" if way.endswith("tracking") else "--no-tracking"
                    c0, t0 = cpu_children(), time.perf_counter()
                    out = subprocess.run([a.bin, "hands", "--frames", seq_dir, "--out", os.path.join(d, "out.jsonl"), "--quiet", "--models", a.models, "--runtime", a.runtime, flag],
                                         capture_output=True, text=True, check=True).stdout
                    wall, cpu = time.perf_counter() - t0, cpu_children() - c0
                    fps[way].append(float(re.search(r"([0-9.]+) frames/s", out).group(1)))
                else:
                    hands = static
                    if way.endswith("video"):
                        hands = mp.solutions.hands.Hands(static_image_mode=False, max_num_hands=2, model_complexity=1)
                        hands.process(frames[0])
                        if hasattr(hands, "reset"):
                            hands.reset()  # start the timed pass untracked, as skelfuse does
                    c0, t0 = cpu_self(), time.perf_counter()
                    for f in frames:
                        hands.process(f)
                    wall, cpu = time.perf_counter() - t0, cpu_self() - c0
                    fps[way].append(len(frames) / wall)
                    if way.endswith("video"):
                        hands.close()
                busy[way].append(cpu / wall)
            print(f"round {r + 1}: " + ", ".join(f"{w} {fps[w][-1]:.1f}" for w in ways) + " frames/s", flush=True)
        static.close()
    med = {w: statistics.median(fps[w]) for w in ways}
    cores = {w: statistics.median(busy[w]) for w in ways}
    ratio = {"static": med["skelfuse static"] / med["mediapipe static"], "video": med["skelfuse tracking"] / med["mediapipe video"],
             "video_recordings": med["skelfuse recordings"] / med["mediapipe recordings"]}
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"frames": len(frames), "recordings": a.recordings, "recording_frames": len(golden["frames"]), "rounds": a.rounds, "runtime": a.runtime, "cores": os.cpu_count(), "cpu": cpu_model(), "frames_per_s": fps, "cpu_over_wall": busy,
                       "median": med, "median_cpu_over_wall": cores, "ratio": ratio}, f, indent=1)
    print(f"\n| {len(frames)} frames of 300 x 300, full models, median of {a.rounds} rounds | skelfuse ({a.runtime}) | MediaPipe 0.10.21 Python | skelfuse / MediaPipe |")
    print("|---|---|---|---|")
    print(f"| static image mode, frames/s (cores busy) | {med['skelfuse static']:.1f} ({cores['skelfuse static']:.1f}) | {med['mediapipe static']:.1f} ({cores['mediapipe static']:.1f}) | {ratio['static']:.2f} |")
    print(f"| video mode (tracking), frames/s (cores busy) | {med['skelfuse tracking']:.1f} ({cores['skelfuse tracking']:.1f}) | {med['mediapipe video']:.1f} ({cores['mediapipe video']:.1f}) | {ratio['video']:.2f} |")
    print(f"| video mode over {a.recordings} recordings of {len(golden['frames'])} frames | {med['skelfuse recordings']:.1f} ({cores['skelfuse recordings']:.1f}) | {med['mediapipe recordings']:.1f} ({cores['mediapipe recordings']:.1f}) | {ratio['video_recordings']:.2f} |")


if __name__ == "__main__":
    main()
