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
