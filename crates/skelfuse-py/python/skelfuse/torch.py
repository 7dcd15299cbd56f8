"""``torch.utils.data.Dataset`` adapters (needs PyTorch; the rest of ``skelfuse`` does not).

    >>> from torch.utils.data import DataLoader
    >>> from skelfuse.torch import SkeletonImages
    >>> train = SkeletonImages("data/synth", "train", fusion="stacked-s4", size=224)
    >>> for images, labels in DataLoader(train, batch_size=16, shuffle=True, num_workers=2):
    ...     ...

For the graph models (ST-GCN, ST-GCN++, AAGCN as MMAction2 builds them), ``SkeletonSequences``
gives the skeleton tensors ``[M, T, V, C]`` that a DataLoader batches into their
``[N, M, T, V, C]`` input:

    >>> from skelfuse.torch import SkeletonSequences
    >>> train = SkeletonSequences("data/synth", "train", fusion="graph-fused", frames=64)
"""

from __future__ import annotations

import os
from typing import Optional, Tuple, Union

import torch
import torch.utils.data

from . import Dataset

__all__ = ["SkeletonImages", "SkeletonSequences"]


class SkeletonImages(torch.utils.data.Dataset):
    """The clips of one split of a skelfuse dataset as model input: item ``k`` is ``(image,
    label)``, image a float32 tensor ``[C, H, W]`` exactly as ``skelfuse train`` feeds its model
    (a tuple of them for ``multi2`` / ``multi3``), label an int64 scalar tensor.

    Works with DataLoader worker processes (fork or spawn): each process opens the dataset
    (memory-mapped) itself on first use.
    """

    def __init__(self, path: Union[str, "os.PathLike[str]"], split: str, fusion: str = "stacked-s4", size: int = 224, select: Optional[str] = None, range: str = "byte"):
        self.path = os.fspath(path)
        self.split = split
        self.fusion = fusion
        self.size = int(size)
        self.select = select
        self.range = range
        ds = Dataset(self.path)
        self.indices = ds._split(split)
        self.classes = list(ds.classes)
        self._labels = ds.labels(split)
        self._ds: Optional[Dataset] = ds
        self._pid = os.getpid()
        # Encode one clip now, so that a bad fusion / selection fails here, not in a worker.
        if self.indices:
            self._encode(self.indices[0], draw=False)

    def __len__(self) -> int:
        return len(self.indices)

    def _dataset(self) -> Dataset:
        if self._ds is None or self._pid != os.getpid():
            self._ds = Dataset(self.path)
            self._pid = os.getpid()
        return self._ds

    def _encode(self, i: int, draw: bool = True):
        """Clip ``i`` of the dataset as this adapter encodes it (numpy); ``draw=False`` never
        draws frames (the construction-time check leaves torch's random generator alone)."""
        return self._dataset().encode(i, self.fusion, self.size, self.select, self.range)

    def __getitem__(self, k: int) -> Tuple[Union[torch.Tensor, Tuple[torch.Tensor, ...]], torch.Tensor]:
        images = self._encode(self.indices[k])
        label = torch.tensor(int(self._labels[k]), dtype=torch.int64)
        if isinstance(images, tuple):
            return tuple(torch.from_numpy(im) for im in images), label
        return torch.from_numpy(images), label

    def labels(self) -> torch.Tensor:
        """The labels of the split's clips, in item order."""
        return torch.from_numpy(self._labels.copy())

    def __getstate__(self):
        state = dict(self.__dict__)
        state["_ds"] = None  # the mapped dataset is reopened in the receiving process
        return state


class SkeletonSequences(SkeletonImages):
    """The clips of one split as a graph model's input: item ``k`` is ``(skeleton, label)``,
    skeleton a float32 tensor ``[1, T, V, C]`` (one person, ``frames`` frames, the joints of the
    body, then with ``graph-fused`` the left and the right hand, the coordinates), the values
    exactly as ``skelfuse train`` feeds a graph run of the same encoding (its ``[C, V, T]``
    graph encoding, transposed); a DataLoader batches them into ``[N, 1, T, V, C]``.

    ``sample`` and ``normalize`` are a run's ``[encoding]`` options: ``sample="uniform"``
    (MMAction2's UniformSampleFrames) with ``draw=True`` draws an item's frames anew at every
    access, from torch's random generator (so ``torch.manual_seed`` and each DataLoader
    worker's seed decide them), as training does; with ``draw=False`` (default) every access
    takes evaluation's fixed draw. ``normalize="pre-normalize"`` is PreNormalize2D/3D.
    """

    def __init__(
        self,
        path: Union[str, "os.PathLike[str]"],
        split: str,
        fusion: str = "graph-fused",
        frames: int = 64,
        select: Optional[str] = None,
        range: str = "unit",
        sample: str = "resample",
        normalize: str = "stats",
        draw: bool = False,
    ):
        if fusion not in ("graph-body", "graph-fused"):
            raise ValueError(f"fusion {fusion!r} makes images; SkeletonSequences reads graph-body or graph-fused (SkeletonImages reads images)")
        self.sample = sample
        self.normalize = normalize
        self.draw = bool(draw)
        super().__init__(path, split, fusion=fusion, size=frames, select=select, range=range)

    def _encode(self, i: int, draw: bool = True):
        seed = int(torch.randint(0, 2**63 - 1, ())) if draw and self.draw else None
        return self._dataset().encode(i, self.fusion, self.size, self.select, self.range, self.sample, self.normalize, seed)

    def __getitem__(self, k: int) -> Tuple[torch.Tensor, torch.Tensor]:
        seq, label = super().__getitem__(k)
        return seq.permute(2, 1, 0).unsqueeze(0).contiguous(), label
