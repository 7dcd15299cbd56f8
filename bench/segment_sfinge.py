"""skelfuse against MS-TCN on SFINGE3D's 72 continuous hand-gesture sequences
(../shared/data/sfinge3d, Leap Motion 20-joint hands, 20 frames/s; `import sfinge3d` keeps them as
recordings, split by sequence number: 45 train, 9 validation, 18 test):

- skelfuse: ResNet-18 at 32 px on the hand (stored as the body view, fusion body), trained on
  windows of 24 frames every 4 labelled by their centre frame (12 epochs, the schedule of
  configs/synthetic-windows-body.toml), `segment` offline with the default smoothing
  (`--min-segment 8`); then with its refinement stage (`skelfuse refine`) trained on the training
  sequences (what MS-TCN trains on; `--refine train train,val` adds `refine`'s default, training
  + validation); a run or refined copy already in --out is reused;
- MS-TCN (bench/mstcn.py) on the same joints, trained on the training sequences.

Prints one JSON object (bench/results/segment_sfinge.json).

    python3 bench/segment_sfinge.py [--bin target/release/skelfuse] [--out /tmp/segment-sfinge]
        [--python ~/.cache/skelfuse/venv/bin/python]
"""
import argparse
import json
import os
import shutil

from common import run

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
KEYS = ["mof", "edit", "f1@10", "f1@25", "f1@50"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default=os.path.join(ROOT, "target", "release", "skelfuse"))
    ap.add_argument("--out", default="/tmp/segment-sfinge")
    ap.add_argument("--python", default=os.path.expanduser("~/.cache/skelfuse/venv/bin/python"))
    ap.add_argument("--refine", nargs="*", default=["train"], help="the --splits of each refinement tried (e.g. train train,val)")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    log = []
    out = {"script": "bench/segment_sfinge.py", "commands": log}
    shared = os.path.join(os.path.dirname(ROOT), "shared", "data", "sfinge3d")
    data = os.path.join(a.out, "dataset")
    run([a.bin, "import", "sfinge3d", "--input", shared, "--out", data, "--force"], log)
    cfg = open(os.path.join(ROOT, "configs", "synthetic-windows-body.toml")).read()
    cfg = cfg.replace('select = "body2d"', 'select = "body3d"').replace('device = "auto"', 'device = "cpu"')
    cfg = cfg.replace('windows = { length = 48, stride = 8, label = "last" }', 'windows = { length = 24, stride = 4, label = "centre" }')
    assert "length = 24" in cfg, "the config's spelling changed"
    cfg_path = os.path.join(a.out, "sfinge.toml")
    open(cfg_path, "w").write(cfg)
    r = os.path.join(a.out, "run")
    if not os.path.exists(os.path.join(r, "results.json")):
        run([a.bin, "train", "--config", cfg_path, "--data", data, "--out", r, "--quiet"], log)
    out["train_epoch_s"] = [json.loads(line)["seconds"] for line in open(os.path.join(r, "metrics.jsonl"))]

    def seg(run_dir, name, extra=()):
        d = os.path.join(a.out, name)
        run([a.bin, "segment", "--run", run_dir, "--out", d, "--force", *extra], log)
        m = json.load(open(os.path.join(d, "metrics.json")))
        return {k: m[k] for k in KEYS}

    out["skelfuse"] = seg(r, "seg")
    for splits in a.refine:
        # A copy refined before (its refine.json there) is reused.
        tag = splits.replace(",", "_")
        copy = f"{r}-refined-{tag}"
        if not os.path.exists(os.path.join(copy, "refine.json")):
            shutil.rmtree(copy, ignore_errors=True)
            shutil.copytree(r, copy)
            run([a.bin, "refine", "--run", copy, "--splits", splits, "--quiet"], log)
        seconds = json.load(open(os.path.join(copy, "refine.json")))["seconds"]
        out[f"skelfuse_refined_on_{tag}"] = {**seg(copy, f"seg-refined-{tag}"), "refine_s": seconds}
    ms = json.loads(run([a.python, os.path.join(ROOT, "bench", "mstcn.py"), "--data", data, "--views", "body_3d", "--train", "train", "--test", "test"], log))
    out["mstcn"] = {**{k: ms[k] for k in KEYS}, "train_s": ms["train_s"]}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
