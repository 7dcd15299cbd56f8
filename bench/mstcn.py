"""The peer a user would pick for segmentation: MS-TCN (Farha and Gall, CVPR 2019), its published
architecture (4 stages of 10 dilated residual layers with 64 channels; later stages read the
softmax of the one before), cross-entropy plus 0.15 x the truncated smoothing loss (squared
difference of consecutive frames' log-probabilities, clamped at 16) on every stage, Adam at
5e-4, batch 1, in PyTorch; trained on the per-frame joint coordinates of a skelfuse dataset's
recordings (the views a skelfuse run reads, standardized with the training recordings' mean and
deviation, missing joints 0) and scored with the metrics of
crates/skelfuse-core/tests/fixtures/segmentation_reference.py (an implementation independent of
skelfuse's).

    python bench/mstcn.py --data DATASET --views body_2d,left_hand_3d,right_hand_3d
        [--train train] [--test test] [--epochs 50] [--seed 0]

Prints one JSON object: the metrics on the test split's recordings (percent) and the settings.
Run with the venv's Python (torch, safetensors, numpy).
"""
import argparse
import json
import os
import sys
import time

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F
from safetensors.numpy import load_file

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "crates", "skelfuse-core", "tests", "fixtures"))
import segmentation_reference as ref  # noqa: E402


class DilatedResidualLayer(nn.Module):
    def __init__(self, dilation, channels):
        super().__init__()
        self.conv_dilated = nn.Conv1d(channels, channels, 3, padding=dilation, dilation=dilation)
        self.conv_1x1 = nn.Conv1d(channels, channels, 1)
        self.dropout = nn.Dropout()

    def forward(self, x):
        out = F.relu(self.conv_dilated(x))
        out = self.dropout(self.conv_1x1(out))
        return x + out


class SingleStage(nn.Module):
    def __init__(self, layers, channels, dim, classes):
        super().__init__()
        self.conv_1x1 = nn.Conv1d(dim, channels, 1)
        self.layers = nn.ModuleList([DilatedResidualLayer(2**i, channels) for i in range(layers)])
        self.conv_out = nn.Conv1d(channels, classes, 1)

    def forward(self, x):
        out = self.conv_1x1(x)
        for layer in self.layers:
            out = layer(out)
        return self.conv_out(out)


class MultiStage(nn.Module):
    def __init__(self, stages, layers, channels, dim, classes):
        super().__init__()
        self.stage1 = SingleStage(layers, channels, dim, classes)
        self.stages = nn.ModuleList([SingleStage(layers, channels, classes, classes) for _ in range(stages - 1)])

    def forward(self, x):
        out = self.stage1(x)
        outputs = [out]
        for s in self.stages:
            out = s(F.softmax(out, dim=1))
            outputs.append(out)
        return outputs


def recordings(data, views):
    """(id, split, features [T, D] float32, labels [T] with the background as len(classes)) of
    every recording of the dataset in `data`, and the class names with the background last."""
    m = json.load(open(os.path.join(data, "manifest.json")))
    classes = list(m["classes"]) + [m.get("background") or "background"]
    bg = len(m["classes"])
    # Tensors are named "<recording index>/<view>" and "<recording index>/<view>/conf".
    tensors = {}
    for shard in m["recording_shards"]:
        for k, v in load_file(os.path.join(data, shard["file"])).items():
            i, rest = k.split("/", 1)
            tensors[(int(i), rest)] = v
    out = []
    for i, r in enumerate(m["recordings"]):
        parts = []
        for v in views:
            x = tensors[(i, v)]
            conf = tensors[(i, v + "/conf")]
            x = np.where(conf[..., None] > 0, x, 0.0)
            parts.append(x.reshape(x.shape[0], -1))
        labels = []
        for run in r["labels"]:
            labels += [bg if run["label"] is None else run["label"]] * run["frames"]
        out.append((r["id"], r["split"], np.concatenate(parts, axis=1).astype(np.float32), np.array(labels)))
    return out, classes, bg


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", required=True)
    ap.add_argument("--views", required=True, help="comma-separated stored views, e.g. body_2d,left_hand_3d,right_hand_3d")
    ap.add_argument("--train", default="train")
    ap.add_argument("--test", default="test")
    ap.add_argument("--epochs", type=int, default=50)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args()
    torch.manual_seed(a.seed)
    np.random.seed(a.seed)
    torch.set_num_threads(os.cpu_count())
    recs, classes, bg = recordings(a.data, a.views.split(","))
    train = [r for r in recs if r[1] == a.train]
    test = [r for r in recs if r[1] == a.test]
    if not train or not test:
        sys.exit(f"no recordings in split {a.train!r} or {a.test!r}")
    allx = np.concatenate([r[2] for r in train])
    mean, std = allx.mean(0), allx.std(0) + 1e-6
    norm = lambda x: torch.from_numpy(((x - mean) / std).T[None].astype(np.float32))
    model = MultiStage(4, 10, 64, allx.shape[1], len(classes))
    opt = torch.optim.Adam(model.parameters(), lr=5e-4)
    ce = nn.CrossEntropyLoss()
    t0 = time.time()
    for epoch in range(a.epochs):
        model.train()
        for k in np.random.permutation(len(train)):
            x, y = norm(train[k][2]), torch.from_numpy(train[k][3]).long()
            loss = 0.0
            for p in model(x):
                loss = loss + ce(p[0].T, y)
                loss = loss + 0.15 * torch.mean(torch.clamp(F.mse_loss(F.log_softmax(p[:, :, 1:], dim=1), F.log_softmax(p.detach()[:, :, :-1], dim=1), reduction="none"), min=0, max=16))
            opt.zero_grad()
            loss.backward()
            opt.step()
    train_s = time.time() - t0
    model.eval()
    pairs = []
    with torch.no_grad():
        for _, _, x, y in test:
            pred = model(norm(x))[-1][0].argmax(0).numpy()
            pairs.append((list(map(int, y)), list(map(int, pred))))
    m = ref.metrics(pairs, len(classes), bg, 30.0)
    class_f1 = {classes[c]: (None if v is None else v[1]) for c, v in enumerate(m["class_f1"])}
    print(json.dumps({
        "model": "MS-TCN (4 stages x 10 layers x 64 channels), PyTorch " + torch.__version__,
        "data": a.data, "views": a.views, "train": a.train, "test": a.test, "epochs": a.epochs, "seed": a.seed,
        "train_recordings": len(train), "test_recordings": len(test), "train_s": train_s,
        "mof": m["mof"], "edit": m["edit"], "f1@10": m["f1@10"], "f1@25": m["f1@25"], "f1@50": m["f1@50"],
        "class_f1@25": class_f1,
    }))


if __name__ == "__main__":
    main()
