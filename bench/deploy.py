"""Deploying a run without PyTorch (issue: into the cell without PyTorch): what a deployment
needs on disk, the start-up to the first label, and the per-window latency at batch 1, of the
deploy build (no libtorch; the run's model.onnx on ONNX Runtime) against the default build on
libtorch, measured in the same run on the same machine. Two runs are trained here on the
synthetic dataset (one epoch: the weights' values do not change the time): ResNet-18 at 64 x 64
and ResNet-50 at 224 x 224, both stacked-s4 fusion, then exported as ONNX.

    scripts/dev scripts/deploy-build.sh
    scripts/dev cargo build --release --locked -p skelfuse --all-features
    scripts/dev python3 bench/deploy.py [--out /tmp/skelfuse-deploy-bench] [--runs 5] > bench/results/deploy.json

- footprint: the deploy build's two binaries, ONNX Runtime's library (the PyPI onnxruntime
  wheel's libonnxruntime.so) and the files of the run it reads (config.toml,
  normalization.json, model.onnx), against the default build's binaries, the torch venv it
  links (and the torch package alone) and the run's checkpoint files;
- start-up: launch to exit of `predict --run RUN --data DATA --clip #0` (load the run, encode a
  clip, print its label), median of --runs;
- latency: `bench-model` (one encoded window at batch 1, encoding not timed; 2 rounds, the
  runtimes alternating, windows pooled), libtorch and ONNX Runtime in the default build, ONNX
  Runtime in the deploy build, and tract (pure Rust) in the default build.
"""
import argparse
import json
import os
import shutil
import statistics
import sys
import time

from common import cpu_model, run

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
DEFAULT = os.path.join(ROOT, "target/release/skelfuse")
DEPLOY = os.path.join(ROOT, "target/deploy/skelfuse")
SETUPS = [("resnet18", 64, 100), ("resnet50", 224, 30)]


def size(paths):
    """Bytes of files and folders (followed into, links not)."""
    total = 0
    for p in paths:
        if os.path.isdir(p):
            for d, _, files in os.walk(p):
                total += sum(os.lstat(os.path.join(d, f)).st_size for f in files)
        else:
            total += os.path.getsize(p)
    return total


def links_libtorch(binary):
    return "libtorch" in run(["ldd", binary])


def config(out, arch, size_px):
    with open(os.path.join(ROOT, "configs/synthetic-small.toml")) as f:
        text = f.read()
    for old, new in [('arch = "resnet18"', f'arch = "{arch}"'), ("size = 64", f"size = {size_px}"), ("epochs = 24", "epochs = 1"),
                     ('device = "auto"', 'device = "cpu"')]:
        assert old in text, old
        text = text.replace(old, new)
    path = os.path.join(out, f"{arch}-{size_px}.toml")
    with open(path, "w") as f:
        f.write(text)
    return path


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default="/tmp/skelfuse-deploy-bench")
    ap.add_argument("--runs", type=int, default=5)
    a = ap.parse_args()
    for b, torch in [(DEFAULT, True), (DEPLOY, False)]:
        if not os.path.exists(b) or links_libtorch(b) != torch:
            sys.exit(f"{b}: not the {'default' if torch else 'deploy'} build; build both first (see this script's usage)")
    ort_lib = os.path.realpath(os.environ.get("ORT_DYLIB_PATH", ""))
    if not os.path.isfile(ort_lib):
        sys.exit("ORT_DYLIB_PATH names no ONNX Runtime library: run under scripts/dev")
    venv = sys.prefix
    torch_pkg = next(os.path.join(d, "torch") for d in sys.path if os.path.isdir(os.path.join(d, "torch", "lib")))
    os.makedirs(a.out, exist_ok=True)
    data = os.path.join(a.out, "data")
    if not os.path.exists(os.path.join(data, "manifest.json")):
        run([DEFAULT, "synth", "--out", data, "--persons", "4", "--clips-per-class", "2", "--recordings-per-person", "0", "--seed", "1"])
    bins = lambda b: [b]
    result = {"cpu": cpu_model(), "cores": os.cpu_count(), "runs": a.runs, "ort_library": os.path.basename(ort_lib), "setups": []}
    for arch, px, windows in SETUPS:
        r = os.path.join(a.out, f"run-{arch}-{px}")
        if not os.path.exists(os.path.join(r, "model.onnx")):
            shutil.rmtree(r, ignore_errors=True)
            run([DEFAULT, "train", "--config", config(a.out, arch, px), "--data", data, "--out", r, "--quiet"])
            run([DEFAULT, "export", "--run", r, "--format", "onnx"])
        # What the deploy build reads of a run: its copy on the target holds only these.
        deployed = os.path.join(a.out, f"deployed-{arch}-{px}")
        shutil.rmtree(deployed, ignore_errors=True)
        os.makedirs(deployed)
        for f in ["config.toml", "normalization.json", "model.onnx"]:
            shutil.copy(os.path.join(r, f), deployed)
        run_files = [os.path.join(r, f) for f in ["config.toml", "normalization.json", "best.safetensors"]]
        footprint = {
            "deploy": {"binaries": size(bins(DEPLOY)), "onnxruntime": size([ort_lib]), "run": size([deployed])},
            "default": {"binaries": size(bins(DEFAULT)), "venv": size([venv]), "torch_package": size([torch_pkg]), "run": size(run_files)},
        }
        for k in footprint:
            footprint[k]["total"] = sum(v for n, v in footprint[k].items() if n != "torch_package")
        # Start-up to the first label.
        starts = {
            "default, libtorch": [DEFAULT, "predict", "--run", r, "--model-runtime", "torch"],
            "default, ONNX Runtime": [DEFAULT, "predict", "--run", r, "--model-runtime", "ort"],
            "deploy, ONNX Runtime": [DEPLOY, "predict", "--run", deployed],
        }
        startup = {k: [] for k in starts}
        for _ in range(a.runs):
            for k, cmd in starts.items():
                t0 = time.perf_counter()
                run(cmd + ["--data", data, "--clip", "#0", "--json"])
                startup[k].append(time.perf_counter() - t0)
        # Per-window latency at batch 1.
        models = {
            "default, libtorch": [DEFAULT, "bench-model", "--run", r, "--model-runtime", "torch"],
            "default, ONNX Runtime": [DEFAULT, "bench-model", "--run", r, "--model-runtime", "ort"],
            "deploy, ONNX Runtime": [DEPLOY, "bench-model", "--run", deployed],
            "default, tract": [DEFAULT, "bench-model", "--run", r, "--model-runtime", "tract"],
        }
        rounds = {k: [] for k in models}
        for _ in range(2):
            for k, cmd in models.items():
                rounds[k].append(json.loads(run(cmd + ["--windows", str(windows)])))
        latency = {
            k: {"runtime": v[0]["runtime"], "median_ms": statistics.median(x["median_ms"] for x in v), "p90_ms": max(x["p90_ms"] for x in v),
                "load_s": statistics.median(x["load_s"] for x in v), "windows": sum(x["windows"] for x in v)}
            for k, v in rounds.items()
        }
        result["setups"].append({
            "arch": arch, "size": px, "fusion": "stacked-s4", "inputs": rounds["default, libtorch"][0]["inputs"],
            "footprint_bytes": footprint, "startup_s": {k: statistics.median(v) for k, v in startup.items()},
            "startup_all_s": startup, "latency": latency,
        })
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
