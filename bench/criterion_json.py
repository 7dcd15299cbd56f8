#!/usr/bin/env python3
"""Collects criterion's raw estimates under a group folder (target/criterion/GROUP) into one
JSON object on stdout: per benchmark (criterion's full id), the mean, median and standard
deviation in milliseconds with the mean's 95 % confidence interval, plus the machine's CPU.
  python3 bench/criterion_json.py target/criterion/hands_stages > bench/results/hands_stages.json
"""
import json
import os
import sys

from common import cpu_model


def main():
    if len(sys.argv) != 2:
        sys.exit(__doc__)
    root = sys.argv[1]
    out = {}
    for d, _, files in os.walk(root):
        if os.path.basename(d) != "new" or "benchmark.json" not in files:
            continue
        with open(os.path.join(d, "benchmark.json")) as f:
            meta = json.load(f)
        with open(os.path.join(d, "estimates.json")) as f:
            est = json.load(f)
        ms = lambda e: e["point_estimate"] / 1e6
        ci = est["mean"]["confidence_interval"]
        out[meta["full_id"]] = {"mean_ms": ms(est["mean"]), "median_ms": ms(est["median"]), "std_dev_ms": ms(est["std_dev"]),
                                "mean_ci95_ms": [ci["lower_bound"] / 1e6, ci["upper_bound"] / 1e6]}
    if not out:
        sys.exit(f"no criterion results under {root}")
    json.dump({"cpu": cpu_model(), "cores": os.cpu_count(), "benchmarks": dict(sorted(out.items()))}, sys.stdout, indent=1)
    print()


if __name__ == "__main__":
    main()
