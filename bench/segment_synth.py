"""Segmentation of the synthetic recordings, body alone against body + hands stacked: the
default synthetic dataset (`skelfuse synth`), ResNet-18 trained on windows of its recordings
with configs/synthetic-windows.toml (2D body + 3D hands, stacked-s2) and
configs/synthetic-windows-body.toml (2D body alone), each segmenting the test recordings
offline and online. Prints one JSON object (what bench/results/segment_synth.json holds):
the commands, and per run and mode the overall metrics and the per-class F1@25 and recall.

    python3 bench/segment_synth.py [--bin target/release/skelfuse] [--out /tmp/segment-synth]
"""
import argparse
import json
import os
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CONFIGS = {"body2d+hands3d stacked-s2": "configs/synthetic-windows.toml", "body2d body": "configs/synthetic-windows-body.toml"}


def sh(cmd, log):
    log.append(" ".join(cmd))
    print("+", " ".join(cmd), file=sys.stderr)
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default=os.path.join(ROOT, "target", "release", "skelfuse"))
    ap.add_argument("--out", default="/tmp/segment-synth")
    a = ap.parse_args()
    commands = []
    data = os.path.join(a.out, "dataset")
    sh([a.bin, "synth", "--out", data, "--force"], commands)
    out = {"script": "bench/segment_synth.py", "dataset": "skelfuse synth (seed 0, 8 persons; 2 recordings per person, 4 in test)", "commands": commands, "runs": {}}
    for name, cfg in CONFIGS.items():
        run = os.path.join(a.out, os.path.basename(cfg).replace(".toml", ""))
        if not os.path.exists(os.path.join(run, "results.json")):
            t0 = time.time()
            sh([a.bin, "train", "--config", os.path.join(ROOT, cfg), "--data", data, "--out", run, "--quiet"], commands)
            train_s = time.time() - t0
        else:
            train_s = None
        res = json.load(open(os.path.join(run, "results.json")))
        entry = {"config": cfg, "train_s": train_s, "window_test_top1": res["test"]["top1"], "window_test_macc": res["test"]["macc"]}
        for mode in ["offline", "online"]:
            seg = os.path.join(a.out, f"{os.path.basename(run)}-{mode}")
            cmd = [a.bin, "segment", "--run", run, "--data", data, "--out", seg, "--force"] + (["--online"] if mode == "online" else [])
            sh(cmd, commands)
            m = json.load(open(os.path.join(seg, "metrics.json")))
            keep = ["mof", "edit", "f1@10", "f1@25", "f1@50", "class_f1@25", "class_recall"]
            if mode == "online":
                keep += ["delay_mean_frames", "delay_median_frames", "missed", "true_segments", "false_starts_per_minute"]
            entry[mode] = {k: m[k] for k in keep}
            entry[mode]["settings"] = m["settings"]
        out["runs"][name] = entry
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
