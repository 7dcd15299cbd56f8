"""Per-window streaming latency: skelfuse against PyTorch eager on the same model and input.

    scripts/dev python bench/stream_latency.py [--windows 30] [--rounds 2] [--bin target/release/skelfuse]

For each configuration, in alternating rounds: `skelfuse bench-stream` times encode + forward
(batch 1) + softmax per window of a freshly initialized model on synthetic data and saves that
model and its last input; PyTorch eager then loads the same weights into torchvision's / timm's
model and times forward + softmax on the same input (no encoder on that side). Prints a
Markdown table of medians over the rounds. Needs torch, torchvision, timm, safetensors
(scripts/torch-env.sh installs them).
"""
import argparse
import json
import os
import statistics
import subprocess
import tempfile
import time

import timm
import torch
import torchvision
from safetensors.torch import load_file

CONFIGS = [
    # arch, size, fusion, range
    ("resnet50", 224, "body", "byte"),
    ("swinv2_t", 256, "body", "unit"),
    ("resnet18", 64, "stacked-s4", "byte"),
    ("resnet18", 64, "body", "byte"),
]


def torch_model(arch, classes):
    if arch == "resnet50":
        return torchvision.models.resnet50(num_classes=classes)
    if arch == "resnet18":
        return torchvision.models.resnet18(num_classes=classes)
    return timm.create_model("swinv2_tiny_window8_256", pretrained=False, num_classes=classes)


def torch_latency(arch, prefix, windows):
    sd = load_file(prefix + ".weights.safetensors")
    x = load_file(prefix + ".input.safetensors")["input"]
    classes = sd["head.fc.weight" if arch == "swinv2_t" else "fc.weight"].shape[0]
    m = torch_model(arch, classes)
    missing, unexpected = m.load_state_dict(sd, strict=False)
    assert all(k.endswith("num_batches_tracked") or "relative" in k for k in missing), missing
    assert not unexpected, unexpected
    m.eval()
    if arch == "swinv2_t" and x.shape[2] % 256:
        x = torch.nn.functional.pad(x, (0, 0, 0, 256 - x.shape[2] % 256))
    times = []
    with torch.no_grad():
        for k in range(windows + 1):
            t0 = time.perf_counter()
            p = m(x).softmax(-1)
            float(p[0, 0])
            if k:
                times.append((time.perf_counter() - t0) * 1e3)
    times.sort()
    return {"p50_ms": times[len(times) // 2], "p99_ms": times[min(len(times) - 1, round((len(times) - 1) * 0.99))], "windows_per_s": 1e3 / statistics.mean(times)}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--windows", type=int, default=30)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--bin", default="target/release/skelfuse")
    ap.add_argument("--json", help="also write every measurement here (BENCHMARKS.md keeps it in bench/results/)")
    a = ap.parse_args()
    tmp = tempfile.mkdtemp()
    rows = []
    raw = []
    for arch, size, fusion, rng in CONFIGS:
        ours, ref = [], []
        raw.append({"arch": arch, "size": size, "fusion": fusion, "range": rng, "skelfuse": ours, "pytorch": ref})
        for r in range(a.rounds):
            prefix = os.path.join(tmp, f"{arch}-{size}-{fusion}")
            out = subprocess.run([a.bin, "bench-stream", "--arch", arch, "--size", str(size), "--fusion", fusion, "--range", rng,
                                  "--windows", str(a.windows), "--save", prefix], check=True, capture_output=True, text=True).stdout
            ours.append(json.loads(out))
            ref.append(torch_latency(arch, prefix, a.windows))
        med = lambda xs, k: statistics.median(x[k] for x in xs)
        rows.append((arch, size, fusion, med(ours, "p50_ms"), med(ours, "p99_ms"), med(ours, "windows_per_s"), med(ours, "encode_p50_ms"),
                     med(ref, "p50_ms"), med(ref, "p99_ms"), med(ref, "windows_per_s")))
    if a.json:
        meta = {"torch": torch.__version__, "threads": torch.get_num_threads(), "cpus": os.cpu_count(), "windows": a.windows, "rounds": a.rounds}
        with open(a.json, "w") as f:
            json.dump({"meta": meta, "configs": raw}, f, indent=1)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} threads, {os.cpu_count()} CPUs, {a.windows} windows x {a.rounds} rounds (medians)")
    print()
    print("| model | input | fusion | skelfuse p50 ms | p99 ms | windows/s | of which encode p50 ms | PyTorch eager p50 ms | p99 ms | windows/s | skelfuse / PyTorch windows/s |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for arch, size, fusion, p50, p99, wps, enc, rp50, rp99, rwps in rows:
        print(f"| {arch} | {size} | {fusion} | {p50:.1f} | {p99:.1f} | {wps:.1f} | {enc:.2f} | {rp50:.1f} | {rp99:.1f} | {rwps:.1f} | {wps / rwps:.2f} |")


if __name__ == "__main__":
    main()
