"""Training step of the graph models: skelfuse (`skelfuse bench-step --arch A --layout L`)
against MMAction2 1.2's STGCN / STGCN++ / AAGCN with GCNHead in PyTorch, on the same random
input [batch, persons, frames, joints, 3], cross-entropy, Adam (lr 1e-4; PyTorch's
torch.optim.Adam, skelfuse's fused Adam), the two alternating in rounds in one run. Each side
reports each step (forward, backward, update) after one warm-up, their median (the upper one of
an even count, as skelfuse takes it) and its process's peak resident memory (ru_maxrss: the
interpreter and MMAction2's imports on that side). Each measurement is a fresh process.
Prints one JSON object (bench/results/gcn_step.json).

    scripts/dev python3 bench/gcn_step.py [--bin target/release/skelfuse] [--batch 16]
        [--frames 100] [--steps 5] [--rounds 2] [--preload LIB]

skelfuse's binary allocates with mimalloc (crates/skelfuse/src/alloc.rs); PyTorch uses glibc's
malloc. `--preload LIB` adds a third side: MMAction2 with LIB in LD_PRELOAD (e.g. gperftools'
/usr/lib/x86_64-linux-gnu/libtcmalloc_minimal.so.4, as PyTorch's CPU tuning guides suggest).

Needs the torch venv with mmaction2 (scripts/torch-env.sh installs it); the MMAction2 import is
the parity reference's (crates/skelfuse-nn/tests/fixtures/make_gcn_reference.py).
"""
import argparse
import json
import os
import platform
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "crates/skelfuse-nn/tests/fixtures"))

import torch  # noqa: E402
from make_gcn_reference import Recognizer, _import_mmaction, fused_layout  # noqa: E402

# (skelfuse arch, skelfuse layout args, MMAction2 layout, joints)
CASES = [
    ("stgcn", ["--layout", "coco_17"], "coco", 17),
    ("stgcn++", ["--layout", "coco_17"], "coco", 17),
    ("aagcn", ["--layout", "coco_17"], "coco", 17),
    ("stgcn++", ["--layout", "mediapipe_pose_33", "--hands", "mediapipe_hand_21"], "fused", 75),
]


def mmaction_step(arch, layout, joints, a):
    STGCN, AAGCN, GCNHead, _ = _import_mmaction()
    graph_cfg = dict(layout=fused_layout() if layout == "fused" else layout, mode="stgcn_spatial" if arch == "stgcn" else "spatial")
    torch.manual_seed(0)
    if arch == "stgcn":
        backbone = STGCN(graph_cfg=graph_cfg, in_channels=3)
    elif arch == "stgcn++":
        backbone = STGCN(graph_cfg=graph_cfg, in_channels=3, gcn_adaptive="init", gcn_with_res=True, tcn_type="mstcn")
    else:
        backbone = AAGCN(graph_cfg=graph_cfg, in_channels=3, num_person=a.persons)
    model = Recognizer(backbone, GCNHead(num_classes=10, in_channels=256))
    model.train()
    opt = torch.optim.Adam(model.parameters(), lr=1e-4)
    x = torch.randn(a.batch, a.persons, a.frames, joints, 3)
    y = torch.randint(10, (a.batch,))
    times = []
    for i in range(a.steps + 1):
        t0 = time.perf_counter()
        opt.zero_grad()
        loss = torch.nn.functional.cross_entropy(model(x), y)
        loss.backward()
        opt.step()
        loss.item()
        if i:
            times.append(time.perf_counter() - t0)
    import resource
    return {"step_s_median": sorted(times)[len(times) // 2], "step_s": times, "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def mmaction_process(arch, layout, joints, a, preload=None):
    """mmaction_step in a fresh Python process (with `preload` in LD_PRELOAD)."""
    env = dict(os.environ)
    if preload:
        env["LD_PRELOAD"] = preload
    out = subprocess.run(
        [sys.executable, os.path.abspath(__file__), "--one-mmaction", arch, layout, str(joints), "--batch", str(a.batch),
         "--frames", str(a.frames), "--persons", str(a.persons), "--steps", str(a.steps)],
        check=True, capture_output=True, text=True, env=env).stdout
    return json.loads(out.strip().splitlines()[-1])


def skelfuse_step(binary, arch, layout_args, a):
    out = subprocess.run(
        [binary, "bench-step", "--arch", arch, *layout_args, "--batch", str(a.batch), "--frames", str(a.frames),
         "--persons", str(a.persons), "--channels", "3", "--steps", str(a.steps), "--device", "cpu"],
        check=True, capture_output=True, text=True).stdout
    return json.loads(out.strip().splitlines()[-1])


def main():
    p = argparse.ArgumentParser()
    p.add_argument("--bin", default=os.path.join(ROOT, "target/release/skelfuse"))
    p.add_argument("--batch", type=int, default=16)
    p.add_argument("--frames", type=int, default=100)
    p.add_argument("--persons", type=int, default=2)
    p.add_argument("--steps", type=int, default=5)
    p.add_argument("--rounds", type=int, default=2)
    p.add_argument("--preload", help="also time MMAction2 with this library in LD_PRELOAD")
    p.add_argument("--one-mmaction", nargs=3, metavar=("ARCH", "LAYOUT", "JOINTS"), help=argparse.SUPPRESS)
    a = p.parse_args()
    if a.one_mmaction:
        arch, layout, joints = a.one_mmaction
        print(json.dumps(mmaction_step(arch, layout, int(joints), a)))
        return
    results = []
    allocator = None
    for arch, layout_args, layout, joints in CASES:
        row = {"arch": arch, "layout": layout, "joints": joints}
        for side in ["skelfuse", "mmaction2"] + (["mmaction2_preload"] if a.preload else []):
            row.update({f"{side}_step_s": [], f"{side}_steps": [], f"{side}_peak_rss_mb": []})
        for _ in range(a.rounds):
            t = skelfuse_step(a.bin, arch, layout_args, a)
            allocator = t.get("allocator")
            row["skelfuse_step_s"].append(t["step_s_median"])
            row["skelfuse_steps"].append(t["step_s"])
            row["skelfuse_peak_rss_mb"].append(t["peak_rss_mb"])
            row["skelfuse_adam_s"] = t["adam_s_median"]
            m = mmaction_process(arch, layout, joints, a)
            row["mmaction2_step_s"].append(m["step_s_median"])
            row["mmaction2_steps"].append(m["step_s"])
            row["mmaction2_peak_rss_mb"].append(m["peak_rss_mb"])
            line = [arch, layout, row["skelfuse_step_s"][-1], row["mmaction2_step_s"][-1]]
            if a.preload:
                m = mmaction_process(arch, layout, joints, a, a.preload)
                row["mmaction2_preload_step_s"].append(m["step_s_median"])
                row["mmaction2_preload_steps"].append(m["step_s"])
                row["mmaction2_preload_peak_rss_mb"].append(m["peak_rss_mb"])
                line.append(m["step_s_median"])
            print(*line, file=sys.stderr)
        results.append(row)
    print(json.dumps({
        "script": "bench/gcn_step.py",
        "command": " ".join(sys.argv),
        "batch": a.batch, "frames": a.frames, "persons": a.persons, "steps": a.steps, "rounds": a.rounds,
        "skelfuse_allocator": allocator, "mmaction2_allocator": "glibc malloc (PyTorch's default)", "preload": a.preload,
        "torch": torch.__version__, "torch_threads": torch.get_num_threads(),
        "cpu": platform.processor() or platform.machine(), "cpus": os.cpu_count(),
        "results": results,
    }, indent=1))


if __name__ == "__main__":
    main()
