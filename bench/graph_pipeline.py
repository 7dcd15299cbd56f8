"""The graph models' input pipeline: skelfuse's against MMAction2's, on the same dataset.

    scripts/dev cargo build --release -p skelfuse
    ~/.cache/skelfuse/venv/bin/pip install --target ~/.cache/skelfuse/mmaction-extra scipy   # once
    scripts/dev python3 bench/graph_pipeline.py --data data/bisindo7 [--rounds 3] [--json FILE]

One training epoch's input side, no model, batch 16, sequences of --frames frames of the 2D body
(the `graph-body` input of `configs/real/stgcnpp_32.toml`):
  skelfuse   `skelfuse bench-pipeline --task input --fusion graph-body`: open the dataset
             directory, encode the training split (`[C, V, T]`, frames resampled to T, values
             0-1), shuffle, batch;
  MMAction2  the dataset written by `skelfuse export --format pyskl` (outside the timing), then
             in one process: load the pickle, and a torch DataLoader (shuffle, batch 16, the
             default collate; num_workers 0 and 2) over MMAction2 1.2's own skeleton transforms
             as its ST-GCN++ configs chain them for training: PreNormalize2D (img_shape 1 x 1:
             the coordinates are normalized image coordinates), GenSkeFeat (joints),
             UniformSampleFrames (clip_len = --frames, one clip), PoseDecode, FormatGCNInput
             (one person), giving `[M, T, V, C]` per clip (C = 3: x, y and the keypoint
             score, which GenSkeFeat appends; skelfuse's 2D body has C = 2), batched as
             `[C, V, T]`: bench/reference.py's PysklClips, what its `train --pyskl` trains on.
Each figure is a separate process, the sides alternating (and swapping who goes first) over
--rounds rounds; medians, the ratio (MMAction2's time / skelfuse's) and each process's peak
resident memory (ru_maxrss: libtorch on skelfuse's side, torch and the interpreter on
MMAction2's). The two pipelines take different steps to tensors of the same shape (MMAction2
samples one frame per segment, skelfuse resamples linearly in time), so this is a comparison of
what each toolkit does per epoch, not of one algorithm.

MMAction2's transforms are bench/reference.py's `mmaction_pipeline` (the one its `train --pyskl`
trains on). They import scipy, which MMAction2's `--no-deps` install in the venv lacks; it adds
~/.cache/skelfuse/mmaction-extra (the pip --target above) to the path where that exists.
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def mmaction_side(a):
    """One run of MMAction2's pipeline: prints JSON like `skelfuse bench-pipeline` (the first
    epoch timed from loading the pickle, after the imports, as skelfuse's from opening the
    dataset, after loading libtorch)."""
    import torch

    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from reference import PysklClips, mmaction_pipeline

    mmaction_pipeline(a.frames, test_mode=False)  # MMAction2 imported before the clock starts
    t0 = time.perf_counter()
    clips = PysklClips(a.pickle, "train", a.frames, train=True, seed=0)

    loader = torch.utils.data.DataLoader(clips, batch_size=a.batch, shuffle=True, num_workers=a.workers, persistent_workers=a.workers > 0)
    epochs = []
    shape = None
    for _ in range(2):
        n = 0
        for (x,), _ in loader:
            n += len(x)
            shape = list(x.shape)
        epochs.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        assert n == len(clips), (n, len(clips))
    print(json.dumps({"clips": len(clips), "batch_shape": shape, "workers": a.workers, "seconds_median": epochs[0], "later_epoch_s": epochs[1], "clips_per_s": len(clips) / epochs[0]}))


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--bin", default=os.path.join(ROOT, "target", "release", "skelfuse"))
    p.add_argument("--data", default=os.path.join(ROOT, "data", "bisindo7"), help="skelfuse dataset directory with a 2D body view")
    p.add_argument("--frames", type=int, default=32)
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--json", help="also write every measurement here")
    p.add_argument("--mmaction", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--pickle", help=argparse.SUPPRESS)
    p.add_argument("--workers", type=int, default=0, help=argparse.SUPPRESS)
    a = p.parse_args()
    if a.mmaction:
        return mmaction_side(a)
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from compare import measured

    if not os.path.exists(os.path.join(a.data, "manifest.json")):
        sys.exit(f"no dataset at {a.data} (RESULTS.md's commands import BISINDO7 to data/bisindo7)")
    results = []
    with tempfile.TemporaryDirectory() as work:
        pkl = os.path.join(work, "data.pkl")
        subprocess.run([a.bin, "export", "--format", "pyskl", "--data", a.data, "--select", "body2d", "--out", pkl], check=True, stdout=subprocess.DEVNULL)
        ours = [a.bin, "bench-pipeline", "--task", "input", "--data", a.data, "--fusion", "graph-body", "--size", str(a.frames), "--range", "unit", "--select", "body2d", "--batch", str(a.batch), "--repeats", "1"]
        todo = [(w, ours, [sys.executable, os.path.abspath(__file__), "--mmaction", "--pickle", pkl, "--frames", str(a.frames), "--batch", str(a.batch), "--workers", str(w)]) for w in [0, 2]]
        figures = [(f"{what}, graph-body {a.frames} frames b{a.batch}, s (MMAction2 workers={w})", key) for w, _, _ in todo for what, key in [("first epoch (load, transform, batch)", "seconds_median"), ("a later epoch", "later_epoch_s")]]
        samples = {name: {"ours": [], "theirs": [], "ours_mb": [], "theirs_mb": []} for name, _ in figures}
        for r in range(a.rounds):
            for k, (w, o, t) in enumerate(todo):
                order = [("ours", o), ("theirs", t)]
                if r % 2 == 1:
                    order.reverse()
                for side, cmd in order:
                    res, meta = measured(cmd)
                    for name, key in figures[2 * k : 2 * k + 2]:
                        samples[name][side].append(res[key])
                        samples[name][side + "_mb"].append(meta.get("rss_mb", float("nan")))
                        results.append({"figure": name, "side": side, "round": r, "value": res[key], "rss_mb": meta.get("rss_mb"), "result": res, "command": cmd})
                        print(f"round {r + 1}/{a.rounds} {name} {side}: {res[key]:.4g}", file=sys.stderr)
    print(f"\n{a.rounds} rounds, medians; ratio = MMAction2's time / skelfuse's\n")
    print("| figure | skelfuse | MMAction2 | ratio | skelfuse peak MB | MMAction2 peak MB |")
    print("|---|---|---|---|---|---|")
    table = []
    for name, _ in figures:
        s = samples[name]
        o, t = statistics.median(s["ours"]), statistics.median(s["theirs"])
        row = {"figure": name, "skelfuse_s": o, "mmaction2_s": t, "ratio": t / o, "skelfuse_mb": statistics.median(s["ours_mb"]), "mmaction2_mb": statistics.median(s["theirs_mb"])}
        table.append(row)
        print(f"| {name} | {o:.4g} | {t:.4g} | {t / o:.1f} | {row['skelfuse_mb']:.0f} | {row['mmaction2_mb']:.0f} |")
    if a.json:
        tmp = a.json + ".tmp"
        with open(tmp, "w") as f:
            json.dump({"command": " ".join(sys.argv), "data": a.data, "table": table, "measurements": results}, f, indent=1)
        os.replace(tmp, a.json)


if __name__ == "__main__":
    main()
