#!/usr/bin/env python3
"""Turns the step times that `.ci/run` prints at its end into JSON.

    CI=true .ci/run 2>&1 | tee ci.log
    python3 bench/ci_times.py ci.log --note "fresh clone, empty caches" > bench/results/ci_times.json
"""
import argparse
import json
import os
import re
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from common import cpu_model  # noqa: E402

ap = argparse.ArgumentParser()
ap.add_argument("log")
ap.add_argument("--note", default="")
a = ap.parse_args()
lines = open(a.log, errors="replace").read().splitlines()
at = max(i for i, l in enumerate(lines) if l.strip() == "== step times (s)")
steps, total = [], None
for l in lines[at + 1 :]:
    m = re.match(r"\s+(\S+(?: \(bg\))?)\s+(\d+)(\s+FAILED \((\d+)\))?$", l)
    if m:
        steps.append({"step": m.group(1), "s": int(m.group(2)), "failed": bool(m.group(3))})
        continue
    m = re.match(r"\s+total (\d+)$", l)
    if m:
        total = int(m.group(1))
        break
json.dump({"note": a.note, "cpu": cpu_model(), "cores": os.cpu_count(), "steps": steps, "total_s": total}, sys.stdout, indent=1)
print()
