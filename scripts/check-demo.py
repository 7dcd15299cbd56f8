#!/usr/bin/env python3
"""Checks the demo's claim from its OUT/summary.json: stacked fusion's mean test recall on the
finger-only classes exceeds body's by at least --min-gain. Exit status 1 (with the numbers)
otherwise.

    python3 scripts/check-demo.py out/demo/summary.json --min-gain 0.15
"""
import argparse
import json
import sys

ap = argparse.ArgumentParser()
ap.add_argument("summary")
ap.add_argument("--min-gain", type=float, default=0.15)
a = ap.parse_args()
runs = {r["fusion"].split("-")[0]: r for r in json.load(open(a.summary))["runs"]}
body, stacked = runs["body"], runs["stacked"]
for r in (body, stacked):
    if r["status"] != "ok" or r["finger_only_mean_recall"] is None:
        sys.exit(f"{r['run']}: status {r['status']}, finger-only recall {r['finger_only_mean_recall']}")
gain = stacked["finger_only_mean_recall"] - body["finger_only_mean_recall"]
print(f"finger-only mean recall: body {body['finger_only_mean_recall']:.3f}, {stacked['fusion']} {stacked['finger_only_mean_recall']:.3f} (gain {gain:+.3f}, needed {a.min_gain:+.3f})")
if gain < a.min_gain:
    sys.exit(1)
