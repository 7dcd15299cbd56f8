"""Encoding a training split from Python: skelfuse's `Dataset.encode_split` (Rust, GIL
released, 1 thread and all cores) against `bench/reference.py encode` (the NumPy / torch
encoding, clip by clip), in the same run on the same dataset directory.

    scripts/dev python bench/python_encode.py [--data DIR] [--size 224] [--fusions body,stacked-s4,multi3]
        [--select body3d+hands2d] [--repeats 3] [--out bench/results/python_encode.json]

Without --data it encodes the synthetic dataset (`skelfuse.synth`, seed 0) written to a
temporary folder. Needs the Python package (scripts/python-package.sh builds it into the venv).
Prints and writes JSON: per fusion, clips/s of each side (median of --repeats after a warm-up).
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile
import time

import skelfuse


def median_time(f, repeats):
    f()  # warm-up: page cache, allocator
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return sorted(times)[len(times) // 2]


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--data")
    p.add_argument("--size", type=int, default=224)
    p.add_argument("--fusions", default="body,stacked-s4,multi3")
    p.add_argument("--select", default="body3d+hands2d", help="the views (default body3d+hands2d: the reference does not place 3D hands into the body frame)")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--out")
    a = p.parse_args()
    tmp = None
    data = a.data
    if data is None:
        tmp = tempfile.TemporaryDirectory()
        data = os.path.join(tmp.name, "synth")
        skelfuse.synth(data, seed=0)
    ds = skelfuse.Dataset(data)
    n = len(ds.splits["train"])
    here = os.path.dirname(os.path.abspath(__file__))
    rows = []
    for fusion in a.fusions.split(","):
        row = {"fusion": fusion, "size": a.size, "select": a.select, "clips": n}
        for threads in (1, 0):
            t = median_time(lambda: ds.encode_split("train", fusion=fusion, size=a.size, select=a.select, threads=threads), a.repeats)
            row[f"skelfuse_threads_{threads or os.cpu_count()}_clips_per_s"] = n / t
        cmd = [sys.executable, os.path.join(here, "reference.py"), "encode", "--data", data, "--fusion", fusion, "--size", str(a.size), "--repeats", str(a.repeats), "--threads", "1"]
        if a.select:
            cmd += ["--select", a.select]
        ref = json.loads(subprocess.run(cmd, check=True, capture_output=True, text=True).stdout)
        row["reference_numpy_clips_per_s"] = ref["clips_per_s"]
        row["speedup_1_thread"] = row["skelfuse_threads_1_clips_per_s"] / ref["clips_per_s"]
        rows.append(row)
        print(json.dumps(row), flush=True)
    result = {"command": " ".join([os.path.relpath(sys.argv[0])] + sys.argv[1:]), "data": a.data or "skelfuse.synth(seed=0)", "cpus": os.cpu_count(), "rows": rows}
    if a.out:
        with open(a.out + ".tmp", "w") as f:
            json.dump(result, f, indent=1)
        os.replace(a.out + ".tmp", a.out)


if __name__ == "__main__":
    main()
