"""A video given to `skelfuse hands` as it is (streamed from ffmpeg, no frame stored) against
the same video cut into PNG files first (`ffmpeg -i VIDEO frame_%06d.png`, then `hands --frames
DIR`), the way a video had to be given before: frames/s end to end (the cut included; model
loading excluded) and the disk the cut takes, in alternating rounds. The two outputs are
checked to be the same.

    scripts/hand-models.sh
    scripts/dev cargo build --release -p skelfuse --all-features
    scripts/dev python3 bench/video_input.py [--rounds 3] [--frames 90] [--json OUT]

The video: --frames frames of 1280 x 720 (H.264, yuv420p, 30 fps, made here by ffmpeg) moving
over the photo zidane.png that scripts/hand-models.sh writes (a window sliding 4 px a frame
over the photo scaled to 1400 x 788), tracked (`--tracking`), --threads default.
"""
import argparse
import json
import os
import re
import statistics
import subprocess
import tempfile
import time

from common import cpu_model

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def hands(a, frames, out):
    """skelfuse's reported frames/s (model loading excluded) and its wall time in seconds."""
    t0 = time.perf_counter()
    text = subprocess.run([a.bin, "hands", "--frames", frames, "--out", out, "--quiet", "--models", a.models, "--tracking"], check=True, capture_output=True, text=True).stdout
    wall = time.perf_counter() - t0
    return float(re.search(r"([0-9.]+) frames/s", text).group(1)), wall


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--bin", default=os.path.join(ROOT, "target", "release", "skelfuse"))
    p.add_argument("--models", default=os.environ.get("SKELFUSE_HAND_MODELS", os.path.expanduser("~/.cache/skelfuse/hand-models")))
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--frames", type=int, default=90)
    p.add_argument("--json")
    a = p.parse_args()
    with tempfile.TemporaryDirectory() as d:
        video = os.path.join(d, "moving.mp4")
        photo = os.path.join(a.models, "photos", "zidane.png")
        crop = f"crop=1280:720:'min(4*n,120)':'min(n,68)'"
        subprocess.run(["ffmpeg", "-loglevel", "error", "-y", "-loop", "1", "-framerate", "30", "-i", photo, "-vf", f"scale=1400:788,{crop}", "-frames:v", str(a.frames),
                        "-c:v", "libx264", "-pix_fmt", "yuv420p", video], check=True)
        fps = {"streamed": [], "cut to PNG first": []}
        cut_bytes = 0
        outputs = {}
        for r in range(a.rounds):
            ways = list(fps) if r % 2 == 0 else list(reversed(fps))
            for way in ways:
                out = os.path.join(d, f"{r}-{len(outputs)}.jsonl")
                if way == "streamed":
                    reported, _ = hands(a, video, out)
                    fps[way].append(reported)
                else:
                    cut = os.path.join(d, f"cut{r}")
                    os.makedirs(cut)
                    t0 = time.perf_counter()
                    subprocess.run(["ffmpeg", "-loglevel", "error", "-i", video, os.path.join(cut, "frame_%06d.png")], check=True)
                    cutting = time.perf_counter() - t0
                    cut_bytes = sum(os.path.getsize(os.path.join(cut, f)) for f in os.listdir(cut))
                    reported, _ = hands(a, cut, out)
                    fps[way].append(a.frames / (cutting + a.frames / reported))
                    subprocess.run(["rm", "-rf", cut], check=True)
                with open(out) as f:
                    outputs.setdefault(way, f.read())
            print(f"round {r + 1}: " + ", ".join(f"{w} {fps[w][-1]:.1f}" for w in fps) + " frames/s", flush=True)
        assert outputs["streamed"] == outputs["cut to PNG first"], "the streamed video and its PNG cut give other hands"
    med = {w: statistics.median(v) for w, v in fps.items()}
    result = {
        "command": "scripts/dev python3 bench/video_input.py " + " ".join(f"--{k} {v}" for k, v in [("rounds", a.rounds), ("frames", a.frames)]),
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "video": {"frames": a.frames, "width": 1280, "height": 720, "codec": "h264 yuv420p"},
        "frames_per_s": fps,
        "median_frames_per_s": med,
        "streamed_over_cut": med["streamed"] / med["cut to PNG first"],
        "cut_bytes_per_frame": cut_bytes / a.frames,
        "cut_gib_per_hour_at_30fps": cut_bytes / a.frames * 30 * 3600 / 2**30,
    }
    print(json.dumps(result, indent=2))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(result, f, indent=2)
            f.write("\n")


if __name__ == "__main__":
    main()
