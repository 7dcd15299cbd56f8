"""PoseEstimator and HolisticEstimator give what `skelfuse pose` and `skelfuse holistic` give,
and MediaPipe's poses: on the pose parity test's images (crates/skelfuse-hands/tests/fixtures/
pose_golden.json, made by MediaPipe 0.10.21 from the real photos), in static image mode and in
video mode, from arrays, files and a folder of frames."""

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest

import skelfuse
from conftest import REPO, need

GOLDEN = json.loads((REPO / "crates" / "skelfuse-hands" / "tests" / "fixtures" / "pose_golden.json").read_text())
BIN = REPO / "target" / "release" / "skelfuse"


@pytest.fixture(scope="module")
def frames(tmp_path_factory):
    """The golden video's first 12 frames (400 x 600 windows of bus.png) as PNG files."""
    models = Path(skelfuse._skelfuse.default_models_dir())
    need((models / "pose_landmark_full.onnx").exists() and (models / "photos" / "bus.png").exists(), f"pose models and photos in {models} (scripts/hand-models.sh)")
    from torchvision.io import decode_png, read_file, write_png

    bus = decode_png(read_file(str(models / "photos" / "bus.png")))
    out = tmp_path_factory.mktemp("pose-frames")
    for k, f in enumerate(GOLDEN["video"]["smoothed"][:12]):
        _, x, y, w, h = f["ops"][0]
        write_png(bus[:, y : y + h, x : x + w].contiguous(), str(out / f"frame_{k:03d}.png"))
    return out


def rgb(path):
    from torchvision.io import decode_png, read_file

    return decode_png(read_file(str(path))).permute(1, 2, 0).contiguous().numpy()


def test_a_pose_in_one_image_is_mediapipes(frames):
    est = skelfuse.PoseEstimator()
    f = est.estimate(frames / "frame_000.png")
    want = np.asarray(GOLDEN["video"]["smoothed"][0]["pose"]["landmarks"])
    got = np.asarray(f["pose"]["landmarks"])
    assert got.shape == (33, 5) and np.asarray(f["pose"]["world"]).shape == (33, 3)
    visible = want[:, 3] > 0.5
    assert np.abs(got[visible, :2] - want[visible, :2]).max() < 1.0
    # An array gives the same as its file; a grey image has no pose.
    assert est.estimate(rgb(frames / "frame_000.png"))["pose"] == f["pose"]
    assert est.estimate(np.full((240, 320, 3), 128, np.uint8))["pose"] is None


def test_video_mode_equals_the_command(frames, tmp_path):
    need(BIN.exists(), f"the skelfuse binary at {BIN} (cargo build --release)")
    for cls, command in [(skelfuse.PoseEstimator, "pose"), (skelfuse.HolisticEstimator, "holistic")]:
        est = cls()
        got = est.estimate_video(frames)
        assert [f["frame"] for f in got] == [f"frame_{k:03d}.png" for k in range(12)]
        out = tmp_path / f"{command}.jsonl"
        subprocess.run([str(BIN), command, "--frames", str(frames), "--out", str(out), "--quiet"], check=True, capture_output=True)
        want = [json.loads(line) for line in out.read_text().splitlines()]
        assert got == want, command
        if command == "holistic":
            assert all("hands" in f for f in got)
            # From arrays: the same poses and hands (frames unnamed).
            arrays = est.estimate_video([rgb(p) for p in sorted(frames.iterdir())])
            assert [(f["pose"], f["hands"]) for f in arrays] == [(f["pose"], f["hands"]) for f in got]


def test_bad_input_is_refused(tmp_path):
    need((Path(skelfuse._skelfuse.default_models_dir()) / "pose_landmark_full.onnx").exists(), "pose models (scripts/hand-models.sh)")
    est = skelfuse.PoseEstimator()
    with pytest.raises(ValueError):
        est.estimate(np.zeros((10, 10), np.uint8))
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not a png")
    with pytest.raises(skelfuse.HandsError, match="bad.png"):
        est.estimate(bad)
    with pytest.raises(skelfuse.HandsError, match="no such folder or video"):
        est.estimate_video(tmp_path / "missing")
    with pytest.raises(ValueError, match="min_detection_confidence"):
        skelfuse.PoseEstimator(min_detection_confidence=2.0)


@pytest.fixture(scope="module")
def tiny_run(bisindo7, tmp_path_factory):
    """A run trained here (one epoch) on BISINDO7's MediaPipe keypoints: body and hands 2D."""
    need(BIN.exists(), f"the skelfuse binary at {BIN} (cargo build --release)")
    tmp = tmp_path_factory.mktemp("tiny-run")
    cfg = (REPO / "configs" / "synthetic-small.toml").read_text()
    cfg = cfg.replace('dir = "out/demo/dataset"', 'dir = "out/demo/dataset"\nselect = "body2d+hands2d"')
    cfg = cfg.replace("size = 64", "size = 32").replace("epochs = 24", "epochs = 1").replace('device = "auto"', 'device = "cpu"')
    (tmp / "tiny.toml").write_text(cfg)
    run = tmp / "run"
    subprocess.run([str(BIN), "train", "--config", str(tmp / "tiny.toml"), "--data", str(bisindo7), "--out", str(run), "--quiet"], check=True, capture_output=True)
    return run


def test_recognize_yields_the_windows_of_the_command(frames, tiny_run, tmp_path):
    """skelfuse.recognize on a run trained on BISINDO7 (MediaPipe keypoints) gives the lines
    of `skelfuse recognize`, window by window; its errors name what is wrong."""
    run = tiny_run
    got = list(skelfuse.recognize(run, frames=frames, window=8, stride=2, binary=BIN))
    out = subprocess.run([str(BIN), "recognize", "--run", str(run), "--frames", str(frames), "--window", "8", "--stride", "2", "--quiet"],
                         check=True, capture_output=True, text=True).stdout
    want = [json.loads(line) for line in out.splitlines()]
    # 12 frames, windows of 8 every 2: frames 0-7, 2-9, 4-11.
    assert got == want and [w["first_frame"] for w in got] == [0, 2, 4]
    assert got[0]["frames"] == ["frame_000.png", "frame_007.png"] and len(got[0]["top"]) == 3
    with pytest.raises(skelfuse.SkelfuseError, match="no such video file"):
        list(skelfuse.recognize(run, tmp_path / "missing.mp4", binary=BIN))
    with pytest.raises(ValueError):
        list(skelfuse.recognize(run, binary=BIN))


def assert_close_windows(got, want, tol=1e-4):
    assert [(w["first_frame"], w["last_frame"], w["frames"], w["time"]) for w in got] == [(w["first_frame"], w["last_frame"], w["frames"], w["time"]) for w in want]
    for g, w in zip(got, want):
        assert [c["class"] for c in g["top"]] == [c["class"] for c in w["top"]]
        assert max(abs(a["probability"] - b["probability"]) for a, b in zip(g["top"], w["top"])) <= tol


def test_an_exported_run_recognizes_in_process_as_the_command_on_libtorch(frames, tiny_run, tmp_path):
    """Recognizer runs the run's model.onnx in this process (ONNX Runtime, tract): the windows
    of `skelfuse recognize` on libtorch, from frames, pushed estimates and skeleton lines;
    skelfuse.recognize takes it for an exported run; a run without model.onnx is refused."""
    import shutil

    run = tmp_path / "run"
    shutil.copytree(tiny_run, run)
    with pytest.raises(skelfuse.SkelfuseError, match="not exported as ONNX"):
        skelfuse.Recognizer(run)
    subprocess.run([str(BIN), "export", "--run", str(run), "--format", "onnx"], check=True, capture_output=True)
    out = subprocess.run([str(BIN), "recognize", "--run", str(run), "--frames", str(frames), "--window", "8", "--stride", "2", "--model-runtime", "torch", "--quiet"],
                         check=True, capture_output=True, text=True).stdout
    want = [json.loads(line) for line in out.splitlines()]
    assert [w["first_frame"] for w in want] == [0, 2, 4]
    for runtime in ["ort", "tract"]:
        rec = skelfuse.Recognizer(run, window=8, stride=2, runtime=runtime)
        assert rec.runtime == runtime and rec.estimation == "holistic" and len(rec.classes) > 1
        assert_close_windows(list(rec.recognize(frames=frames)), want)
    # Estimates pushed one by one, and the same as skeleton lines.
    estimates = skelfuse.HolisticEstimator().estimate_video(frames)
    rec = skelfuse.Recognizer(run, window=8, stride=2)
    pushed = [w for w in (rec.push(e) for e in estimates) if w is not None]
    assert_close_windows(pushed, want)
    lines = tmp_path / "holistic.jsonl"
    lines.write_text("".join(json.dumps(e) + "\n" for e in estimates))
    assert_close_windows(list(rec.recognize(skeletons=lines)), want)
    # skelfuse.recognize: in process for an exported run (no binary named).
    assert_close_windows(list(skelfuse.recognize(run, frames=frames, window=8, stride=2)), want)
    with pytest.raises(ValueError, match="not a pose or holistic frame"):
        rec.push("{}")
    with pytest.raises(skelfuse.SkelfuseError, match="no such video file"):
        list(rec.recognize(tmp_path / "missing.mp4"))
