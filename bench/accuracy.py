"""Accuracy side by side: `skelfuse train` and its PyTorch peer (`bench/reference.py train`:
torchvision / timm models, or for the graph models MMAction2 1.2's STGCN / AAGCN with GCNHead,
with their own initialization, torch.optim.Adam, OneCycleLR) on the same dataset directory,
split, config and seeds, trained from scratch; test mAcc and top-1 of
the best validation epoch per run, medians per side and the difference of medians.

    scripts/dev python3 bench/accuracy.py --config configs/real/resnet18_64.toml --data data/msr \\
        --seeds 0,1,2,3 [--epochs N] [--max-lr LR] [--runs DIR] --json OUT.json

The config gives both sides the fusion, size, value range, architecture, batch size, epochs,
max LR and weight decay (--epochs / --max-lr override it); the one-cycle settings of
configs/real/ are PyTorch's OneCycleLR defaults, which the reference uses. The runs alternate
(skelfuse seed 0, PyTorch seed 0, skelfuse seed 1, ...), one at a time with each side's default
threads. With --mmaction-pipeline (graph-body configs) the peer reads MMAction2's own skeleton
pipeline (bench/reference.py's mmaction_pipeline: PreNormalize2D, UniformSampleFrames, ...)
over the dataset as `skelfuse export --format pyskl --select body2d` writes it, instead of
skelfuse's encoding. Run it with a Python that has torch==2.13.0, torchvision, timm, numpy and
safetensors (scripts/dev's SKELFUSE_PYTHON, or bench/setup.sh's venv).
"""
import argparse
import json
import os
import statistics
import subprocess
import sys
import time
import tomllib

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--bin", default=os.path.join(ROOT, "target", "release", "skelfuse"))
    p.add_argument("--python", default=os.environ.get("SKELFUSE_PYTHON", sys.executable), help="the Python that runs bench/reference.py")
    p.add_argument("--config", required=True)
    p.add_argument("--data", required=True)
    p.add_argument("--seeds", default="0,1,2,3")
    p.add_argument("--epochs", type=int)
    p.add_argument("--max-lr", type=float)
    p.add_argument("--init", default="pytorch", help="skelfuse's train --init (pytorch: torchvision's / timm's rules, as the peer's models draw them)")
    p.add_argument("--runs", default="/tmp/skelfuse-accuracy", help="where both sides' run folders go")
    p.add_argument("--json", required=True)
    p.add_argument("--mmaction-pipeline", action="store_true", help="the peer trains on MMAction2's pipeline over the dataset's pyskl export (graph-body)")
    p.add_argument("--log", help="JSON lines of finished runs: read first (a side/seed pair is not run again where its logged command is the one this call would run) and appended to as runs finish")
    a = p.parse_args()
    with open(a.config, "rb") as f:
        cfg = tomllib.load(f)
    epochs = a.epochs or cfg["optim"]["epochs"]
    max_lr = a.max_lr or cfg["optim"]["schedule"]["max_lr"]
    enc = cfg["encoding"]
    setup = {
        "config": a.config, "data": a.data, "arch": cfg["model"]["arch"], "fusion": enc["fusion"], "size": enc["size"],
        "range": enc.get("range", "byte"), "batch": cfg["optim"]["batch_size"], "epochs": epochs, "max_lr": max_lr,
        "weight_decay": cfg["optim"].get("weight_decay", 0.0), "select": cfg.get("data", {}).get("select"), "skelfuse_init": a.init,
        "peer_pipeline": "mmaction2" if a.mmaction_pipeline else "skelfuse-encoding",
        "sample": enc.get("sample", "resample"), "normalize": enc.get("normalize", "stats"),
    }
    if not a.mmaction_pipeline and (setup["sample"], setup["normalize"]) != ("resample", "stats"):
        sys.exit(f"{a.config}: sample / normalize are MMAction2's preprocessing; compare them with --mmaction-pipeline (the peer on skelfuse's encoding reads neither)")
    pyskl = None
    if a.mmaction_pipeline:
        if setup["fusion"] != "graph-body":
            sys.exit(f"--mmaction-pipeline compares graph-body runs, not {setup['fusion']}")
        pyskl = os.path.join(a.runs, os.path.basename(a.data.rstrip("/")) + ".pyskl.pkl")
        os.makedirs(a.runs, exist_ok=True)
        subprocess.run([a.bin, "export", "--format", "pyskl", "--data", a.data, "--select", "body2d", "--out", pyskl], check=True, stdout=subprocess.DEVNULL)
    seeds = [int(s) for s in a.seeds.split(",")]

    def command(side, seed, out):
        if side == "skelfuse":
            return [a.bin, "train", "--config", a.config, "--data", a.data, "--seed", str(seed), "--epochs", str(epochs), "--max-lr", str(max_lr), "--init", a.init, "--out", out, "--quiet"]
        cmd = [a.python, os.path.join(ROOT, "bench", "reference.py"), "train", "--data", a.data, "--arch", setup["arch"], "--fusion", setup["fusion"],
               "--size", str(setup["size"]), "--range", setup["range"], "--batch", str(setup["batch"]), "--epochs", str(epochs),
               "--max-lr", str(max_lr), "--weight-decay", str(setup["weight_decay"]), "--seed", str(seed), "--out", out]
        if setup["select"]:
            cmd += ["--select", setup["select"]]
        if pyskl:
            cmd += ["--pyskl", pyskl]
        return cmd

    def out_dir(side, seed):
        return os.path.join(a.runs, os.path.basename(a.data.rstrip("/")), f"{side}-seed{seed}")

    runs = []
    done = {}
    if a.log and os.path.exists(a.log):
        # A logged run is reused only where its command is the one this call would run.
        with open(a.log) as f:
            for line in f:
                r = json.loads(line)
                if r["command"] == " ".join(command(r["side"], r["seed"], out_dir(r["side"], r["seed"]))):
                    done[(r["side"], r["seed"])] = r
    for seed in seeds:
        for side in ["skelfuse", "pytorch"]:
            if (side, seed) in done:
                runs.append(done[(side, seed)])
                continue
            out = out_dir(side, seed)
            subprocess.run(["rm", "-rf", out], check=True)
            t0 = time.time()
            cmd = command(side, seed, out)
            if side == "skelfuse":
                subprocess.run(cmd, check=True)
                with open(os.path.join(out, "results.json")) as f:
                    r = json.load(f)
                res = {"test_macc": r["test"]["macc"], "test_top1": r["test"]["top1"], "best_epoch": r.get("best_epoch")}
            else:
                proc = subprocess.run(cmd, check=True, capture_output=True, text=True)
                r = json.loads(proc.stdout.strip().splitlines()[-1])
                res = {"test_macc": r["test_macc"], "test_top1": r["test_top1"], "best_epoch": r["best_epoch"]}
            res.update({"side": side, "seed": seed, "seconds": round(time.time() - t0, 1), "command": " ".join(cmd)})
            print(json.dumps(res), flush=True)
            if a.log:
                with open(a.log, "a") as f:
                    f.write(json.dumps(res) + "\n")
            runs.append(res)
    summary = {}
    for side in ["skelfuse", "pytorch"]:
        mine = [r for r in runs if r["side"] == side]
        macc = [100 * r["test_macc"] for r in mine]
        top1 = [100 * r["test_top1"] for r in mine]
        summary[side] = {"macc": macc, "top1": top1, "median_macc": statistics.median(macc), "median_top1": statistics.median(top1), "min_macc": min(macc), "max_macc": max(macc)}
    s, t = summary["skelfuse"], summary["pytorch"]
    summary["difference_of_medians_macc"] = s["median_macc"] - t["median_macc"]
    summary["difference_of_medians_top1"] = s["median_top1"] - t["median_top1"]
    # Within PyTorch's seed spread: skelfuse's median between PyTorch's lowest and highest run, or above.
    summary["within_pytorch_spread"] = s["median_macc"] >= t["min_macc"]
    result = {"setup": setup, "seeds": seeds, "runs": runs, "summary": summary, "date": time.strftime("%Y-%m-%d"), "argv": sys.argv}
    tmp = a.json + ".tmp"
    with open(tmp, "w") as f:
        json.dump(result, f, indent=1)
    os.replace(tmp, a.json)
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
