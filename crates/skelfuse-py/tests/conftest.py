"""Shared fixtures: the skelfuse binary the Python results are compared with, the shared real
recordings, the synthetic dataset. Outside CI a missing dependency skips its tests with a
message; under CI (CI=true) it fails them: a green CI means every test ran."""

import os
import subprocess
from pathlib import Path

import json

import numpy as np
import pytest

import skelfuse

REPO = Path(__file__).resolve().parents[3]
SHARED = Path(os.environ.get("SKELFUSE_SHARED_DATA", REPO.parent / "shared" / "data"))


def need(ok: bool, what: str) -> None:
    """Skips (outside CI) or fails (CI=true) the calling test where `ok` is false."""
    if ok:
        return
    if os.environ.get("CI") == "true":
        pytest.fail(f"missing under CI: {what}")
    pytest.skip(f"missing: {what}")


@pytest.fixture(scope="session")
def cli():
    """Runs the skelfuse command line (SKELFUSE_BIN, default target/release/skelfuse);
    returns its stdout, failing the test with stderr where it fails."""
    exe = Path(os.environ.get("SKELFUSE_BIN", REPO / "target" / "release" / "skelfuse"))
    need(exe.exists(), f"the skelfuse binary {exe} (cargo build --release -p skelfuse)")

    def run(*args, ok=True):
        r = subprocess.run([str(exe), *map(str, args)], capture_output=True, text=True)
        if ok and r.returncode != 0:
            pytest.fail(f"skelfuse {' '.join(map(str, args))} failed ({r.returncode}):\n{r.stderr}")
        return r

    return run


@pytest.fixture(scope="session")
def synth_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("synth") / "ds"
    skelfuse.synth(out, seed=3, persons=6, clips_per_class=2)
    return out


@pytest.fixture(scope="session")
def shared():
    """The shared real recordings folder."""
    need(SHARED.is_dir(), f"the shared recordings in {SHARED}")
    return SHARED


@pytest.fixture(scope="session")
def bisindo7(shared, tmp_path_factory):
    """BISINDO7 (2D body + 2D hands) imported through Python."""
    out = tmp_path_factory.mktemp("bisindo7") / "ds"
    skelfuse.import_dataset("mediapipe-npy", shared / "bisindo7" / "MP_Data", out)
    return out


@pytest.fixture(scope="session")
def msr(shared, tmp_path_factory):
    """MSR Action3D (3D body) imported through Python."""
    out = tmp_path_factory.mktemp("msr") / "ds"
    skelfuse.import_dataset("msr-action3d", shared / "msr_action3d" / "real_world_coordinates", out, skip_bad=True)
    return out


def same_dataset(a: Path, b: Path, every: int = 1) -> None:
    """Asserts that two dataset folders hold the same dataset: equal manifests (shard file
    names aside: they are unique per write) and equal stored views of every `every`-th clip."""
    ma = json.loads((a / "manifest.json").read_text())
    mb = json.loads((b / "manifest.json").read_text())
    assert len(ma.pop("shards")) == len(mb.pop("shards"))
    assert len(ma.pop("recording_shards", [])) == len(mb.pop("recording_shards", []))
    assert ma == mb
    da, db = skelfuse.Dataset(a), skelfuse.Dataset(b)
    for r in range(len(da.recordings)):
        ra, rb = da.recording(r), db.recording(r)
        assert set(ra) == set(rb) and all(np.array_equal(ra[k].positions, rb[k].positions) for k in ra), r
    for i in range(0, len(da), every):
        va, vb = da.clip(i), db.clip(i)
        assert set(va) == set(vb), i
        for k in va:
            assert va[k].layout == vb[k].layout, (i, k)
            assert np.array_equal(va[k].positions, vb[k].positions), (i, k)
            assert np.array_equal(va[k].confidence, vb[k].confidence), (i, k)
