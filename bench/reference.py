"""The PyTorch reference pipeline that skelfuse is measured against: the paper's stack (Python,
NumPy, PyTorch, torchvision / timm) doing the same work as skelfuse on a skelfuse dataset
directory.

    python bench/reference.py TASK [options]        (prints one JSON line)

Tasks:
  encode   clips/s of encoding the training split clip by clip (dataset loaded first).
  input    one epoch's input pipeline, model step excluded: open the dataset (manifest + its
           safetensors shards, memory-mapped with safe_open), a torch.utils.data.Dataset that encodes in __getitem__, a
           DataLoader (shuffle, batch, --workers processes) over the training split.
  step     training step time (forward, cross-entropy, backward, Adam: --adam fused or
           per-tensor, the Adam step also timed alone) on random input:
           torchvision resnet50 / resnet18, timm swinv2_tiny_window8_256 built for the input size.
  train    `skelfuse train --epochs N [--max-steps S]` in PyTorch: load, DataLoader, one-cycle Adam, validation
           every epoch, test of the best epoch, checkpoints written (timed whole by the caller).
           --arch stgcn / stgcn++ / aagcn trains MMAction2 1.2's model (after its init_weights())
           with GCNHead on --fusion graph-body / graph-fused of a MediaPipe pose 33 dataset
           (its graph, or the fused graph with both hands, as skelfuse builds them); needs
           mmaction2 as scripts/torch-env.sh installs it. With --pyskl FILE (the dataset as
           `skelfuse export --format pyskl` writes it, same split) a graph-body model reads
           MMAction2's own skeleton pipeline instead of skelfuse's encoding (mmaction_pipeline:
           PreNormalize2D, GenSkeFeat, UniformSampleFrames of --size frames, random per epoch
           in training and MMAction2's fixed test sampling otherwise, PoseDecode,
           FormatGCNInput; x, y and the keypoint score), as its ST-GCN++ configs train.
  check    writes the encodings of the first training clips for every fusion to a safetensors
           file, so a test can compare them with skelfuse's (crates/skelfuse-nn/tests/reference_pipeline.rs).

The encoding is skelfuse-core's (src/encode.rs), written with NumPy and torch: missing joints
filled from the last earlier frame where present (before the first sighting from the first later
one), joints never present are 0; per-channel min/max normalization with the dataset's train
statistics, clamped to [0, 1]; rows = joints, columns = frames, channels = coordinates (a 2D
part in a 3-channel image gets a zero third channel); hands right then left (the graph
encodings: body, left, right, joints not resized, only the frames); bilinear resize
(torch.nn.functional.interpolate, align_corners=False); times 255 (byte) or 1 (unit), clamped.
Hand views stored hand-centred (3D hands that skelfuse moves into the body frame) are not
supported here: benchmark with 2D hands (e.g. --select body3d+hands2d).

Needs torch==2.13.0, torchvision, timm, numpy, safetensors: bench/setup.sh makes a throw-away
venv with exactly these (scripts/torch-env.sh's venv has them too).
"""
import argparse
import copy
import json
import os
import sys
import time

import numpy as np
import torch
import torch.nn.functional as F
from safetensors import safe_open
from safetensors.numpy import save_file

HAND_ROWS = 42
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


GRAPH_ARCHS = ("stgcn", "stgcn++", "aagcn")


def gcn_reference():
    """skelfuse-nn's MMAction2 reference module (tests/fixtures/make_gcn_reference.py): its
    graphs of skelfuse's layouts and, through skelfuse's export script, MMAction2's models."""
    fixtures = os.path.join(ROOT, "crates", "skelfuse-nn", "tests", "fixtures")
    if fixtures not in sys.path:
        sys.path.insert(0, fixtures)
    import make_gcn_reference

    return make_gcn_reference


def parse_fusion(name):
    if name in ("graph-body", "graph-fused"):
        return name, None
    if name.startswith("stacked"):
        scale = int(name.split("-s")[1]) if "-s" in name else 8
        return "stacked", scale
    if name not in ("body", "naive", "multi2", "multi3"):
        sys.exit(f"unknown fusion {name!r}")
    return name, None


def parse_select(sel, uses_hands, views):
    if sel is None:
        body = "body_3d" if "body_3d" in views else "body_2d"
        sel = body.replace("_", "") if not uses_hands else None
        if sel is None:
            d = body[-2:]
            sel = f"body{d}+hands{d}"
    parts = sel.split("+")
    body_dims = int(parts[0][len("body"):-1])
    hand_dims = int(parts[1][len("hands"):-1]) if len(parts) > 1 else None
    if not uses_hands:
        hand_dims = None
    return sel if uses_hands else parts[0], body_dims, hand_dims


class ShardedTensors:
    """The tensors of a dataset's shard files, opened lazily with safetensors' safe_open
    (memory-mapped; a tensor is read when it is indexed), as a dict-like `key -> np.ndarray`."""

    def __init__(self, root, manifest):
        files = [s["file"] for s in manifest.get("shards", [])] or [manifest["data_file"]]
        self.handles = [safe_open(os.path.join(root, f), framework="np") for f in files]
        self.where = {k: h for h in self.handles for k in h.keys()}

    def __contains__(self, key):
        return key in self.where

    def __getitem__(self, key):
        return self.where[key].get_tensor(key)


class SkelDataset:
    """A skelfuse dataset directory: manifest.json and its safetensors shard files (version 2)
    or data file (version 1)."""

    def __init__(self, root):
        with open(os.path.join(root, "manifest.json")) as f:
            self.manifest = json.load(f)
        self.data = ShardedTensors(root, self.manifest)
        self.clips = self.manifest["clips"]
        self.views = self.manifest["views"]

    def indices(self, split):
        return [i for i, c in enumerate(self.clips) if c["split"] == split]


class Encoder:
    def __init__(self, ds, fusion, size, value_range, select):
        self.kind, self.scale = parse_fusion(fusion)
        uses_hands = self.kind not in ("body", "graph-body")
        self.select, self.body_dims, self.hand_dims = parse_select(select, uses_hands, ds.views)
        stats = ds.manifest["normalization"]["stats"][self.select]
        self.body_stats = (np.asarray(stats["body"]["min"], np.float32), np.asarray(stats["body"]["max"], np.float32))
        self.hand_stats = None
        if uses_hands:
            self.hand_stats = (np.asarray(stats["hands"]["min"], np.float32), np.asarray(stats["hands"]["max"], np.float32))
            for side in ("left", "right"):
                space = ds.views.get(f"{side}_hand_{self.hand_dims}d", {}).get("space", {})
                if space.get("frame") == "hand_centred":
                    sys.exit(f"{side} hands are stored hand-centred: the reference does not move them into the body frame; use 2D hands")
        self.size = size
        self.max = 255.0 if value_range == "byte" else 1.0
        self.ds = ds
        self.channels = max(self.body_dims, self.hand_dims or 0)

    def part(self, i, view, stats, joints):
        """[C, J, T] float32 matrix of one part (zeros where the view is absent)."""
        frames = self.ds.clips[i]["frames"]
        key = f"{i}/{view}"
        if key not in self.ds.data:
            return np.zeros((self.channels, joints, frames), np.float32)
        xyz = self.ds.data[key]            # [T, J, D]
        conf = self.ds.data[key + "/conf"]  # [T, J]
        t_n, j_n, d = xyz.shape
        present = conf > 0
        idx = np.where(present, np.arange(t_n)[:, None], -1)
        last = np.maximum.accumulate(idx, axis=0)
        first = present.argmax(axis=0)
        src = np.where(last >= 0, last, first[None, :])
        filled = xyz[src, np.arange(j_n)[None, :]]  # [T, J, D]
        lo, hi = stats
        span = hi - lo
        with np.errstate(divide="ignore", invalid="ignore"):
            norm = np.where(span > 0, np.clip((filled - lo) / np.where(span > 0, span, 1), 0, 1), 0).astype(np.float32)
        norm[:, ~present.any(axis=0), :] = 0
        out = np.zeros((self.channels, j_n, t_n), np.float32)
        out[:d] = norm.transpose(2, 1, 0)
        return out

    def resized(self, m, h, w):
        x = F.interpolate(torch.from_numpy(m)[None], size=(h, w), mode="bilinear", align_corners=False)[0]
        return (x * self.max).clamp_(0, self.max)

    def __call__(self, i):
        """The clip's images, as skelfuse's encode returns them."""
        body_view = f"body_{self.body_dims}d"
        body_joints = self.ds.data[f"{i}/{body_view}"].shape[1]
        body = self.part(i, body_view, self.body_stats, body_joints)
        h = w = self.size
        if self.kind == "body":
            return [self.resized(body, h, w)]
        # A graph encoding: the joints stay rows, only the frames are resampled.
        if self.kind == "graph-body":
            return [self.resized(body, body_joints, w)]
        right = self.part(i, f"right_hand_{self.hand_dims}d", self.hand_stats, 21)
        left = self.part(i, f"left_hand_{self.hand_dims}d", self.hand_stats, 21)
        if self.kind == "graph-fused":
            return [self.resized(np.concatenate([body, left, right], 1), body_joints + 42, w)]
        if self.kind == "naive":
            return [self.resized(np.concatenate([body, right, left], 1), h, w)]
        hands = np.concatenate([right, left], 1)
        if self.kind == "stacked":
            return [torch.cat([self.resized(body, h, w), self.resized(hands, HAND_ROWS * self.scale, w)], 1)]
        if self.kind == "multi2":
            return [self.resized(body, h, w), self.resized(hands, h, w)]
        return [self.resized(body, h, w), self.resized(left, h, w), self.resized(right, h, w)]


class TorchDataset(torch.utils.data.Dataset):
    def __init__(self, ds, enc, split):
        self.ds, self.enc, self.idx = ds, enc, ds.indices(split)

    def __len__(self):
        return len(self.idx)

    def __getitem__(self, k):
        i = self.idx[k]
        return tuple(self.enc(i)), self.ds.clips[i]["label"]


MMACTION_EXTRA = os.path.expanduser("~/.cache/skelfuse/mmaction-extra")


def mmaction_pipeline(frames, test_mode):
    """MMAction2 1.2's skeleton transforms as its 2D ST-GCN++ configs chain them, for
    normalized image coordinates (PreNormalize2D of a 1 x 1 image): a pyskl annotation in, its
    `keypoint` `[1, M, T, V, 3]` out. Its pose transforms import scipy, which MMAction2's
    `--no-deps` install lacks: `pip install --target ~/.cache/skelfuse/mmaction-extra scipy`."""
    if os.path.isdir(MMACTION_EXTRA) and MMACTION_EXTRA not in sys.path:
        sys.path.append(MMACTION_EXTRA)
    gcn_reference().export_script().import_mmaction()
    try:
        from mmaction.datasets.transforms.formatting import FormatGCNInput
        from mmaction.datasets.transforms.pose_transforms import GenSkeFeat, PoseDecode, PreNormalize2D, UniformSampleFrames
    except ImportError as e:
        sys.exit(f"MMAction2's pose transforms: {e} (pip install --target {MMACTION_EXTRA} scipy)")
    from mmengine.dataset import Compose

    return Compose(
        [
            PreNormalize2D(img_shape=(1, 1)),
            GenSkeFeat(dataset="coco", feats=["j"]),
            UniformSampleFrames(clip_len=frames, num_clips=1, test_mode=test_mode),
            PoseDecode(),
            FormatGCNInput(num_person=1),
        ]
    )


class PysklClips(torch.utils.data.Dataset):
    """The clips of `split` of a pyskl pickle through MMAction2's pipeline, as `[C, V, T]`
    (one person). Training draws its frames from its own NumPy random state (MMAction2's test
    sampling reseeds NumPy's global one at every clip)."""

    def __init__(self, path, split, frames, train, seed):
        import pickle

        with open(path, "rb") as f:
            data = pickle.load(f)
        names = set(data["split"][split])
        self.clips = [c for c in data["annotations"] if c["frame_dir"] in names]
        self.pipeline = mmaction_pipeline(frames, test_mode=not train)
        self.train = train
        self.state = np.random.RandomState(seed).get_state()

    def __len__(self):
        return len(self.clips)

    def __getitem__(self, k):
        # A deep copy, as MMAction2's BaseDataset gives its pipeline (PreNormalize2D works in place).
        clip = dict(copy.deepcopy(self.clips[k]), start_index=0, modality="Pose")
        if self.train:
            np.random.set_state(self.state)
        r = self.pipeline(clip)
        if self.train:
            self.state = np.random.get_state()
        x = torch.from_numpy(np.ascontiguousarray(r["keypoint"][0, 0], dtype=np.float32)).permute(2, 1, 0).contiguous()
        return (x,), int(r["label"])


def loader(ds, enc, split, batch, workers, shuffle, seed):
    g = torch.Generator().manual_seed(seed)
    return torch.utils.data.DataLoader(TorchDataset(ds, enc, split), batch_size=batch, shuffle=shuffle, num_workers=workers, generator=g, persistent_workers=False)


class GraphRecognizer(torch.nn.Module):
    """MMAction2's backbone and GCNHead on a graph encoding `[N, C, V, T]`, given to the
    backbone as `[N, 1, T, V, C]` (one person), as skelfuse feeds its graph models."""

    def __init__(self, backbone, head):
        super().__init__()
        self.backbone = backbone
        self.cls_head = head

    def forward(self, x):
        return self.cls_head(self.backbone(x.permute(0, 3, 2, 1).unsqueeze(1).contiguous()))


def graph_layout(views, fused):
    """MMAction2's layout dict of the dataset's MediaPipe body (and with `fused` both hands,
    each wrist joined to the body's), the edges directed towards the nose: the graph skelfuse
    builds for mediapipe_pose_33 (+ mediapipe_hand_21)."""
    g = gcn_reference()
    layouts = {v.get("layout") for k, v in views.items() if k.startswith("body_")}
    if layouts != {"mediapipe_pose_33"}:
        sys.exit(f"the reference builds graphs of mediapipe_pose_33 bodies only, not {sorted(layouts)}")
    if fused:
        return g.fused_layout()
    return g.directed(33, list(g.POSE_PARENTS.items()), 0)


def build_graph_model(arch, channels, classes, layout):
    """MMAction2 1.2's STGCN / STGCN++ / AAGCN with GCNHead, after its init_weights()."""
    g = gcn_reference()
    _, _, GCNHead, _ = g._import_mmaction()
    graph_cfg = dict(layout=layout, mode="stgcn_spatial" if arch == "stgcn" else "spatial")
    backbone = g.export_script().mmaction_backbone(arch, graph_cfg, channels)
    head = GCNHead(num_classes=classes, in_channels=256)
    backbone.init_weights()
    head.init_weights()
    return GraphRecognizer(backbone, head)


def build_model(arch, channels, classes, height, width, images=1):
    if arch in ("resnet18", "resnet50"):
        import torchvision
        m = getattr(torchvision.models, arch)(num_classes=classes)
        if channels != 3:
            m.conv1 = torch.nn.Conv2d(channels, 64, 7, 2, 3, bias=False)
        return m
    if arch == "swinv2_t":
        import timm
        if images != 1:
            sys.exit("the reference has no multi-image SwinV2-T")
        pad = lambda n: n if n <= 256 and n & (n - 1) == 0 and n >= 32 else ((n + 255) // 256) * 256
        m = timm.create_model("swinv2_tiny_window8_256", pretrained=False, num_classes=classes, img_size=(pad(height), pad(width)), in_chans=channels)
        m.skelfuse_pad = (pad(height), pad(width))
        return m
    sys.exit(f"unknown arch {arch!r}")


def forward(m, x):
    pad = getattr(m, "skelfuse_pad", None)
    if pad is not None:
        x = F.pad(x, (0, pad[1] - x.shape[3], 0, pad[0] - x.shape[2]))
    return m(x)


def task_encode(a):
    ds = SkelDataset(a.data)
    enc = Encoder(ds, a.fusion, a.size, a.range, a.select)
    idx = ds.indices("train")
    times = []
    for r in range(a.repeats + 1):
        t0 = time.perf_counter()
        for i in idx:
            enc(i)
        if r > 0:
            times.append(time.perf_counter() - t0)
    med = sorted(times)[len(times) // 2]
    return {"task": "encode", "fusion": a.fusion, "size": a.size, "select": enc.select, "clips": len(idx), "repeats": a.repeats, "seconds_median": med, "clips_per_s": len(idx) / med}


def task_input(a):
    times, later = [], []
    for r in range(a.repeats):
        t0 = time.perf_counter()
        ds = SkelDataset(a.data)
        enc = Encoder(ds, a.fusion, a.size, a.range, a.select)
        dl = loader(ds, enc, "train", a.batch, a.workers, True, r)
        n = 0
        for xs, ys in dl:
            n += len(ys)
        times.append(time.perf_counter() - t0)
        # A later epoch: the DataLoader encodes every clip again.
        t1 = time.perf_counter()
        for xs, ys in dl:
            pass
        later.append(time.perf_counter() - t1)
    med = sorted(times)[len(times) // 2]
    return {"task": "input", "fusion": a.fusion, "size": a.size, "select": enc.select, "workers": a.workers, "clips": n, "repeats": a.repeats, "seconds_median": med, "clips_per_s": n / med, "later_epoch_s": sorted(later)[len(later) // 2]}


def task_step(a):
    torch.manual_seed(0)
    h = a.height or a.size
    m = build_model(a.arch, a.channels, 10, h, a.size)
    m.train()
    fused = a.adam == "fused"
    opt = torch.optim.Adam(m.parameters(), lr=1e-4, fused=fused, foreach=False if not fused else None)
    x = torch.rand(a.batch, a.channels, h, a.size)
    y = torch.randint(10, (a.batch,))
    times, adam = [], []
    for i in range(a.steps + 1):
        t0 = time.perf_counter()
        opt.zero_grad()
        loss = F.cross_entropy(forward(m, x), y)
        loss.backward()
        ta = time.perf_counter()
        opt.step()
        adam_s = time.perf_counter() - ta
        loss.item()
        if i > 0:
            times.append(time.perf_counter() - t0)
            adam.append(adam_s)
    med = sorted(times)[len(times) // 2]
    return {"task": "step", "arch": a.arch, "batch": a.batch, "height": h, "width": a.size, "steps": a.steps, "adam": a.adam, "step_s_median": med, "adam_s_median": sorted(adam)[len(adam) // 2], "images_per_s": a.batch / med}


def evaluate(m, dl, classes):
    m.eval()
    conf = torch.zeros(classes, classes, dtype=torch.long)
    with torch.no_grad():
        for xs, ys in dl:
            p = forward(m, xs[0]).argmax(1)
            for t, q in zip(ys.tolist(), p.tolist()):
                conf[t, q] += 1
    m.train()
    rec = [conf[c, c].item() / conf[c].sum().item() for c in range(classes) if conf[c].sum() > 0]
    return conf.diag().sum().item() / max(conf.sum().item(), 1), sum(rec) / max(len(rec), 1)


def task_train(a):
    torch.manual_seed(a.seed)
    ds = SkelDataset(a.data)
    enc = Encoder(ds, a.fusion, a.size, a.range, a.select)
    classes = len(ds.manifest["classes"])
    if a.pyskl:
        if a.fusion != "graph-body" or a.arch not in GRAPH_ARCHS:
            sys.exit("--pyskl trains a graph model on the body (--fusion graph-body)")

        def pyskl(split, batch, shuffle, seed):
            g = torch.Generator().manual_seed(seed)
            return torch.utils.data.DataLoader(PysklClips(a.pyskl, split, a.size, split == "train", seed), batch_size=batch, shuffle=shuffle, num_workers=a.workers, generator=g)

        train = pyskl("train", a.batch, True, a.seed)
        val = pyskl("val", max(a.batch, 32), False, 0)
        x0 = train.dataset[0][0]
    else:
        train = loader(ds, enc, "train", a.batch, a.workers, True, a.seed)
        val = loader(ds, enc, "val", max(a.batch, 32), a.workers, False, 0)
        x0 = enc(ds.indices("train")[0])
    if len(x0) != 1:
        sys.exit("the reference trains single-image fusions only")
    if a.arch in GRAPH_ARCHS:
        if enc.kind not in ("graph-body", "graph-fused"):
            sys.exit(f"{a.arch} reads graph-body or graph-fused, not {a.fusion}")
        m = build_graph_model(a.arch, x0[0].shape[0], classes, graph_layout(ds.views, enc.kind == "graph-fused"))
    else:
        m = build_model(a.arch, x0[0].shape[0], classes, x0[0].shape[1], x0[0].shape[2])
    opt = torch.optim.Adam(m.parameters(), lr=a.max_lr, weight_decay=a.weight_decay)
    steps = sum(1 for _ in range(0, len(train.dataset), a.batch))
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=a.max_lr, total_steps=steps * a.epochs, pct_start=0.1)
    os.makedirs(a.out, exist_ok=True)
    best = None
    done = 0
    for epoch in range(a.epochs):
        m.train()
        for xs, ys in train:
            if len(ys) < 2:
                continue
            if a.max_steps is not None and done >= a.max_steps:
                break
            opt.zero_grad()
            loss = F.cross_entropy(forward(m, xs[0]), ys)
            loss.backward()
            opt.step()
            sched.step()
            done += 1
        top1, macc = evaluate(m, val, classes)
        if best is None or (macc, top1) > best[:2]:
            best = (macc, top1, epoch + 1)
            torch.save(m.state_dict(), os.path.join(a.out, "best.pt"))
        torch.save({"model": m.state_dict(), "opt": opt.state_dict()}, os.path.join(a.out, "checkpoint.pt"))
        if a.max_steps is not None and done >= a.max_steps:
            break
    m.load_state_dict(torch.load(os.path.join(a.out, "best.pt")))
    test = pyskl("test", max(a.batch, 32), False, 0) if a.pyskl else loader(ds, enc, "test", max(a.batch, 32), a.workers, False, 0)
    top1, macc = evaluate(m, test, classes)
    return {"task": "train", "arch": a.arch, "fusion": a.fusion, "size": a.size, "epochs": a.epochs, "steps": done, "best_epoch": best[2], "test_top1": top1, "test_macc": macc}


def task_check(a):
    ds = SkelDataset(a.data)
    out = {}
    for fusion in a.fusions.split(","):
        enc = Encoder(ds, fusion, a.size, a.range, a.select)
        for i in ds.indices("train")[: a.clips]:
            for k, img in enumerate(enc(i)):
                out[f"{fusion}/{i}/{k}"] = img.numpy()
    save_file(out, a.out)
    return {"task": "check", "tensors": len(out), "out": a.out}


def main():
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("task", choices=["encode", "input", "step", "train", "check"])
    p.add_argument("--data")
    p.add_argument("--fusion", default="body")
    p.add_argument("--fusions", default="body,naive,stacked-s1,stacked-s8,multi2,multi3")
    p.add_argument("--size", type=int, default=224)
    p.add_argument("--height", type=int)
    p.add_argument("--range", choices=["byte", "unit"], default="byte")
    p.add_argument("--select")
    p.add_argument("--batch", type=int, default=32)
    p.add_argument("--workers", type=int, default=0, help="DataLoader worker processes")
    p.add_argument("--repeats", type=int, default=3)
    p.add_argument("--arch", default="resnet50")
    p.add_argument("--channels", type=int, default=3)
    p.add_argument("--steps", type=int, default=5)
    p.add_argument("--adam", choices=["fused", "per-tensor"], default="per-tensor", help="step: torch.optim.Adam(fused=True) or its single-tensor loop (foreach=False)")
    p.add_argument("--max-steps", type=int, help="train: stop after this many optimizer steps (the schedule keeps its length), then validate and test")
    p.add_argument("--epochs", type=int, default=1)
    p.add_argument("--max-lr", type=float, default=1e-3)
    p.add_argument("--weight-decay", type=float, default=0.0, help="train: Adam's L2 weight decay (torch.optim.Adam weight_decay, as skelfuse's optim.weight_decay)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--clips", type=int, default=4)
    p.add_argument("--threads", type=int, default=0, help="torch threads (0: torch's default)")
    p.add_argument("--pyskl", help="train: a graph-body model on MMAction2's own pipeline over this `skelfuse export --format pyskl` pickle of --data")
    p.add_argument("--out")
    a = p.parse_args()
    if a.threads:
        torch.set_num_threads(a.threads)
    print(json.dumps(globals()[f"task_{a.task}"](a)), flush=True)


if __name__ == "__main__":
    main()
