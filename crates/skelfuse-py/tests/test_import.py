"""import_dataset: every format through `skelfuse import`'s own arguments, the same dataset as
the command line writes, and its errors as Python exceptions."""

import numpy as np
import pytest

import skelfuse
from conftest import same_dataset


def test_every_format_is_offered():
    assert set(skelfuse.import_formats()) == {"msr-action3d", "mediapipe-npy", "sfinge3d", "azure-kinect-json", "openpose", "ikea-asm", "ntu", "pyskl", "arrays", "bvh", "pose"}
    assert "--array-axes" in skelfuse.import_help("arrays")
    assert "--labels" in skelfuse.import_help("pose")


def test_msr_action3d_equals_the_cli(cli, shared, msr, tmp_path):
    cli("import", "--format", "msr-action3d", "--input", shared / "msr_action3d" / "real_world_coordinates", "--out", tmp_path / "cli", "--skip-bad")
    same_dataset(msr, tmp_path / "cli", every=7)


def test_sfinge3d_and_ntu_equal_the_cli(cli, shared, tmp_path):
    r = skelfuse.import_dataset("sfinge3d", shared / "sfinge3d", tmp_path / "py", seed=2, val_fraction=0.15)
    assert len(r.dataset) == 468 and "seeded" in r.split_note
    cli("import", "sfinge3d", "--input", shared / "sfinge3d", "--out", tmp_path / "cli", "--seed", 2, "--val-fraction", 0.15)
    same_dataset(tmp_path / "py", tmp_path / "cli")
    r = skelfuse.import_dataset("ntu", shared / "real_formats" / "ntu", tmp_path / "ntu-py", protocol="xview")
    cli("import", "ntu", "--input", shared / "real_formats" / "ntu", "--out", tmp_path / "ntu-cli", "--protocol", "xview")
    same_dataset(tmp_path / "ntu-py", tmp_path / "ntu-cli")


def test_arrays_with_a_custom_layout_and_per_frame_labels(tmp_path):
    rec = tmp_path / "recs"
    rec.mkdir()
    layout = tmp_path / "arm.toml"
    layout.write_text('name = "arm4"\nkind = "body"\njoints = ["shoulder", "elbow", "wrist", "hand"]\nparents = ["", "shoulder", "elbow", "wrist"]\n')
    rng = np.random.default_rng(0)
    for r in range(4):
        np.save(rec / f"r{r}.npy", rng.normal(size=(40, 4, 3)).astype(np.float32) * 100)
        (rec / f"r{r}.txt").write_text("".join(("reach\n" if t < 20 else "place\n") for t in range(40)))
    rep = skelfuse.import_dataset("arrays", rec, tmp_path / "ds", layout=layout, unit="mm", min_frames=5)
    ds = rep.dataset
    assert len(ds) == 8 and sorted(ds.classes) == ["place", "reach"]
    assert ds.views["body_3d"]["layout"] == "arm4"
    assert ds.clip(0)["body_3d"].positions.shape == (20, 4, 3)


def test_usage_errors_are_the_command_lines(tmp_path):
    with pytest.raises(ValueError, match="unexpected argument '--no-such-option'"):
        skelfuse.import_dataset("sfinge3d", tmp_path, tmp_path / "out", no_such_option=1)
    with pytest.raises(ValueError, match="invalid value 'feet'"):
        skelfuse.import_dataset("bvh", tmp_path, tmp_path / "out", layout="kinect_v1_20", unit="feet")
    with pytest.raises(ValueError, match="unrecognized subcommand 'kinect'"):
        skelfuse.import_dataset("kinect", tmp_path, tmp_path / "out")
    with pytest.raises(ValueError, match="--clip-list"):
        skelfuse.import_dataset("openpose", tmp_path, tmp_path / "out")
    assert not (tmp_path / "out").exists()


def test_bad_recordings_raise_data_error_naming_file_and_place(tmp_path):
    rec = tmp_path / "recs"
    rec.mkdir()
    np.save(rec / "r0.npy", np.zeros((10, 20, 3), dtype=np.float32) + 1)
    (rec / "r0.txt").write_text("a\n" * 10)
    bad = np.ones((10, 20, 3), dtype=np.float32)
    bad[4, 7, 1] = np.nan
    np.save(rec / "r1.npy", bad)
    (rec / "r1.txt").write_text("a\n" * 10)
    with pytest.raises(skelfuse.DataError, match=r"r1\.npy.*frame 4, joint 7.*not finite"):
        skelfuse.import_dataset("arrays", rec, tmp_path / "out", layout="kinect_v1_20", unit="m")
    assert not (tmp_path / "out").exists()
    # An occupied --out is refused before anything is read, and left as it was.
    out = tmp_path / "taken"
    skelfuse.synth(out, persons=3, clips_per_class=1)
    before = (out / "manifest.json").read_bytes()
    with pytest.raises(skelfuse.DataError, match="already holds a dataset"):
        skelfuse.import_dataset("sfinge3d", tmp_path, out)
    assert (out / "manifest.json").read_bytes() == before
