"""Load on `skelfuse stream --listen`: many TCP clients at a fixed frame rate for a fixed time.

    scripts/dev python3 bench/stream_load.py [--clients 1 4 8] [--fps 30] [--seconds 20]
        [--bin target/release/skelfuse] [--json bench/results/stream_load.json]

Makes a small synthetic dataset and a one-epoch ResNet-18 body run (64 x 64) in a temporary
folder, then for each client count starts one server (loopback, --max-clients set to the count,
default drop policy), connects that many clients, each sending a replayed clip's frames
(timestamps rewritten to keep rising) at --fps and reading its predictions, for --seconds.
Reports per setting: frames/s received by the server, predictions/s, the server's own
`latency_ms` (window's last frame in -> prediction out) p50 / p99, windows dropped, and the
server's resident memory (VmRSS polled every 100 ms: steady at the start, peak over the run).
Standard library only.
"""
import argparse
import json
import os
import socket
import statistics
import subprocess
import sys
import tempfile
import threading
import time

from common import run, free_port


def rss_kb(pid):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return 0


def client(addr, frames, fps, seconds, out):
    c = socket.create_connection(addr, timeout=30)
    lat, drops, n = [], 0, 0
    done = threading.Event()

    def reader():
        nonlocal drops
        buf = b""
        c.settimeout(30)
        while True:
            try:
                chunk = c.recv(65536)
            except OSError:
                break
            if not chunk:
                break
            buf += chunk
            while b"\n" in buf:
                line, buf = buf.split(b"\n", 1)
                p = json.loads(line)
                if "latency_ms" in p:
                    lat.append(p["latency_ms"])
                    drops = max(drops, p["dropped"])
        done.set()

    t = threading.Thread(target=reader, daemon=True)
    t.start()
    t0 = time.monotonic()
    k = 0
    while time.monotonic() - t0 < seconds:
        f = dict(frames[k % len(frames)])
        f["timestamp"] = k / fps
        c.sendall((json.dumps(f) + "\n").encode())
        k += 1
        n += 1
        next_at = t0 + k / fps
        time.sleep(max(0.0, next_at - time.monotonic()))
    c.shutdown(socket.SHUT_WR)
    done.wait(60)
    out.append({"frames": n, "latency_ms": lat, "dropped": drops})


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--clients", type=int, nargs="+", default=[1, 4, 8])
    ap.add_argument("--fps", type=float, default=30.0)
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--window", type=int, default=48)
    ap.add_argument("--stride", type=int, default=8)
    ap.add_argument("--bin", default="target/release/skelfuse")
    ap.add_argument("--json")
    a = ap.parse_args()
    tmp = tempfile.mkdtemp(prefix="skelfuse-stream-load-")
    data, run_dir, cfg = os.path.join(tmp, "data"), os.path.join(tmp, "run"), os.path.join(tmp, "c.toml")
    run([a.bin, "synth", "--out", data, "--persons", "4", "--clips-per-class", "2"])
    text = open("configs/synthetic-small.toml").read().replace('fusion = "stacked-s4"', 'fusion = "body"').replace('device = "auto"', 'device = "cpu"').replace("epochs = 24", "epochs = 1")
    open(cfg, "w").write(text)
    run([a.bin, "train", "--config", cfg, "--data", data, "--out", run_dir, "--epochs", "1", "--quiet"])
    frames = [json.loads(l) for l in run([a.bin, "replay", "--data", data, "--clip", "#0", "--run", run_dir, "--fps", "0"]).splitlines()]
    rows = []
    for n in a.clients:
        port = free_port()
        server = subprocess.Popen(
            [a.bin, "stream", "--run", run_dir, "--window", str(a.window), "--stride", str(a.stride), "--listen", f"127.0.0.1:{port}", "--max-clients", str(n)],
            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        for _ in range(600):
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                time.sleep(0.1)
        time.sleep(0.5)
        steady = rss_kb(server.pid)
        peak = steady
        stop = threading.Event()

        def poll():
            nonlocal peak
            while not stop.is_set():
                peak = max(peak, rss_kb(server.pid))
                time.sleep(0.1)

        poller = threading.Thread(target=poll, daemon=True)
        poller.start()
        results = []
        threads = [threading.Thread(target=client, args=(("127.0.0.1", port), frames, a.fps, a.seconds, results)) for _ in range(n)]
        t0 = time.monotonic()
        for t in threads:
            t.start()
        for t in threads:
            t.join()
        wall = time.monotonic() - t0
        stop.set()
        poller.join()
        server.kill()
        server.wait()
        lat = sorted(x for r in results for x in r["latency_ms"])
        q = lambda p: lat[min(len(lat) - 1, int(p * len(lat)))] if lat else None
        row = {
            "clients": n, "fps_per_client": a.fps, "seconds": a.seconds, "window": a.window, "stride": a.stride,
            "frames_per_s": sum(r["frames"] for r in results) / wall,
            "predictions_per_s": len(lat) / wall,
            "latency_ms_p50": q(0.5), "latency_ms_p99": q(0.99),
            "dropped": sum(r["dropped"] for r in results),
            "rss_mb_steady": steady / 1024, "rss_mb_peak": peak / 1024,
        }
        rows.append(row)
        print(f"{n:3d} clients: {row['frames_per_s']:7.1f} frames/s, {row['predictions_per_s']:5.1f} predictions/s, "
              f"latency p50 {row['latency_ms_p50']:.1f} ms p99 {row['latency_ms_p99']:.1f} ms, dropped {row['dropped']}, "
              f"RSS {row['rss_mb_steady']:.0f} -> {row['rss_mb_peak']:.0f} MB", flush=True)
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"command": "scripts/dev python3 bench/stream_load.py " + " ".join(sys.argv[1:]), "rows": rows}, f, indent=2)


if __name__ == "__main__":
    main()
