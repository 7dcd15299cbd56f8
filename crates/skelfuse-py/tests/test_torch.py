"""skelfuse.torch: the Dataset adapter under a DataLoader with worker processes, and the
README's training example."""

import os
import runpy
import sys

import numpy as np
import pytest

import torch

import skelfuse
from skelfuse.torch import SkeletonImages, SkeletonSequences
from conftest import REPO


def test_dataloader_with_two_workers_iterates_an_epoch(synth_dir):
    ds = SkeletonImages(synth_dir, "train", fusion="stacked-s4", size=32)
    want, labels = skelfuse.Dataset(synth_dir).encode_split("train", fusion="stacked-s4", size=32)
    loader = torch.utils.data.DataLoader(ds, batch_size=5, shuffle=False, num_workers=2)
    got_images, got_labels = [], []
    for images, lab in loader:
        assert images.dtype == torch.float32 and images.shape[1:] == want.shape[1:]
        got_images.append(images)
        got_labels.append(lab)
    assert np.array_equal(torch.cat(got_images).numpy(), want)
    assert torch.cat(got_labels).tolist() == labels.tolist() == ds.labels().tolist()


def test_multi_image_items_and_spawned_workers(synth_dir):
    ds = SkeletonImages(synth_dir, "val", fusion="multi3", size=32)
    (body, left, right), label = ds[0]
    assert body.shape == left.shape == right.shape and label.dtype == torch.int64
    loader = torch.utils.data.DataLoader(ds, batch_size=4, num_workers=2, multiprocessing_context="spawn")
    n = sum(b[0].shape[0] for b, _ in loader)
    assert n == len(ds)


def test_skeleton_sequences_are_the_graph_encodings_as_a_graph_model_takes_them(synth_dir):
    ds = SkeletonSequences(synth_dir, "train", fusion="graph-fused", frames=16)
    want, labels = skelfuse.Dataset(synth_dir).encode_split("train", fusion="graph-fused", size=16, range="unit")
    # [N, C, V, T]: the body's joints, then both hands' (21 each).
    assert want.shape[2] > 42 and want.shape[3] == 16
    loader = torch.utils.data.DataLoader(ds, batch_size=4, shuffle=False, num_workers=2)
    got = torch.cat([x for x, _ in loader])
    assert got.shape == (want.shape[0], 1, 16, want.shape[2], want.shape[1])
    assert np.array_equal(got[:, 0].permute(0, 3, 2, 1).numpy(), want)
    body = SkeletonSequences(synth_dir, "train", fusion="graph-body", frames=16)[0][0]
    assert body.shape == (1, 16, want.shape[2] - 42, want.shape[1])
    with pytest.raises(ValueError, match="graph-body or graph-fused"):
        SkeletonSequences(synth_dir, "train", fusion="stacked-s4")


def test_skeleton_sequences_take_mmaction2s_preprocessing_as_a_run_does(synth_dir):
    native = skelfuse.Dataset(synth_dir)
    opts = dict(fusion="graph-fused", size=8, range="unit", sample="uniform", normalize="pre-normalize")
    fixed, _ = native.encode_split("train", **opts)
    drawn, _ = native.encode_split("train", seed=3, **opts)
    assert not np.array_equal(fixed, drawn)
    assert np.array_equal(drawn, native.encode_split("train", seed=3, threads=1, **opts)[0])
    # Pre-normalized: metres about the spine, centred (joint 1 of the first frame is the origin
    # before the frames are drawn), not statistics in [0, 1].
    assert fixed.min() < -0.05
    ev = SkeletonSequences(synth_dir, "train", fusion="graph-fused", frames=8, sample="uniform", normalize="pre-normalize")
    assert np.array_equal(ev[2][0][0].permute(2, 1, 0).numpy(), fixed[2])
    assert torch.equal(ev[2][0], ev[2][0]), "without draw, every access takes the fixed draw"
    train = SkeletonSequences(synth_dir, "train", fusion="graph-fused", frames=8, sample="uniform", normalize="pre-normalize", draw=True)
    torch.manual_seed(0)
    a = [train[k][0] for k in range(4)]
    torch.manual_seed(0)
    b = [train[k][0] for k in range(4)]
    torch.manual_seed(1)
    c = [train[k][0] for k in range(4)]
    assert all(torch.equal(x, y) for x, y in zip(a, b)), "torch's seed decides the draws"
    assert not all(torch.equal(x, y) for x, y in zip(a, c))
    with pytest.raises(ValueError, match="graph encodings"):
        native.encode(0, fusion="stacked-s4", size=32, sample="uniform")
    with pytest.raises(ValueError, match="valid: resample, uniform"):
        native.encode(0, fusion="graph-body", size=8, sample="random")


def test_bad_settings_fail_at_construction(synth_dir):
    with pytest.raises(ValueError):
        SkeletonImages(synth_dir, "train", fusion="stackd")
    with pytest.raises(skelfuse.DataError):
        SkeletonImages(synth_dir, "holdout")


def test_readme_example_trains_resnet18_for_an_epoch(synth_dir, monkeypatch, capsys):
    example = REPO / "crates" / "skelfuse-py" / "examples" / "train_resnet18.py"
    monkeypatch.setattr(sys, "argv", [str(example), str(synth_dir), "--size", "64", "--batch", "16"])
    runpy.run_path(str(example), run_name="__main__")
    out = capsys.readouterr().out
    assert "epoch 1" in out and "val top-1" in out
