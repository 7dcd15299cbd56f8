"""skelfuse's window classifier against MS-TCN (bench/mstcn.py) on the same recordings and splits:

- the synthetic recordings (`skelfuse synth`, the test persons' 4 recordings): skelfuse's two runs
  of bench/segment_synth.py (reused from its output folder), MS-TCN on the same views
  (2D body + 3D hands, and the 2D body alone);
- HA4M's three demo recordings (../shared/data/ha4m_demo), leave one recording out: fold k tests
  recording k, validates on the next (skelfuse's best-epoch choice; MS-TCN, which has none,
  does not use it) and trains on the third; skelfuse ResNet-18 on the 3D upper body (fusion
  body, 32 px, windows of 48 frames every 8, 12 epochs), segmenting with the default smoothing
  (`--min-segment 8`) and with the one of 8, 30, 60, 90 frames that scores best on the
  validation recording; MS-TCN on the same joints.

Prints one JSON object (bench/results/segment_compare.json).

    python3 bench/segment_compare.py [--bin target/release/skelfuse] [--synth /tmp/segment-synth]
        [--out /tmp/segment-compare] [--python ~/.cache/skelfuse/venv/bin/python]
"""
import argparse
import json
import os

from common import run, mean_by_key

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
KEYS = ["mof", "edit", "f1@10", "f1@25", "f1@50"]
# `segment --min-segment` values tried on each fold's validation recording.
MIN_SEGMENTS = [8, 30, 60, 90]
HA4M_JOINTS = ["pelvis", "spine_navel", "spine_chest", "neck", "clavicle_left", "shoulder_left", "elbow_left", "wrist_left", "hand_left", "handtip_left",
               "thumb_left", "clavicle_right", "shoulder_right", "elbow_right", "wrist_right", "hand_right", "handtip_right", "thumb_right", "head", "nose",
               "eye_left", "ear_left", "eye_right"]
HA4M_PARENTS = ["", "pelvis", "spine_navel", "spine_chest", "spine_chest", "clavicle_left", "shoulder_left", "elbow_left", "wrist_left", "hand_left",
                "wrist_left", "spine_chest", "clavicle_right", "shoulder_right", "elbow_right", "wrist_right", "hand_right", "wrist_right", "neck", "head",
                "head", "head", "head"]


def pick(m):
    return {k: m[k] for k in KEYS}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default=os.path.join(ROOT, "target", "release", "skelfuse"))
    ap.add_argument("--synth", default="/tmp/segment-synth")
    ap.add_argument("--out", default="/tmp/segment-compare")
    ap.add_argument("--python", default=os.path.expanduser("~/.cache/skelfuse/venv/bin/python"))
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    log = []
    mstcn = lambda data, views, train="train", test="test": json.loads(run([a.python, os.path.join(ROOT, "bench", "mstcn.py"), "--data", data, "--views", views, "--train", train, "--test", test], log))
    out = {"script": "bench/segment_compare.py", "commands": log, "synthetic": {}, "ha4m": {}}

    # Synthetic: skelfuse's runs from bench/segment_synth.py, MS-TCN on the same views.
    data = os.path.join(a.synth, "dataset")
    for name, run_name, views in [("body2d+hands3d", "synthetic-windows", "body_2d,left_hand_3d,right_hand_3d"), ("body2d", "synthetic-windows-body", "body_2d")]:
        sk = json.load(open(os.path.join(a.synth, f"{run_name}-offline", "metrics.json")))
        ms = mstcn(data, views)
        out["synthetic"][name] = {"skelfuse": {**pick(sk), "class_f1@25": sk["class_f1@25"]}, "mstcn": {**pick(ms), "class_f1@25": ms["class_f1@25"], "train_s": ms["train_s"]}}

    # HA4M, leave one recording out.
    shared = os.path.join(os.path.dirname(ROOT), "shared", "data", "ha4m_demo")
    layout = os.path.join(a.out, "ha4m_upper_23.toml")
    q = lambda v: ", ".join(f'"{x}"' for x in v)
    open(layout, "w").write(f'name = "ha4m_upper_23"\njoints = [{q(HA4M_JOINTS)}]\nparents = [{q(HA4M_PARENTS)}]\nwrists = {{ left = "wrist_left", right = "wrist_right" }}\n')
    recs = sorted(f[:-4] for f in os.listdir(os.path.join(shared, "GroundTruth")) if f.endswith(".txt"))
    cfg = open(os.path.join(ROOT, "configs", "synthetic-windows-body.toml")).read().replace('select = "body2d"', 'select = "body3d"').replace('device = "auto"', 'device = "cpu"')
    cfg_path = os.path.join(a.out, "ha4m.toml")
    open(cfg_path, "w").write(cfg)
    folds = []
    for k, test in enumerate(recs):
        val, train = recs[(k + 1) % len(recs)], recs[(k + 2) % len(recs)]
        split = os.path.join(a.out, f"split{k}.csv")
        open(split, "w").write(f"{train},train\n{val},val\n{test},test\n")
        d = os.path.join(a.out, f"ha4m-fold{k}")
        run([a.bin, "import", "arrays", "--input", os.path.join(shared, "UpSkel"), "--labels", os.path.join(shared, "GroundTruth"), "--layout", layout,
             "--array-axes", "cj,t", "--unit", "mm", "--background", "0", "--split-file", split, "--out", d, "--force"], log)
        r = os.path.join(a.out, f"run-fold{k}")
        if not os.path.exists(os.path.join(r, "results.json")):
            run([a.bin, "train", "--config", cfg_path, "--data", d, "--out", r, "--quiet"], log)
        seg = os.path.join(a.out, f"seg-fold{k}")
        run([a.bin, "segment", "--run", r, "--out", seg, "--force"], log)
        sk = json.load(open(os.path.join(seg, "metrics.json")))
        # The smoothing chosen on the validation recording (F1@25, then edit), applied to the test one.
        val_scores = {}
        for ms in MIN_SEGMENTS:
            vseg = os.path.join(a.out, f"seg-fold{k}-val-{ms}")
            run([a.bin, "segment", "--run", r, "--split", "val", "--min-segment", ms, "--out", vseg, "--force"], log)
            v = json.load(open(os.path.join(vseg, "metrics.json")))
            val_scores[ms] = (v["f1@25"], v["edit"])
        best = max(MIN_SEGMENTS, key=lambda ms: (val_scores[ms], -ms))
        tseg = os.path.join(a.out, f"seg-fold{k}-tuned")
        run([a.bin, "segment", "--run", r, "--min-segment", best, "--out", tseg, "--force"], log)
        tuned = json.load(open(os.path.join(tseg, "metrics.json")))
        ms = mstcn(d, "body_3d")
        folds.append({"test": test, "val": val, "train": train, "skelfuse": pick(sk), "skelfuse_smoothing_from_val": {**pick(tuned), "min_segment": best},
                      "val_f1@25_edit_by_min_segment": {str(k2): v2 for k2, v2 in val_scores.items()}, "mstcn": pick(ms)})
    out["ha4m"] = {"folds": folds, "mean": {m: mean_by_key([f[m] for f in folds], KEYS) for m in ["skelfuse", "skelfuse_smoothing_from_val", "mstcn"]}}
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
