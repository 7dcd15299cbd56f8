"""Frames/s of hand estimation (palm detection + hand landmarks, full models, CPU): skelfuse
against MediaPipe's Python (legacy mp.solutions.hands, static image mode, max 2 hands) on the
same crops, in alternating rounds.

    scripts/hand-models.sh
    python3 -m venv /tmp/mp && /tmp/mp/bin/pip install mediapipe==0.10.21
    scripts/dev cargo build --release -p skelfuse
    /tmp/mp/bin/python bench/hands_speed.py [--rounds 3] [--bin target/release/skelfuse]

The crops are the parity test's (the golden file's 300 x 300 crops of the two photos, from the
PNGs scripts/hand-models.sh writes), each used 3 times. skelfuse's figure is what `skelfuse
hands` reports for the folder (decode PNG, both models, projection; model loading excluded);
MediaPipe's is hands.process over the same decoded crops (model loading excluded).
Run it with the mediapipe venv's Python (it needs cv2 and mediapipe); the skelfuse binary gets
libtorch's path from scripts/dev's environment when it is set, so prefer
`scripts/dev /tmp/mp/bin/python bench/hands_speed.py`.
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

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--bin", default=os.path.join(ROOT, "target", "release", "skelfuse"))
    p.add_argument("--models", default=os.environ.get("SKELFUSE_HAND_MODELS", os.path.expanduser("~/.cache/skelfuse/hand-models")))
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--runtime", default="tract", help="skelfuse's runtime: tract or ort (a build with --features ort and ORT_DYLIB_PATH)")
    p.add_argument("--json", help="also write every round's figures here (BENCHMARKS.md keeps it in bench/results/)")
    a = p.parse_args()
    golden = json.load(open(os.path.join(ROOT, "crates", "skelfuse-hands", "tests", "fixtures", "golden.json")))
    photos = {n: cv2.imread(os.path.join(a.models, "photos", n)) for n in ["bus.png", "zidane.png"]}
    with tempfile.TemporaryDirectory() as d:
        crops = []
        for k, c in enumerate(golden["crops"] * 3):
            img = photos[c["photo"]][c["y"]:c["y"] + c["size"], c["x"]:c["x"] + c["size"]]
            cv2.imwrite(os.path.join(d, f"crop_{k:03}.png"), img)
            crops.append(cv2.cvtColor(img, cv2.COLOR_BGR2RGB))
        ours, theirs = [], []
        with mp.solutions.hands.Hands(static_image_mode=True, max_num_hands=2, model_complexity=1) as hands:
            hands.process(crops[0])
            for r in range(a.rounds):
                order = ["ours", "theirs"] if r % 2 == 0 else ["theirs", "ours"]
                for side in order:
                    if side == "ours":
                        out = subprocess.run([a.bin, "hands", "--frames", d, "--out", os.path.join(d, "out.jsonl"), "--quiet", "--models", a.models, "--runtime", a.runtime], capture_output=True, text=True, check=True).stdout
                        ours.append(float(re.search(r"([0-9.]+) frames/s", out).group(1)))
                    else:
                        t0 = time.perf_counter()
                        for c in crops:
                            hands.process(c)
                        theirs.append(len(crops) / (time.perf_counter() - t0))
                print(f"round {r + 1}: skelfuse {ours[-1]:.1f} frames/s, MediaPipe {theirs[-1]:.1f} frames/s", flush=True)
    o, t = statistics.median(ours), statistics.median(theirs)
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"crops": len(crops), "rounds": a.rounds, "runtime": a.runtime, "skelfuse_frames_per_s": ours, "mediapipe_frames_per_s": theirs,
                       "median": {"skelfuse": o, "mediapipe": t, "ratio": o / t}}, f, indent=1)
    print(f"\n| {len(crops)} crops of 300 x 300, full models | skelfuse ({a.runtime}) | MediaPipe 0.10.21 Python (TFLite, XNNPACK) | skelfuse / MediaPipe |")
    print("|---|---|---|---|")
    print(f"| frames/s, median of {a.rounds} rounds | {o:.1f} | {t:.1f} | {o / t:.2f} |")


if __name__ == "__main__":
    main()
