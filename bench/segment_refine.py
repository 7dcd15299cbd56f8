"""skelfuse's window classifier with its refinement stage (`skelfuse refine`: MS-TCN's 3
refinement stages of 10 layers, 64 channels, 50 epochs) beside the same runs without it, on the
recordings and splits of bench/segment_compare.py, whose runs it reuses (copied, so that they
stay as they are):

- the synthetic recordings: the two runs of bench/segment_synth.py, refined on the training
  recordings (what MS-TCN trains on there), segmented offline with the default smoothing;
- HA4M's three demo recordings, leave one recording out: each fold's run refined on its training
  recording alone (what MS-TCN trains on), and on the training and validation recordings
  (`refine`'s default), segmented with the default smoothing (`--min-segment 8`, nothing chosen
  on validation).

Prints one JSON object (bench/results/segment_refine.json); MS-TCN's numbers are in
bench/results/segment_compare.json.

    python3 bench/segment_refine.py [--bin target/release/skelfuse] [--synth /tmp/segment-synth]
        [--compare /tmp/segment-compare]
"""
import argparse
import json
import os
import shutil
import time

from common import run, mean_by_key

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
KEYS = ["mof", "edit", "f1@10", "f1@25", "f1@50"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default=os.path.join(ROOT, "target", "release", "skelfuse"))
    ap.add_argument("--synth", default="/tmp/segment-synth")
    ap.add_argument("--compare", default="/tmp/segment-compare")
    a = ap.parse_args()
    log = []
    out = {"script": "bench/segment_refine.py", "commands": log, "synthetic": {}, "ha4m": {}}

    def refined(run_dir, tag, splits, data=None, extra=()):
        """Copies the run, refines the copy on `splits`, segments the test split offline; the
        metrics with and without the stage, and the refinement's training time."""
        copy = f"{run_dir}-refined-{tag}"
        shutil.rmtree(copy, ignore_errors=True)
        shutil.copytree(run_dir, copy)
        t0 = time.time()
        run([a.bin, "refine", "--run", copy, "--splits", splits, "--quiet", *(["--data", data] if data else [])], log)
        secs = time.time() - t0
        res = {}
        for name, flags in [("refined", []), ("unrefined", ["--no-refine"])]:
            seg = f"{copy}-seg-{name}"
            run([a.bin, "segment", "--run", copy, "--out", seg, "--force", *flags, *(["--data", data] if data else []), *extra], log)
            m = json.load(open(os.path.join(seg, "metrics.json")))
            res[name] = {**{k: m[k] for k in KEYS}, "class_f1@25": m["class_f1@25"]}
        res["refine_s"] = secs
        return res

    for name, run_name in [("body2d+hands3d", "synthetic-windows"), ("body2d", "synthetic-windows-body")]:
        out["synthetic"][name] = refined(os.path.join(a.synth, run_name), "train", "train", data=os.path.join(a.synth, "dataset"))

    folds = []
    for k in range(3):
        r = os.path.join(a.compare, f"run-fold{k}")
        split = dict(line.strip().split(",")[::-1] for line in open(os.path.join(a.compare, f"split{k}.csv")))
        f = {"test": split["test"], "val": split["val"], "train": split["train"]}
        f["train_only"] = refined(r, "train", "train")
        f["train_val"] = refined(r, "train-val", "train,val")
        folds.append(f)
    out["ha4m"] = {
        "folds": folds,
        "mean": {
            "unrefined": mean_by_key([f["train_only"]["unrefined"] for f in folds], KEYS),
            "refined_on_train": mean_by_key([f["train_only"]["refined"] for f in folds], KEYS),
            "refined_on_train_val": mean_by_key([f["train_val"]["refined"] for f in folds], KEYS),
        },
    }
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
