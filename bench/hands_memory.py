"""Peak memory of `skelfuse import ... --hands DIR` against the size of the hand files: a folder
of `skelfuse hands` JSON-lines files (one per recording, both hands with world landmarks in
every frame) of about --gb gigabytes in all, attached to Azure Kinect body recordings.

    scripts/dev cargo build --release -p skelfuse --all-features
    scripts/dev python3 bench/hands_memory.py [--gb 1.0] [--json OUT]

The body side is small (8 recordings of 600 frames, two 300-frame clips each); the hand files
cover the recordings' frames and go on far past them (a longer hand estimate of each
recording), so the import reads every hand line: it checks all of them when it opens the
folder, then reads one recording's file again when that recording's clips come. Peak memory is
the import process's maximum resident set size as GNU time reports it (Debian's `time`).
"""
import argparse
import json
import os
import random
import subprocess
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RECORDINGS = 8
BODY_FRAMES = 600


def hand_line(k, rng):
    def hand(side):
        return {"side": side, "score": round(rng.uniform(0.6, 1.0), 6),
                "landmarks": [[round(rng.uniform(0, 1920), 3), round(rng.uniform(0, 1080), 3), round(rng.uniform(-50, 50), 4)] for _ in range(21)],
                "world": [[round(rng.uniform(-0.1, 0.1), 6) for _ in range(3)] for _ in range(21)], "filled": False}
    return {"frame": f"frame_{k + 1:06}.png", "width": 1920, "height": 1080, "world_frame": "hand", "hands": [hand("left"), hand("right")]}


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--bin", default=os.path.join(ROOT, "target", "release", "skelfuse"))
    p.add_argument("--gb", type=float, default=1.0)
    p.add_argument("--json")
    p.add_argument("--keep", help="write the inputs into this folder and keep them")
    a = p.parse_args()
    rng = random.Random(0)
    # A few distinct hand lines, repeated (their frame names differ).
    samples = [json.dumps(hand_line(0, rng)) for _ in range(16)]
    line_bytes = sum(len(s) for s in samples) / len(samples) + 1
    frames = int(a.gb * 1e9 / RECORDINGS / line_bytes)
    with tempfile.TemporaryDirectory() as tmp:
        d = a.keep or tmp
        rec, hands = os.path.join(d, "rec"), os.path.join(d, "hands")
        os.makedirs(rec)
        os.makedirs(hands)
        clips = ["recording,start_frame,end_frame,label,person"]
        for r in range(RECORDINGS):
            name = f"p{r}_cam1"
            body = [{"frame_id": t, "timestamp_usec": t * 33333, "num_bodies": 1,
                     "bodies": [{"body_id": 1, "joint_positions": [[j * 10.0 + r, -j * 20.0 + t, 2000.0] for j in range(32)]}]} for t in range(BODY_FRAMES)]
            with open(os.path.join(rec, name + ".json"), "w") as f:
                json.dump({"frames": body, "joint_names": [], "bone_list": []}, f)
            clips += [f"{name},0,299,screw,p{r}", f"{name},300,599,hold,p{r}"]
            with open(os.path.join(hands, name + ".jsonl"), "w") as f:
                for k in range(frames):
                    s = samples[k % len(samples)]
                    f.write(s.replace('"frame_000001.png"', f'"frame_{k + 1:06}.png"', 1) + "\n")
        with open(os.path.join(d, "clips.csv"), "w") as f:
            f.write("\n".join(clips) + "\n")
        total = sum(os.path.getsize(os.path.join(hands, n)) for n in os.listdir(hands))
        t0 = time.perf_counter()
        out = subprocess.run(["/usr/bin/time", "-f", "%M", a.bin, "import", "azure-kinect-json", "--input", rec, "--clip-list", os.path.join(d, "clips.csv"), "--hands", hands, "--out", os.path.join(d, "ds")],
                             capture_output=True, text=True)
        wall = time.perf_counter() - t0
        if out.returncode != 0:
            raise SystemExit(out.stderr)
        # GNU time's last line: the maximum resident set size in KiB (getrusage of the child from
        # Python would count the Python parent's pages the child had before exec).
        peak_kb = int(out.stderr.strip().splitlines()[-1])
        ds = json.load(open(os.path.join(d, "ds", "manifest.json")))
    result = {"hand_file_bytes": total, "recordings": RECORDINGS, "hand_frames_per_recording": frames, "clips": len(ds["clips"]),
              "views": sorted(ds["views"]) if isinstance(ds["views"], dict) else ds["views"], "peak_rss_bytes": peak_kb * 1024, "seconds": wall}
    print(json.dumps(result, indent=1))
    print(f"\nhand files {total / 1e9:.2f} GB ({RECORDINGS} recordings x {frames} frames): peak resident memory {peak_kb / 1024:.0f} MiB, {wall:.0f} s")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(result, f, indent=1)


if __name__ == "__main__":
    main()
