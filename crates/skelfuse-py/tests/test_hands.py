"""HandEstimator equals `skelfuse hands` on the parity crops (the 300 x 300 crops of the real
photos that crates/skelfuse-hands/tests/fixtures/golden.json compares with MediaPipe), in
static mode and tracked as a video, from files and from arrays."""

import json
from pathlib import Path

import numpy as np
import pytest

import skelfuse
from conftest import REPO, need

GOLDEN = REPO / "crates" / "skelfuse-hands" / "tests" / "fixtures" / "golden.json"


@pytest.fixture(scope="module")
def crops(tmp_path_factory):
    """The parity crops as PNG files, in golden.json's order."""
    models = Path(skelfuse._skelfuse.default_models_dir())
    need((models / "palm_detection_full.onnx").exists() and (models / "photos" / "bus.png").exists(), f"hand models and photos in {models} (scripts/hand-models.sh)")
    from torchvision.io import decode_png, read_file, write_png
    import torch

    out = tmp_path_factory.mktemp("crops")
    photos = {}
    for k, case in enumerate(json.loads(GOLDEN.read_text())["crops"]):
        name = case["photo"]
        if name not in photos:
            photos[name] = decode_png(read_file(str(models / "photos" / name)))
        x, y, s = case["x"], case["y"], case["size"]
        write_png(photos[name][:, y : y + s, x : x + s].contiguous(), str(out / f"crop_{k:03d}.png"))
    return out


def rgb(path):
    from torchvision.io import decode_png, read_file

    return decode_png(read_file(str(path))).permute(1, 2, 0).contiguous().numpy()


def cli_lines(cli, frames, out, *extra):
    cli("hands", "--frames", frames, "--out", out, "--runtime", "tract", "--quiet", *extra)
    return [json.loads(line) for line in out.read_text().splitlines()]


def test_static_mode_equals_the_cli(cli, crops, tmp_path):
    want = cli_lines(cli, crops, tmp_path / "cli.jsonl", "--no-tracking", "--no-fill")
    est = skelfuse.HandEstimator(runtime="tract")
    assert est.runtime == "tract"
    files = sorted(crops.iterdir())
    assert len(want) == len(files)
    found = 0
    for f, w in zip(files, want):
        got = est.estimate(f)
        assert got.raw == w, f.name
        # The same image as an array gives the same hands (the frame name aside).
        arr = est.estimate(rgb(f))
        assert [h.landmarks.tolist() for h in arr.hands] == [h.landmarks.tolist() for h in got.hands], f.name
        assert [(h.side, h.score) for h in arr.hands] == [(h.side, h.score) for h in got.hands]
        found += len(got.hands)
        for h in got.hands:
            assert h.landmarks.shape == (21, 3) and h.world.shape == (21, 3) and h.side in ("left", "right")
    assert found >= 10


def test_video_mode_equals_the_cli(cli, crops, tmp_path):
    want = cli_lines(cli, crops, tmp_path / "cli.jsonl", "--tracking")
    est = skelfuse.HandEstimator(runtime="tract")
    got = est.estimate_video(crops)
    assert [g.raw for g in got] == want
    # Frames given as arrays track alike (frame names are empty there).
    arrays = est.estimate_video([rgb(f) for f in sorted(crops.iterdir())])
    for a, g in zip(arrays, got):
        assert [h.landmarks.tolist() for h in a.hands] == [h.landmarks.tolist() for h in g.hands]


def test_a_video_file_equals_the_cli(cli, crops, tmp_path):
    """A video file is streamed from ffmpeg and tracked as `skelfuse hands --frames VIDEO` does."""
    import shutil
    import subprocess

    need(shutil.which("ffmpeg") is not None, "ffmpeg (apt-get install ffmpeg)")
    video = tmp_path / "crops.mp4"
    subprocess.run(["ffmpeg", "-loglevel", "error", "-framerate", "10", "-i", str(crops / "crop_%03d.png"), "-c:v", "libx264", "-pix_fmt", "yuv420p", str(video)], check=True)
    want = cli_lines(cli, video, tmp_path / "cli.jsonl")
    est = skelfuse.HandEstimator(runtime="tract")
    got = est.estimate_video(video)
    assert len(got) == len(list(crops.iterdir()))
    assert [g.raw for g in got] == want
    assert got[0].frame == "frame_000001.png"
    with pytest.raises(skelfuse.HandsError, match=r"frame 4: no body wrists for it \(3 given\)"):
        est.estimate_video(video, body_wrists=[None] * 3)
    with pytest.raises(skelfuse.HandsError, match=f"{len(got)} frames but {len(got) + 1} body wrists"):
        est.estimate_video(video, body_wrists=[None] * (len(got) + 1))
    (tmp_path / "broken.mp4").write_bytes(b"not a video")
    with pytest.raises(skelfuse.HandsError, match="broken.mp4: frame 1: ffmpeg could not decode it"):
        est.estimate_video(tmp_path / "broken.mp4")


def test_body_wrists_guide_the_search(cli, crops, tmp_path):
    f = sorted(crops.iterdir())[0]
    est = skelfuse.HandEstimator(runtime="tract")
    free = est.estimate(f)
    need(len(free.hands) > 0, "a hand in the first parity crop")
    h = free.hands[0]
    wrist = tuple(float(v) for v in h.landmarks[0][:2])
    guided = est.estimate(f, body_wrists={h.side: wrist})
    assert guided.hand(h.side) is not None
    body = tmp_path / "body.jsonl"
    body.write_text(json.dumps({h.side: list(wrist)}) + "\n")
    one = tmp_path / "one"
    one.mkdir()
    (one / f.name).write_bytes(f.read_bytes())
    want = cli_lines(cli, one, tmp_path / "cli.jsonl", "--no-tracking", "--body", body)
    assert guided.raw == want[0]
    with pytest.raises(ValueError, match="unknown keys"):
        est.estimate(f, body_wrists={"nose": (1, 2)})


def test_errors(tmp_path):
    with pytest.raises(skelfuse.HandsError, match="hand-models.sh"):
        skelfuse.HandEstimator(models=tmp_path)
    est = None
    models = Path(skelfuse._skelfuse.default_models_dir())
    if (models / "palm_detection_full.onnx").exists():
        est = skelfuse.HandEstimator(runtime="tract")
        (tmp_path / "bad.png").write_bytes(b"not a png")
        with pytest.raises(skelfuse.HandsError, match="bad.png"):
            est.estimate(tmp_path / "bad.png")
        with pytest.raises(ValueError, match="uint8"):
            est.estimate(np.zeros((10, 10, 3), dtype=np.float32))
        with pytest.raises(skelfuse.HandsError, match="no such folder or video"):
            est.estimate_video(tmp_path / "nothing.mp4")
