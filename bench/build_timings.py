#!/usr/bin/env python3
"""Summarizes a `cargo build --timings` report (target/cargo-timings/cargo-timing-*.html) as JSON:
the wall time, the compile time summed over units, and each crate's summed unit time (its
library, build script run and binaries), slowest first.

    cargo build --release --timings ...   (on a clean target folder)
    python3 bench/build_timings.py target/cargo-timings/cargo-timing.html \
        --command "cargo build ..." > bench/results/build_timings-NAME.json
"""
import argparse
import json
import os
import platform
import re
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from common import cpu_model  # noqa: E402

ap = argparse.ArgumentParser()
ap.add_argument("report")
ap.add_argument("--command", required=True, help="the cargo command that made the report")
ap.add_argument("--top", type=int, default=40)
a = ap.parse_args()
html = open(a.report).read()
units = json.loads(re.search(r"const UNIT_DATA = (\[.*?\]);\n", html, re.S).group(1))
per_crate = {}
for u in units:
    per_crate[u["name"]] = per_crate.get(u["name"], 0.0) + u["duration"]
wall = max(u["start"] + u["duration"] for u in units)
rows = sorted(per_crate.items(), key=lambda kv: -kv[1])
tract = sum(v for k, v in per_crate.items() if k.startswith("tract-"))
json.dump(
    {
        "command": a.command,
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "units": len(units),
        "wall_s": round(wall, 1),
        "unit_s_total": round(sum(per_crate.values()), 1),
        "tract_unit_s": round(tract, 1),
        "crates": [{"crate": k, "unit_s": round(v, 1)} for k, v in rows[: a.top]],
    },
    sys.stdout,
    indent=1,
)
print()
