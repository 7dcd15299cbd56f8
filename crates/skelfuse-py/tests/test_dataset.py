"""Datasets from Python: metadata as `skelfuse inspect` reports it, stored skeletons, synth."""

import json

import numpy as np
import pytest

import skelfuse
from conftest import same_dataset


def test_python_synth_writes_what_the_cli_writes(cli, synth_dir, tmp_path):
    out = tmp_path / "cli"
    cli("synth", "--out", out, "--seed", 3, "--persons", 6, "--clips-per-class", 2)
    same_dataset(synth_dir, out)


def test_metadata_is_what_inspect_reports(cli, synth_dir):
    ds = skelfuse.Dataset(synth_dir)
    want = json.loads(cli("inspect", synth_dir, "--json").stdout)
    assert len(ds) == want["clips"]
    assert ds.classes == want["classes"]
    assert sorted(ds.persons) == sorted(want["persons"])
    assert ds.split_persons == {k: sorted(v) for k, v in want["splits"].items()}
    assert sum(len(v) for v in ds.splits.values()) == len(ds)
    info = ds.info(5)
    assert info.index == 5 and info.class_name == ds.classes[info.label]
    assert ds.info(info.id) == info and ds.info("#5") == info and ds.info(5 - len(ds)) == info
    assert list(ds.labels()) == [ds.info(i).label for i in range(len(ds))]
    assert "skelfuse.Dataset" in repr(ds)


def test_clip_holds_the_stored_views(synth_dir):
    ds = skelfuse.Dataset(synth_dir)
    views = ds.clip(0)
    assert set(views) == set(ds.views)
    frames = ds.info(0).frames
    for name, v in views.items():
        t, j, d = v.positions.shape
        assert t == frames and v.confidence.shape == (t, j) and d in (2, 3), name
        assert v.positions.dtype == np.float32 and v.confidence.dtype == np.float32
        assert v.layout == ds.views[name]["layout"]
        # Missing joints (confidence 0) are stored as 0.
        assert np.all(v.positions[v.confidence == 0] == 0)
    assert views["body_3d"].positions.shape[1] == 32  # Azure Kinect's 32 joints


def test_recordings_and_their_frame_labels(cli, synth_dir):
    ds = skelfuse.Dataset(synth_dir)
    want = json.loads(cli("inspect", synth_dir, "--json").stdout)["recordings"]
    recs = ds.recordings
    assert len(recs) == want["count"] and sum(r["frames"] for r in recs) == want["frames"]
    r = recs[0]
    assert len(r["labels"]) == r["frames"] and ds.background in r["labels"]
    assert set(r["labels"]) - {ds.background} == set(ds.classes), "every class once per synthetic recording"
    views = ds.recording(r["id"])
    assert views["body_3d"].positions.shape == (r["frames"], 32, 3)
    assert np.array_equal(views["body_2d"].positions, ds.recording(0)["body_2d"].positions)
    with pytest.raises(KeyError, match="recording 'nope'"):
        ds.recording("nope")
    with pytest.raises(IndexError, match="recordings"):
        ds.recording(len(recs))


def test_real_recordings_open_with_their_metadata(bisindo7, msr):
    b = skelfuse.Dataset(bisindo7)
    assert len(b) == 350 and len(b.classes) == 7
    assert set(b.views) == {"body_2d", "left_hand_2d", "right_hand_2d"}
    assert b.clip(0)["left_hand_2d"].positions.shape[1:] == (21, 2)
    m = skelfuse.Dataset(msr)
    assert len(m) == 566 and len(m.classes) == 20
    assert m.split_persons["test"] == ["s02", "s04", "s06", "s08", "s10"]


def test_errors_name_the_dataset(tmp_path):
    with pytest.raises(skelfuse.DataError, match="manifest.json"):
        skelfuse.Dataset(tmp_path / "missing")
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "manifest.json").write_text("{ not json")
    with pytest.raises(skelfuse.DataError, match="invalid JSON"):
        skelfuse.Dataset(tmp_path / "bad")
    with pytest.raises(skelfuse.DataError, match="at least 3"):
        skelfuse.synth(tmp_path / "s", persons=2)
    assert not (tmp_path / "s").exists()
