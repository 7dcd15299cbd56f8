"""skelfuse against the PyTorch reference pipeline (bench/reference.py), side by side.

    scripts/dev cargo build --release -p skelfuse
    bench/setup.sh                                  # the reference's own venv (once)
    scripts/dev python3 bench/compare.py [--rounds 3] [--quick] [--only encode,input,step,epoch]

Every figure is measured in a separate process on each side, the two sides alternating (and
swapping who goes first) over --rounds rounds; the table shows medians over the rounds, the
ratio (how many times faster skelfuse is: reference time / skelfuse time, or skelfuse rate /
reference rate) and each side's peak resident memory (ru_maxrss of its process, so it includes
loading libtorch on both sides and the Python interpreter on the reference's).

Figures:
  (a) encode  clips/s encoding the synthetic training split at 224, per fusion variant
  (b) input   one epoch's input pipeline (load, encode, shuffle, batch; no model), stacked-s8 at
              224, batch 32; the reference with DataLoader num_workers 0 and 2
  (c) step    training step, ResNet50 at 224 and SwinV2-T at 256, batch 8 and 32 (--quick: 8)
  (d) epoch   `skelfuse train --epochs 1` (the demo's ResNet-18 at 64, stacked-s4, 3D body + 2D
              hands) against `reference.py train --epochs 1`: whole processes, start to exit
Needs only the standard library here; the reference runs in --python (default: bench/setup.sh's
venv, else $SKELFUSE_PYTHON).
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
HANDS = "body3d+hands2d"


def measured(cmd):
    """Runs cmd through a tiny Python helper that reports the child's ru_maxrss via wait4."""
    helper = (
        "import os,sys,json,time\n"
        "t=time.perf_counter()\n"
        "pid=os.fork()\n"
        "if pid==0:\n"
        "    os.execvp(sys.argv[1], sys.argv[1:])\n"
        "_,st,ru=os.wait4(pid,0)\n"
        "w=time.perf_counter()-t\n"
        "code=os.waitstatus_to_exitcode(st)\n"
        "sys.stderr.write(json.dumps({'rss_mb':ru.ru_maxrss/1024,'wall_s':w,'code':code})+'\\n')\n"
        "sys.exit(code)\n"
    )
    p = subprocess.run([sys.executable, "-c", helper] + cmd, capture_output=True)
    lines = p.stderr.decode().strip().splitlines()
    meta = json.loads(lines[-1]) if lines and lines[-1].startswith("{") else {}
    if p.returncode != 0:
        sys.exit(f"failed ({p.returncode}): {' '.join(cmd)}\n" + "\n".join(lines[-30:]))
    out = p.stdout.decode().strip().splitlines()
    return (json.loads(out[-1]) if out and out[-1].startswith("{") else {}), meta


def cases(a, data, work):
    b, py, ref = a.bin, a.python, os.path.join(ROOT, "bench", "reference.py")
    out = []
    if "encode" in a.only:
        for f in ["body", "naive", "stacked-s1", "stacked-s8", "multi2", "multi3"]:
            sel = "body3d" if f == "body" else HANDS
            common = ["--data", data, "--fusion", f, "--size", "224", "--select", sel, "--repeats", str(a.repeats)]
            out.append(([(f"(a) encode {f} @224, clips/s", "rate", "clips_per_s")], [b, "bench-pipeline", "--task", "encode"] + common, [py, ref, "encode"] + common))
    if "input" in a.only:
        common = ["--data", data, "--fusion", "stacked-s8", "--size", "224", "--select", HANDS, "--batch", "32", "--repeats", "1"]
        for w in [0, 2]:
            ours, theirs = [b, "bench-pipeline", "--task", "input"] + common, [py, ref, "input", "--workers", str(w)] + common
            figs = [
                (f"(b) input, first epoch (load, encode, batch), stacked-s8 @224 b32, s (reference workers={w})", "time", "seconds_median"),
                (f"(b) input, a later epoch, stacked-s8 @224 b32, s (reference workers={w})", "time", "later_epoch_s"),
            ]
            out.append((figs, ours, theirs))
    if "step" in a.only:
        for arch, size in [("resnet50", 224), ("swinv2_t", 256)]:
            for batch in [8] if a.quick else [8, 32]:
                common = ["--arch", arch, "--size", str(size), "--batch", str(batch), "--steps", str(a.steps)]
                out.append(([(f"(c) step {arch} @{size} b{batch}, s", "time", "step_s_median")], [b, "bench-step", "--device", "cpu"] + common, [py, ref, "step"] + common))
    if "epoch" in a.only:
        cfg = os.path.join(work, "epoch.toml")
        with open(os.path.join(ROOT, "configs", "synthetic-small.toml")) as f:
            text = f.read()
        with open(cfg, "w") as f:
            f.write(text.replace("[data]\n", f'[data]\nselect = "{HANDS}"\n', 1))
        run_dir = os.path.join(work, "epoch-run")
        ours = ["bash", "-c", f'rm -rf "{run_dir}" && exec "{b}" train --quiet --config "{cfg}" --data "{data}" --epochs 1 --device cpu --out "{run_dir}"']
        theirs = [py, ref, "train", "--data", data, "--arch", "resnet18", "--fusion", "stacked-s4", "--size", "64", "--batch", "16", "--select", HANDS, "--epochs", "1", "--max-lr", "0.001", "--out", os.path.join(work, "ref-run")]
        out.append(([("(d) whole epoch, ResNet-18 @64 stacked-s4 b16, s", "time", None)], ours, theirs))
    return out


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--bin", default=os.path.join(ROOT, "target", "release", "skelfuse"))
    venv = os.path.expanduser("~/.cache/skelfuse/bench-venv/bin/python")
    p.add_argument("--python", default=venv if os.path.exists(venv) else os.environ.get("SKELFUSE_PYTHON", "python3"))
    p.add_argument("--data", help="synthetic dataset directory (default: made with `skelfuse synth` under target/bench-data)")
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--repeats", type=int, default=3, help="passes inside one encode measurement")
    p.add_argument("--steps", type=int, default=3)
    p.add_argument("--quick", action="store_true", help="batch 8 only for the step figures")
    p.add_argument("--only", default="encode,input,step,epoch")
    p.add_argument("--json", help="also write every measurement here")
    a = p.parse_args()
    a.only = set(a.only.split(","))
    if not os.path.exists(a.bin):
        sys.exit(f"no skelfuse binary at {a.bin}: scripts/dev cargo build --release -p skelfuse")
    data = a.data or os.path.join(ROOT, "target", "bench-data")
    if not os.path.exists(os.path.join(data, "manifest.json")):
        print(f"generating the synthetic dataset in {data}", file=sys.stderr)
        subprocess.run([a.bin, "synth", "--out", data], check=True, stdout=subprocess.DEVNULL)
    version = subprocess.run([a.python, "-c", "import torch, timm, numpy; print(torch.__version__, timm.__version__, numpy.__version__)"], capture_output=True, text=True)
    print(f"reference: {a.python} (torch, timm, numpy {version.stdout.strip()}); skelfuse: {a.bin}", file=sys.stderr)
    results = []
    with tempfile.TemporaryDirectory() as work:
        todo = cases(a, data, work)
        figures = [f for figs, _, _ in todo for f in figs]
        samples = {name: {"ours": [], "theirs": [], "ours_mb": [], "theirs_mb": []} for name, _, _ in figures}
        for r in range(a.rounds):
            for figs, ours, theirs in todo:
                order = [("ours", ours), ("theirs", theirs)]
                if r % 2 == 1:
                    order.reverse()
                for side, cmd in order:
                    res, meta = measured(cmd)
                    for name, _, key in figs:
                        value = meta["wall_s"] if key is None else res[key]
                        samples[name][side].append(value)
                        samples[name][side + "_mb"].append(meta.get("rss_mb", float("nan")))
                        results.append({"figure": name, "side": side, "round": r, "value": value, "rss_mb": meta.get("rss_mb"), "result": res})
                        print(f"round {r + 1}/{a.rounds} {name} {side}: {value:.4g}", file=sys.stderr)
    print(f"\n{a.rounds} rounds, medians; ratio = how many times faster skelfuse is\n")
    print("| figure | skelfuse | PyTorch reference | ratio | skelfuse peak MB | reference peak MB |")
    print("|---|---|---|---|---|---|")
    for name, kind, _ in figures:
        s = samples[name]
        o, t = statistics.median(s["ours"]), statistics.median(s["theirs"])
        ratio = o / t if kind == "rate" else t / o
        print(f"| {name} | {o:.4g} | {t:.4g} | {ratio:.2f} | {statistics.median(s['ours_mb']):.0f} | {statistics.median(s['theirs_mb']):.0f} |")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(results, f, indent=1)


if __name__ == "__main__":
    main()
