"""Speed of `skelfuse segment` over one hour of 30 frames/s skeletons: the synthetic recordings of
one test person (150 recordings, about 117,000 frames), ResNet-18 at size 64, windows of 48
frames every 4: with the 2D body alone (configs/synthetic-windows-body.toml at size 64: 64 x
64 images), offline; and with the 3D hands stacked in (configs/synthetic-windows.toml at size
64: 148 x 64 images), offline and online; and, in the same run, PyTorch's torchvision ResNet-18
forward on as many windows of the same shape in batches of the same size (the model part
alone, eval mode, no_grad, the same thread count). The model's weights do not matter for speed:
it is trained for one step on the default synthetic dataset. Prints one JSON object
(bench/results/segment_speed.json).

    python3 bench/segment_speed.py [--bin target/release/skelfuse] [--out /tmp/segment-speed]
        [--python ~/.cache/skelfuse/venv/bin/python]
"""
import argparse
import json
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

TORCH = r"""
import json, sys, time, torch, torchvision
n, c, h, w, batch, classes, threads = map(int, sys.argv[1:8])
torch.set_num_threads(threads)
m = torchvision.models.resnet18(num_classes=classes)
m.conv1 = torch.nn.Conv2d(c, 64, 7, 2, 3, bias=False)
m.eval()
x = torch.rand(batch, c, h, w) * 255
with torch.no_grad():
    m(x)
    t0 = time.perf_counter()
    done = 0
    while done < n:
        k = min(batch, n - done)
        m(x[:k]).softmax(-1)
        done += k
    print(json.dumps({"windows": n, "model_s": time.perf_counter() - t0, "torch": torch.__version__, "threads": threads}))
"""


def run(cmd, echo=True, **kw):
    if echo:
        print("+", " ".join(map(str, cmd)), file=sys.stderr)
    return subprocess.run(list(map(str, cmd)), check=True, capture_output=True, text=True, **kw).stdout


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default=os.path.join(ROOT, "target", "release", "skelfuse"))
    ap.add_argument("--out", default="/tmp/segment-speed")
    ap.add_argument("--python", default=os.path.expanduser("~/.cache/skelfuse/venv/bin/python"))
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    small, big = os.path.join(a.out, "small"), os.path.join(a.out, "hour")
    commands = []

    def sk(*args):
        commands.append("skelfuse " + " ".join(map(str, args)))
        return run([a.bin, *args])

    sk("synth", "--out", small, "--force")
    sk("synth", "--out", big, "--persons", 3, "--clips-per-class", 1, "--recordings-per-person", 150, "--force")
    out = {"script": "bench/segment_speed.py", "commands": commands, "settings": {}}
    settings = [
        ("body2d body 64", "synthetic-windows-body.toml", "body", "body2d", ["offline"]),
        ("body2d+hands3d stacked-s2 64", "synthetic-windows.toml", "stacked-s2", "body2d+hands3d", ["offline", "online"]),
    ]
    for name, config, fusion, select, modes in settings:
        cfg = open(os.path.join(ROOT, "configs", config)).read().replace("size = 32", "size = 64").replace('device = "auto"', 'device = "cpu"')
        assert "size = 64" in cfg
        tag = fusion + "64"
        cfg_path = os.path.join(a.out, f"{tag}.toml")
        open(cfg_path, "w").write(cfg)
        run_dir = os.path.join(a.out, f"run-{tag}")
        if not os.path.exists(os.path.join(run_dir, "results.json")):
            sk("train", "--config", cfg_path, "--data", small, "--out", run_dir, "--max-steps", 1, "--quiet")
        shape = json.loads(sk("encode", "--data", small, "--clip", "#0", "--fusion", fusion, "--size", 64, "--select", select, "--json"))["images"][0]
        entry = {"config": config, "image": shape, "modes": {}}
        for mode in modes:
            seg = os.path.join(a.out, f"seg-{tag}-{mode}")
            sk("segment", "--run", run_dir, "--data", big, "--out", seg, "--stride", 4, "--force", *(["--online"] if mode == "online" else []))
            m = json.load(open(os.path.join(seg, "metrics.json")))
            entry["modes"][mode] = {"frames": m["frames"], "hours": m["frames"] / m["settings"]["fps"] / 3600, **m["timing"]}
        n = entry["modes"]["offline"]["windows"]
        classes = len(json.load(open(os.path.join(run_dir, "results.json")))["classes"])
        entry["pytorch_model_only"] = json.loads(run([a.python, "-c", TORCH, n, shape["channels"], shape["height"], shape["width"], 64, classes, os.cpu_count()], echo=False))
        commands.append(f"{a.python} -c <torchvision ResNet-18 forward, see the script> {n} {shape['channels']} {shape['height']} {shape['width']} 64 {classes} {os.cpu_count()}")
        out["settings"][name] = entry
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
