"""What the live view costs live recognition: `stream --video FILE --realtime` (the video played
at its 30 frames/s as a camera delivers it; holistic estimation; windows of 16 every 8; a tiny
ResNet-18 run trained on BISINDO7's MediaPipe keypoints) at 640 x 480 and 1280 x 720, each
without `--http`, with `--http` and no page open, and with a headless Chromium on the page for
the whole run (started before the stream, without the privilege to raise its own priority, as
a user's browser runs), in alternating rounds on the same machine. Reports per setting the frames
estimated and dropped, the median and 90th percentile latency from a window's last frame
decoded to its label, and the median stage times the lines carry. Prints one JSON object
(bench/results/live_view.json).

    python3 bench/live_view.py [--bin target/release/skelfuse] [--out /tmp/live-view]
        [--seconds 20] [--rounds 2] [--chromium /usr/bin/chromium]

The videos are made with ffmpeg from the photo scripts/hand-models.sh fetches (the ultralytics
`bus.jpg`), moving across a grey frame of the size.
"""
import argparse
import json
import os
import socket
import statistics
import subprocess
import time

from common import run, free_port

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PHOTO = os.path.expanduser("~/.cache/skelfuse/hand-models/photos/bus.png")
SIZES = [(640, 480), (1280, 720)]
MODES = ["without --http", "--http, no page", "--http, page open"]


def video(out, w, h, seconds):
    path = os.path.join(out, f"street-{w}x{h}-{seconds}s.mp4")
    if not os.path.exists(path):
        run(["ffmpeg", "-loglevel", "error", "-y", "-f", "lavfi", "-i", f"color=c=gray:s={w}x{h}:r=30:d={seconds}",
             "-loop", "1", "-i", PHOTO, "-filter_complex", f"[1]scale=-2:{h}[p];[0][p]overlay=x='{w // 8}+20*t':y=0:shortest=1",
             "-c:v", "libx264", "-pix_fmt", "yuv420p", "-r", "30", path])
    return path


def http(port, method, path):
    """One request to Chromium's DevTools HTTP endpoint (it keeps the connection open: the body
    is read by its Content-Length)."""
    with socket.create_connection(("127.0.0.1", port), timeout=10) as c:
        c.sendall(f"{method} {path} HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\n\r\n".encode())
        f = c.makefile("rb")
        head, length = [], 0
        while True:
            line = f.readline().decode()
            if not line.strip():
                break
            head.append(line)
            if line.lower().startswith("content-length:"):
                length = int(line.split(":")[1])
        return "".join(head) + f.read(length).decode()


def browser(a, tag):
    """A headless Chromium on about:blank, started before the stream and settled, without the
    privilege to raise its priority (as root Chromium renices its compositor to -8; a user's
    browser cannot). Returns the process and its DevTools port."""
    port = free_port()
    p = subprocess.Popen(["setpriv", "--inh-caps=-sys_nice", "--bounding-set=-sys_nice", a.chromium, "--headless", "--no-sandbox",
                          "--disable-gpu", "--no-first-run", "--disable-background-networking", "--disable-component-update",
                          "--disable-sync", "--window-size=1280,800", f"--remote-debugging-port={port}",
                          f"--user-data-dir={os.path.join(a.out, tag + '-profile')}", "about:blank"],
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    t0 = time.time()
    while True:
        try:
            if "Browser" in http(port, "GET", "/json/version"):
                break
        except OSError:
            pass
        assert time.time() - t0 < 60, "chromium's DevTools endpoint did not answer"
        time.sleep(0.1)
    time.sleep(2)
    return p, port


def play(a, run_dir, path, mode, tag):
    addr = f"127.0.0.1:{free_port()}"
    cmd = [a.bin, "stream", "--run", run_dir, "--video", path, "--realtime", "--window", 16, "--stride", 8]
    if mode != MODES[0]:
        cmd += ["--http", addr]
    err_path = os.path.join(a.out, f"{tag}.err")
    chrome = browser(a, tag) if mode == MODES[2] else None
    with open(err_path, "w") as err:
        p = subprocess.Popen(list(map(str, cmd)), stdout=subprocess.PIPE, stderr=err, text=True)
        if chrome:
            t0 = time.time()
            while "live view on" not in open(err_path).read():
                assert time.time() - t0 < 60 and p.poll() is None, open(err_path).read()
                time.sleep(0.01)
            assert "200 OK" in http(chrome[1], "PUT", f"/json/new?http://{addr}/")
        out = p.stdout.read()
        rc = p.wait()
        if chrome:
            chrome[0].kill()
            chrome[0].wait()
    said = open(err_path).read()
    assert rc == 0, said
    lines = [json.loads(l) for l in out.splitlines() if l.strip()]
    lines = [l for l in lines if "latency_ms" in l]
    last = said.split("frames estimated, ")
    estimated = int(last[-2].split()[-1])
    dropped = int(last[-1].split()[0])
    lat = sorted(l["latency_ms"] for l in lines)
    stages = {}
    for k in lines[-1]["stages_ms"]:
        vals = [l["stages_ms"][k] for l in lines if l["stages_ms"].get(k) is not None]
        stages[k] = statistics.median(vals) if vals else None
    return {"frames": estimated + dropped, "estimated": estimated, "dropped": dropped, "predictions": len(lines),
            "predictions_after_a_view": sum(1 for l in lines if l["stages_ms"].get("view") is not None),
            "latency_ms_median": statistics.median(lat), "latency_ms_p90": lat[int(0.9 * (len(lat) - 1))], "stages_ms_median": stages}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--bin", default=os.path.join(ROOT, "target", "release", "skelfuse"))
    ap.add_argument("--out", default="/tmp/live-view")
    ap.add_argument("--seconds", type=int, default=20)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--chromium", default="/usr/bin/chromium")
    ap.add_argument("--bisindo", default=os.path.join(ROOT, "..", "shared", "data", "bisindo7", "MP_Data"))
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    commands = []
    data, run_dir = os.path.join(a.out, "bisindo7"), os.path.join(a.out, "run")
    if not os.path.exists(os.path.join(run_dir, "results.json")):
        run([a.bin, "import", "mediapipe-npy", "--input", a.bisindo, "--out", data, "--force"])
        cfg = open(os.path.join(ROOT, "configs", "synthetic-small.toml")).read()
        cfg = cfg.replace('dir = "out/demo/dataset"', 'dir = "out/demo/dataset"\nselect = "body2d+hands2d"').replace("size = 64", "size = 32")
        cfg = cfg.replace("epochs = 24", "epochs = 1").replace('device = "auto"', 'device = "cpu"')
        cfg_path = os.path.join(a.out, "tiny.toml")
        open(cfg_path, "w").write(cfg)
        run([a.bin, "train", "--config", cfg_path, "--data", data, "--out", run_dir, "--quiet"])
    commands += [f"skelfuse import mediapipe-npy --input {a.bisindo} --out {data}",
                 f"skelfuse train --config {a.out}/tiny.toml (configs/synthetic-small.toml, size 32, 1 epoch, body2d+hands2d) --data {data} --out {run_dir}"]
    results = {}
    for w, h in SIZES:
        path = video(a.out, w, h, a.seconds)
        commands.append(f"ffmpeg (see the script): {a.seconds} s of {w} x {h} at 30 frames/s")
        per_mode = {m: [] for m in MODES}
        for r in range(a.rounds):
            for i, mode in enumerate(MODES):
                per_mode[mode].append(play(a, run_dir, path, mode, f"{w}x{h}-{i}-{r}"))
        results[f"{w}x{h}"] = per_mode
        commands.append(f"skelfuse stream --run {run_dir} --video {path} --realtime --window 16 --stride 8 [--http ADDR] [+ setpriv chromium --headless, the page opened through DevTools]")
    print(json.dumps({"script": "bench/live_view.py", "commands": commands, "seconds": a.seconds, "rounds": a.rounds,
                      "cpus": os.cpu_count(), "results": results}, indent=1))


if __name__ == "__main__":
    main()
