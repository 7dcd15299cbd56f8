"""skelfuse from Python: datasets, image encodings, importers and hand estimation.

The same Rust code as the ``skelfuse`` command line runs underneath (no libtorch inside), so
an image encoded here equals, bit for bit, what ``skelfuse train`` feeds its model, and an
import or a hand estimate equals the command's.

    >>> import skelfuse
    >>> skelfuse.synth("data/synth")
    >>> ds = skelfuse.Dataset("data/synth")
    >>> images, labels = ds.encode_split("train", fusion="stacked-s4", size=224)

``skelfuse.torch.SkeletonImages`` wraps a dataset split as a ``torch.utils.data.Dataset``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, Iterable, Iterator, List, Mapping, Optional, Sequence, Tuple, Union

import numpy as np

from . import _skelfuse
from ._skelfuse import DataError, HandsError, SkelfuseError

__all__ = [
    "Dataset",
    "ClipInfo",
    "View",
    "HandEstimator",
    "PoseEstimator",
    "HolisticEstimator",
    "recognize",
    "Recognizer",
    "Hand",
    "FrameHands",
    "ImportReport",
    "synth",
    "import_dataset",
    "import_formats",
    "import_help",
    "segment_metrics",
    "FUSIONS",
    "SELECTIONS",
    "SkelfuseError",
    "DataError",
    "HandsError",
]

_NAMES = _skelfuse.names()
#: Fusion variants (``body``, ``naive``, ``stacked``/``stacked-s1`` .. ``stacked-s8``, ``multi2``, ``multi3``,
#: and the graph encodings ``graph-body``, ``graph-fused``: ``[C, joints, frames]``).
FUSIONS: Tuple[str, ...] = tuple(_NAMES["fusions"])
#: View selections (``body3d``, ``body2d``, ``body3d+hands3d``, ...).
SELECTIONS: Tuple[str, ...] = tuple(_NAMES["selections"])

PathLike = Union[str, "os.PathLike[str]"]


@dataclass(frozen=True)
class ClipInfo:
    """One clip's entry in the manifest."""

    index: int
    id: str
    label: int
    class_name: str
    person: str
    split: str
    frames: int
    source: str
    recording: Optional[str] = None
    start_frame: Optional[int] = None


@dataclass(frozen=True)
class View:
    """A stored view of a clip: ``positions`` float32 ``[T, J, D]`` (missing joints 0) and
    ``confidence`` float32 ``[T, J]`` (0 where a joint is missing), in ``layout``'s joint order."""

    layout: str
    positions: np.ndarray
    confidence: np.ndarray


class Dataset:
    """A skelfuse dataset directory (``skelfuse import`` / ``skelfuse synth`` output).

    ``len(ds)`` clips; ``classes``, ``persons``, ``splits`` (split -> clip indices),
    ``split_persons`` (split -> persons), ``views`` (stored views and their layouts),
    ``info(i)`` per-clip metadata, ``clip(i)`` the stored skeletons, ``encode(i, ...)`` and
    ``encode_split(split, ...)`` the model input images. A clip is given by its index or by its
    id (or ``"#N"``).
    """

    def __init__(self, path: PathLike):
        self.path = Path(path)
        self._native = _skelfuse.NativeDataset(str(self.path))
        m = json.loads(self._native.manifest_json())
        self._manifest = m
        self.name: str = m["name"]
        self.fps: float = m["fps"]
        self.classes: List[str] = list(m["classes"])
        self.persons: List[str] = list(m["persons"])
        self.views: Dict[str, Dict[str, Any]] = {k: {"layout": _layout_name(v["layout"]), "space": v["space"]} for k, v in m["views"].items()}
        splits: Dict[str, List[int]] = {}
        split_persons: Dict[str, List[str]] = {}
        for i, c in enumerate(m["clips"]):
            splits.setdefault(c["split"], []).append(i)
            ps = split_persons.setdefault(c["split"], [])
            if c["person"] not in ps:
                ps.append(c["person"])
        self.splits: Dict[str, List[int]] = splits
        self.split_persons: Dict[str, List[str]] = {k: sorted(v) for k, v in split_persons.items()}

    def __len__(self) -> int:
        return len(self._manifest["clips"])

    def __repr__(self) -> str:
        counts = ", ".join(f"{k} {len(v)}" for k, v in sorted(self.splits.items()))
        return f"skelfuse.Dataset({str(self.path)!r}: {len(self)} clips, {len(self.classes)} classes, {counts})"

    def index(self, clip: Union[int, str]) -> int:
        """The index of ``clip``: an index (negative counts from the end), an id, or ``"#N"``."""
        if isinstance(clip, (int, np.integer)):
            i = int(clip)
            if i < 0:
                i += len(self)
            if not 0 <= i < len(self):
                raise IndexError(f"clip {clip}: the dataset has {len(self)} clips")
            return i
        return self._native.find(str(clip))

    def info(self, clip: Union[int, str]) -> ClipInfo:
        """Clip metadata: id, label, class name, person, split, frames, source file, recording."""
        i = self.index(clip)
        c = self._manifest["clips"][i]
        return ClipInfo(
            index=i,
            id=c["id"],
            label=c["label"],
            class_name=self.classes[c["label"]],
            person=c["person"],
            split=c["split"],
            frames=c["frames"],
            source=c["source"],
            recording=c.get("recording"),
            start_frame=c.get("start_frame"),
        )

    def labels(self, split: Optional[str] = None) -> np.ndarray:
        """The labels (int64) of every clip, or of ``split``'s clips in order."""
        idx = range(len(self)) if split is None else self._split(split)
        return np.array([self._manifest["clips"][i]["label"] for i in idx], dtype=np.int64)

    def clip(self, clip: Union[int, str]) -> Dict[str, View]:
        """The clip's stored views by name (``body_3d``, ``body_2d``, ``left_hand_3d``, ...)."""
        raw = self._native.clip(self.index(clip))
        return {k: View(layout=layout, positions=pos, confidence=conf) for k, (layout, pos, conf) in raw.items()}

    @property
    def background(self) -> str:
        """The name of the recordings' background class (frames between actions)."""
        return self._manifest.get("background") or "background"

    @property
    def recordings(self) -> List[Dict[str, Any]]:
        """The continuous recordings (empty for a dataset of clips only): ``id``, ``person``,
        ``split``, ``frames``, ``source``, and ``labels``, one class name per frame (the
        background's name between actions)."""
        out = []
        for r in self._manifest.get("recordings", []):
            labels: List[str] = []
            for run in r["labels"]:
                name = self.background if run["label"] is None else self.classes[run["label"]]
                labels.extend([name] * run["frames"])
            out.append({"id": r["id"], "person": r["person"], "split": r["split"], "frames": r["frames"], "source": r["source"], "labels": labels})
        return out

    def recording(self, recording: Union[int, str]) -> Dict[str, View]:
        """A recording's stored views by name, whole (as ``clip`` gives a clip's); by index or id."""
        ids = [r["id"] for r in self._manifest.get("recordings", [])]
        if isinstance(recording, (int, np.integer)):
            i = int(recording)
        elif recording in ids:
            i = ids.index(recording)
        else:
            raise KeyError(f"recording {recording!r}: the dataset has {len(ids)} recordings" + (f" ({', '.join(ids[:5])}, ...)" if ids else ""))
        raw = self._native.recording(i)
        return {k: View(layout=layout, positions=pos, confidence=conf) for k, (layout, pos, conf) in raw.items()}

    def encode(
        self,
        clip: Union[int, str],
        fusion: str = "stacked-s4",
        size: int = 224,
        select: Optional[str] = None,
        range: str = "byte",
        sample: str = "resample",
        normalize: str = "stats",
        seed: Optional[int] = None,
    ) -> Union[np.ndarray, Tuple[np.ndarray, ...]]:
        """The clip as model input, exactly as ``skelfuse train`` encodes it: a float32
        ``[C, H, W]`` array, or a tuple of them for ``multi2`` (body, hands) and ``multi3``
        (body, left, right); for ``graph-body`` / ``graph-fused`` ``[C, joints, size]`` (the
        joints unresized, the frames resampled to ``size``). ``select`` picks the stored views
        (default: the 3D body where stored, hands of the same dims); ``range`` is ``"byte"``
        (0-255) or ``"unit"`` (0-1).

        The graph encodings take MMAction2's preprocessing as a run's ``[encoding]`` does:
        ``sample="uniform"`` draws one frame from each of ``size`` equal segments
        (UniformSampleFrames; ``seed`` seeds a training draw, none gives evaluation's fixed
        draw), ``normalize="pre-normalize"`` replaces the dataset statistics with
        PreNormalize2D/3D."""
        images = self._native.encode(self.index(clip), fusion, int(size), select, range, sample, normalize, None if seed is None else int(seed))
        return images[0] if len(images) == 1 else tuple(images)

    def encode_split(
        self,
        split: str,
        fusion: str = "stacked-s4",
        size: int = 224,
        select: Optional[str] = None,
        range: str = "byte",
        threads: int = 0,
        sample: str = "resample",
        normalize: str = "stats",
        seed: Optional[int] = None,
    ) -> Tuple[Union[np.ndarray, Tuple[np.ndarray, ...]], np.ndarray]:
        """Every clip of ``split`` encoded: ``(images, labels)`` with images float32
        ``[N, C, H, W]`` (a tuple of them for the multi variants) and labels int64 ``[N]``.
        Runs on ``threads`` threads (0: one per core) with the GIL released. ``sample``,
        ``normalize``: as in ``encode``; ``seed`` seeds one training pass's draw of frames
        (each clip draws from it and its index, as a training epoch does)."""
        return self.encode_clips(self._split(split), fusion, size, select, range, threads, sample, normalize, seed)

    def encode_clips(
        self,
        clips: Sequence[Union[int, str]],
        fusion: str = "stacked-s4",
        size: int = 224,
        select: Optional[str] = None,
        range: str = "byte",
        threads: int = 0,
        sample: str = "resample",
        normalize: str = "stats",
        seed: Optional[int] = None,
    ) -> Tuple[Union[np.ndarray, Tuple[np.ndarray, ...]], np.ndarray]:
        """``encode_split`` for any list of clips: ``(images, labels)``."""
        idx = [self.index(c) for c in clips]
        images = self._native.encode_clips(idx, fusion, int(size), select, range, int(threads), sample, normalize, None if seed is None else int(seed))
        labels = np.array([self._manifest["clips"][i]["label"] for i in idx], dtype=np.int64)
        return (images[0] if len(images) == 1 else tuple(images)), labels

    def _split(self, split: str) -> List[int]:
        if split not in self.splits:
            raise DataError(f"{self.path}: no split {split!r}; it has {', '.join(sorted(self.splits))}")
        return list(self.splits[split])


def _layout_name(layout: Any) -> str:
    # A built-in layout serializes as its name, a custom one as its definition.
    return layout if isinstance(layout, str) else layout.get("name", "custom")


def synth(out: PathLike, seed: int = 0, persons: int = 8, clips_per_class: int = 6, force: bool = False) -> Dataset:
    """Writes the synthetic assembly dataset (``skelfuse synth``) to ``out`` and opens it.
    ``force`` replaces a dataset already there."""
    _skelfuse.synth(str(out), int(seed), int(persons), int(clips_per_class), bool(force))
    return Dataset(out)


def import_formats() -> List[str]:
    """The formats ``import_dataset`` reads (``skelfuse import``'s subcommands)."""
    return list(_NAMES["formats"])


def import_help(format: str) -> str:
    """The options of an import format, as ``skelfuse import FORMAT --help`` prints them."""
    return _skelfuse.import_help(format)


def _option_words(name: str, value: Any) -> List[str]:
    flag = "--" + name.replace("_", "-")
    if value is None or value is False:
        return []
    if value is True:
        return [flag]
    if isinstance(value, (list, tuple)):
        if name == "image_size" and len(value) == 2 and all(isinstance(v, int) for v in value):
            return [flag, f"{value[0]}x{value[1]}"]
        words: List[str] = []
        for v in value:  # a repeatable option (background=["idle", "walk"])
            words += [flag, str(v)]
        return words
    return [flag, os.fspath(value) if isinstance(value, os.PathLike) else str(value)]


@dataclass(frozen=True)
class ImportReport:
    """What an import did: the dataset, how the split was made, what was skipped."""

    dataset: Dataset
    summary: Dict[str, Any]
    split_note: str
    absent_views: List[str]
    skipped: List[str]
    seconds: float


def import_dataset(format: str, input: PathLike, out: PathLike, **options: Any) -> ImportReport:
    """Imports recordings (``skelfuse import FORMAT --input INPUT --out OUT ...``).

    ``options`` are the command's options with ``_`` for ``-`` (``skip_bad=True``,
    ``clip_list="clips.csv"``, ``unit="mm"``, ``layout="azure.toml"``, ``image_size=(1920, 1080)``,
    ``background=["idle"]``); ``import_help(format)`` lists them. Usage errors raise
    ``ValueError`` with the command line's message; bad recordings raise ``DataError`` naming
    the file and the place, and nothing is written."""
    args = [format, "--input", os.fspath(input), "--out", os.fspath(out)]
    for k, v in options.items():
        args += _option_words(k, v)
    r = json.loads(_skelfuse.import_dataset(args))
    return ImportReport(dataset=Dataset(out), summary=r["summary"], split_note=r["split_note"], absent_views=r["absent_views"], skipped=r["skipped"], seconds=r["seconds"])


@dataclass(frozen=True)
class Hand:
    """One hand: ``side`` ("left"/"right", the person's own), ``score`` (presence 0-1),
    ``landmarks`` float32 ``[21, 3]`` (x, y in pixels, z as MediaPipe scales it), ``world``
    float32 ``[21, 3]`` in metres (in the hand's frame, or the body's where 3D wrists were
    given), ``filled`` (copied from an earlier frame)."""

    side: str
    score: float
    landmarks: np.ndarray
    world: np.ndarray
    filled: bool = False


@dataclass(frozen=True)
class FrameHands:
    """A frame's hands, as one line of ``skelfuse hands`` output."""

    frame: str
    width: int
    height: int
    world_frame: str
    hands: List[Hand] = field(default_factory=list)
    raw: Dict[str, Any] = field(default_factory=dict, repr=False)
    #: The frame's number in its recording: a video's frame index from 0, a frame file's number
    #: in its name (else its position); None for an image array on its own.
    number: Optional[int] = None

    def hand(self, side: str) -> Optional[Hand]:
        """The hand of ``side`` ("left" or "right"), if found."""
        return next((h for h in self.hands if h.side == side), None)


def _frame(line: str) -> FrameHands:
    d = json.loads(line)
    hands = [
        Hand(
            side=h["side"],
            score=float(h["score"]),
            landmarks=np.asarray(h["landmarks"], dtype=np.float32).reshape(-1, 3),
            world=np.asarray(h.get("world", []), dtype=np.float32).reshape(-1, 3),
            filled=bool(h.get("filled", False)),
        )
        for h in d["hands"]
    ]
    return FrameHands(frame=d["frame"], width=d["width"], height=d["height"], world_frame=d.get("world_frame", "hand"), hands=hands, raw=d, number=d.get("number"))


Wrists = Mapping[str, Sequence[float]]


def _wrists(w: Optional[Wrists]):
    if w is None:
        return None
    unknown = set(w) - {"left", "right", "left_3d", "right_3d"}
    if unknown:
        raise ValueError(f"body wrists: unknown keys {sorted(unknown)}; valid: left, right (pixels), left_3d, right_3d (metres)")

    def get(k, n):
        v = w.get(k)
        if v is None:
            return None
        v = [float(x) for x in v]
        if len(v) != n:
            raise ValueError(f"body wrists: {k} has {len(v)} values, expected {n}")
        return v

    return (get("left", 2), get("right", 2), get("left_3d", 3), get("right_3d", 3))


_VIDEO_EXTENSIONS = (".mp4", ".avi", ".mkv", ".mov", ".webm", ".m4v", ".mpg", ".mpeg")
_FRAME_EXTENSIONS = (".png", ".jpg", ".jpeg")


class HandEstimator:
    """MediaPipe's palm detection and hand landmark models, run as ``skelfuse hands`` runs them.

    ``models``: folder of the ONNX models (default ``SKELFUSE_HAND_MODELS``, else
    ``~/.cache/skelfuse/hand-models``; ``scripts/hand-models.sh`` fetches them). ``runtime``:
    ``"auto"`` (ONNX Runtime where ``ORT_DYLIB_PATH`` names it, else tract), ``"tract"`` or
    ``"ort"``. ``model``: ``"full"`` or ``"lite"``. ``crop`` and ``max_dist`` (pixels; default
    300 and 100, the command's) are the patch around each body wrist palms are looked for in
    and the largest wrist distance of a hand assigned to a side; ``mirrored`` keeps MediaPipe's selfie handedness labels.
    """

    def __init__(
        self,
        models: Optional[PathLike] = None,
        runtime: Optional[str] = None,
        model: str = "full",
        threads: int = 0,
        crop: Optional[int] = None,
        max_dist: Optional[float] = None,
        mirrored: bool = False,
    ):
        self._native = _skelfuse.NativeHands(None if models is None else os.fspath(models), model, runtime or "auto", int(threads), None if crop is None else int(crop), None if max_dist is None else float(max_dist), bool(mirrored))

    @property
    def runtime(self) -> str:
        """The inference library in use: "ort" or "tract"."""
        return self._native.runtime

    def estimate(self, image: Union[np.ndarray, PathLike], body_wrists: Optional[Wrists] = None) -> FrameHands:
        """The hands in one image (``H x W x 3`` uint8 RGB array, or a PNG / JPEG file), each
        frame on its own (static mode). ``body_wrists``: ``{"left": (x, y), "right": (x, y)}``
        in pixels (palms are then looked for around them and hands assigned to the nearer
        wrist), optionally ``"left_3d"``/``"right_3d"`` in metres to place the world landmarks
        in the body's frame."""
        return _frame(self._native.estimate(_image_arg(image), _wrists(body_wrists)))

    def estimate_video(
        self,
        video: Union[PathLike, Iterable[Union[np.ndarray, PathLike]]],
        body_wrists: Optional[Sequence[Optional[Wrists]]] = None,
        fill: bool = True,
    ) -> List[FrameHands]:
        """The hands of consecutive frames, tracked from frame to frame (MediaPipe's video
        mode), as ``skelfuse hands`` does for a video: ``video`` is a video file (streamed from
        ffmpeg, which must be installed; its frames are named ``frame_000001.png``, ...), a
        folder of PNG / JPEG frames (in name order), or a sequence of images / frame files.
        ``body_wrists``: one entry (or None) per frame. ``fill`` copies a missing hand from the
        frame before, marked ``filled``."""
        wrists = None if body_wrists is None else [_wrists(w) for w in body_wrists]
        frames = _video_frames(video)
        if frames is None:
            text = self._native.estimate_video_file(os.fspath(video), wrists, bool(fill))
        else:
            text = self._native.estimate_video(frames, wrists, bool(fill))
        return [_frame(line) for line in text.splitlines() if line]


def _video_frames(video: Any) -> Optional[List[Any]]:
    """The frames of a folder or a sequence (None for a video file, which is streamed)."""
    if isinstance(video, (str, os.PathLike)):
        path = Path(video)
        if path.is_dir():
            frames: List[Any] = sorted(str(p) for p in path.iterdir() if p.suffix.lower() in _FRAME_EXTENSIONS)
            if not frames:
                raise HandsError(f"{path}: no PNG or JPEG frames")
            return frames
        if path.is_file():
            return None
        raise HandsError(f"{path}: no such folder or video")
    return [_image_arg(f) for f in video]


class PoseEstimator:
    """MediaPipe Pose (legacy ``mp.solutions.pose``, model_complexity 1), run as ``skelfuse
    pose`` runs it. Each frame is a dict as a line of ``skelfuse pose`` output: ``frame``,
    ``width``, ``height`` and ``pose``: None, or ``{"score", "landmarks": [[x, y, z,
    visibility, presence] x 33], "world": [[x, y, z] x 33]}`` (pixels; world landmarks in
    metres). ``models`` and ``runtime`` as for :class:`HandEstimator`; ``smoothing`` filters
    the landmarks in video mode as MediaPipe's ``smooth_landmarks``;
    ``min_detection_confidence`` and ``min_tracking_confidence`` are MediaPipe's."""

    _holistic = False

    def __init__(
        self,
        models: Optional[PathLike] = None,
        runtime: Optional[str] = None,
        smoothing: bool = True,
        min_detection_confidence: float = 0.5,
        min_tracking_confidence: float = 0.5,
    ):
        self._native = _skelfuse.NativePose(None if models is None else os.fspath(models), runtime or "auto", self._holistic, bool(smoothing), float(min_detection_confidence), float(min_tracking_confidence))

    @property
    def runtime(self) -> str:
        """The inference library in use: "ort" or "tract"."""
        return self._native.runtime

    def estimate(self, image: Union[np.ndarray, PathLike]) -> Dict[str, Any]:
        """One image (``H x W x 3`` uint8 RGB array, or a PNG / JPEG file) on its own
        (MediaPipe's static image mode)."""
        return json.loads(self._native.estimate(_image_arg(image)))

    def estimate_video(self, video: Union[PathLike, Iterable[Union[np.ndarray, PathLike]]]) -> List[Dict[str, Any]]:
        """Consecutive frames in video mode (each frame's region from the previous frame's
        landmarks): a video file (streamed from ffmpeg; frames named ``frame_000001.png``, ...),
        a folder of PNG / JPEG frames (in name order), or a sequence of images / frame files."""
        frames = _video_frames(video)
        text = self._native.estimate_video_file(os.fspath(video)) if frames is None else self._native.estimate_video(frames)
        return [json.loads(line) for line in text.splitlines() if line]


class HolisticEstimator(PoseEstimator):
    """MediaPipe Holistic's body and hands (legacy ``mp.solutions.holistic`` without the face),
    run as ``skelfuse holistic`` runs it: the frames of :class:`PoseEstimator` with ``hands``
    added, a list of ``{"side", "score", "landmarks": [[x, y, z] x 21], "world": [[x, y, z] x
    21]}`` (the person's own sides; pixels, and metres around the hand)."""

    _holistic = True


def _onnxruntime_library() -> None:
    """Points ``ORT_DYLIB_PATH`` at the ``onnxruntime`` wheel's library where it names none and
    the wheel is installed (ONNX Runtime is loaded from that path)."""
    if os.environ.get("ORT_DYLIB_PATH"):
        return
    import importlib.util

    spec = importlib.util.find_spec("onnxruntime")
    if spec is None or not spec.submodule_search_locations:
        return
    capi = Path(list(spec.submodule_search_locations)[0]) / "capi"
    libs = sorted(capi.glob("libonnxruntime.so*")) + sorted(capi.glob("libonnxruntime*.dylib")) + sorted(capi.glob("onnxruntime.dll"))
    if libs:
        os.environ["ORT_DYLIB_PATH"] = os.fspath(libs[0])


class Recognizer:
    """A run exported as ONNX (``skelfuse export --run RUN --format onnx``, on the training
    machine) recognizing actions inside this process: no libtorch, no subprocess. Frames are pose
    or holistic estimates, dicts as :class:`PoseEstimator` / :class:`HolisticEstimator` give them
    (or lines of ``skelfuse pose`` / ``holistic``); each completed window is a dict as ``skelfuse
    recognize`` prints it: ``{"first_frame", "last_frame", "frames", "time", "top": [{"class",
    "probability"}, ...]}``, the same windows and classes, and probabilities within 1e-4 of the
    command's on libtorch.

    ``runtime``: ``"ort"`` (ONNX Runtime: the library ``ORT_DYLIB_PATH`` names, else the
    ``onnxruntime`` wheel's where it is installed), ``"tract"`` (pure Rust) or ``"auto"``
    (ONNX Runtime where its library loads, else tract). ``window``, ``stride``, ``top`` and
    ``fps`` as ``skelfuse recognize``'s options (``fps``: of the frames pushed; for a video
    its own frame rate by default, else 30). ``models`` and ``pose_runtime``: the pose and
    hand models for :meth:`recognize` of a video or frames, as :class:`PoseEstimator`'s
    ``models`` and ``runtime``."""

    def __init__(
        self,
        run: PathLike,
        *,
        window: int = 48,
        stride: int = 8,
        top: int = 3,
        fps: Optional[float] = None,
        runtime: str = "auto",
        models: Optional[PathLike] = None,
        pose_runtime: Optional[str] = None,
    ):
        if runtime in ("auto", "ort"):
            _onnxruntime_library()
        self._args = (os.fspath(run), runtime, int(window), int(stride), int(top))
        self._fps = fps
        self._models = models
        self._pose_runtime = pose_runtime
        self._native = self._new(30.0 if fps is None else float(fps))

    def _new(self, fps: float) -> Any:
        run, runtime, window, stride, top = self._args
        return _skelfuse.NativeRecognizer(run, runtime, window, stride, fps, top)

    @property
    def runtime(self) -> str:
        """What runs the model: "ort" or "tract"."""
        return self._native.runtime

    @property
    def estimation(self) -> str:
        """The estimation the run's views come from: "pose", or "holistic" where it reads hands."""
        return self._native.estimation

    @property
    def classes(self) -> List[str]:
        """The run's classes."""
        return list(self._native.classes)

    def push(self, frame: Union[Mapping[str, Any], str]) -> Optional[Dict[str, Any]]:
        """The next frame (a dict, or a JSON line); the window it completes, if one is due."""
        line = frame if isinstance(frame, str) else json.dumps(frame)
        out = self._native.push(line)
        return None if out is None else json.loads(out)

    def recognize(
        self,
        video: Optional[PathLike] = None,
        *,
        frames: Optional[PathLike] = None,
        skeletons: Optional[PathLike] = None,
    ) -> Iterator[Dict[str, Any]]:
        """The windows of a video file, a folder of frames, or the lines of ``skelfuse pose`` /
        ``holistic`` (``skeletons``), from their first frame (the frames pushed before are
        left out). A video or frames are estimated in video mode first, as ``skelfuse
        recognize`` estimates them."""
        inputs = [p for p in (video, frames, skeletons) if p is not None]
        if len(inputs) != 1:
            raise ValueError("give exactly one of video, frames or skeletons")
        fps = self._fps
        if fps is None and video is not None:
            fps = _skelfuse.video_frame_rate(os.fspath(video))
        self._native = self._new(30.0 if fps is None else float(fps))
        if skeletons is not None:
            with open(skeletons) as f:
                estimates: Iterable[Any] = [line for line in f if line.strip()]
        else:
            est_cls = HolisticEstimator if self.estimation == "holistic" else PoseEstimator
            source = video if video is not None else frames
            if video is not None and not Path(video).is_file():
                raise SkelfuseError(f"{os.fspath(video)}: no such video file")
            estimates = est_cls(self._models, self._pose_runtime).estimate_video(source)
        for e in estimates:
            w = self.push(e)
            if w is not None:
                yield w


def _skelfuse_command(binary: Optional[PathLike]) -> str:
    """The skelfuse command: ``binary``, else ``$SKELFUSE_BIN``, else ``skelfuse`` on the PATH."""
    import shutil

    exe = binary or os.environ.get("SKELFUSE_BIN") or shutil.which("skelfuse")
    if not exe or not Path(exe).exists():
        raise SkelfuseError(
            "skelfuse.recognize runs the skelfuse command, which holds the run's model (libtorch): "
            "build it (cargo build --release -p skelfuse) and pass binary=..., set SKELFUSE_BIN, or put it on the PATH"
        )
    return os.fspath(exe)


def recognize(
    run: PathLike,
    video: Optional[PathLike] = None,
    *,
    frames: Optional[PathLike] = None,
    skeletons: Optional[PathLike] = None,
    window: int = 48,
    stride: int = 8,
    top: int = 3,
    fps: Optional[float] = None,
    models: Optional[PathLike] = None,
    runtime: Optional[str] = None,
    binary: Optional[PathLike] = None,
) -> Iterator[Dict[str, Any]]:
    """Recognizes actions with the trained run ``run`` in a video file (or a folder of
    ``frames``, or the ``skeletons`` lines of ``skelfuse pose`` / ``holistic``), as ``skelfuse
    recognize`` does: yields one dict per window as it is predicted, ``{"first_frame",
    "last_frame", "frames", "time": [start, end] (seconds), "top": [{"class", "probability"},
    ...]}``.

    A run exported as ONNX (its ``model.onnx``) runs in this process on ONNX Runtime or tract
    (:class:`Recognizer`) unless ``binary`` is given; otherwise the model runs in the
    ``skelfuse`` command (this package holds no libtorch): ``binary``, else ``$SKELFUSE_BIN``,
    else ``skelfuse`` on the PATH. Its error (a video that does not decode, a run whose views a
    video cannot give) is raised as :class:`SkelfuseError` with the command's message."""
    import subprocess

    if binary is None and (Path(run) / "model.onnx").exists():
        rec = Recognizer(run, window=window, stride=stride, top=top, fps=fps, models=models, pose_runtime=runtime)
        yield from rec.recognize(video, frames=frames, skeletons=skeletons)
        return

    inputs = [(flag, p) for flag, p in (("--video", video), ("--frames", frames), ("--skeletons", skeletons)) if p is not None]
    if len(inputs) != 1:
        raise ValueError("give exactly one of video, frames or skeletons")
    cmd = [_skelfuse_command(binary), "recognize", "--run", os.fspath(run), inputs[0][0], os.fspath(inputs[0][1])]
    cmd += ["--window", str(int(window)), "--stride", str(int(stride)), "--top", str(int(top)), "--quiet"]
    if fps is not None:
        cmd += ["--fps", str(float(fps))]
    if models is not None:
        cmd += ["--models", os.fspath(models)]
    if runtime is not None:
        cmd += ["--runtime", runtime]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        assert proc.stdout is not None
        for line in proc.stdout:
            if line.strip():
                yield json.loads(line)
        err = proc.stderr.read() if proc.stderr else ""
        if proc.wait() != 0:
            raise SkelfuseError(err.strip().removeprefix("error: ") or f"skelfuse recognize failed ({proc.returncode})")
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def _image_arg(image: Any) -> Any:
    if isinstance(image, np.ndarray):
        if image.dtype != np.uint8 or image.ndim != 3 or image.shape[2] != 3:
            raise ValueError(f"an image is an (H, W, 3) uint8 RGB array; got {image.dtype} {image.shape}")
        return np.ascontiguousarray(image)
    if isinstance(image, (str, os.PathLike)):
        return os.fspath(image)
    raise ValueError(f"an image is an (H, W, 3) uint8 array or a file path, not {type(image).__name__}")


def segment_metrics(truth: Sequence[Any], prediction: Sequence[Any], background: Any = None, fps: float = 30.0) -> Dict[str, Any]:
    """Temporal segmentation metrics of per-frame labels, as MS-TCN's evaluation defines them.

    ``truth`` and ``prediction`` are the labels of one recording (a sequence of class names or
    integers, one per frame) or a list of such recordings, scored together. ``background``
    (a label, e.g. ``"background"`` or ``0``) is left out of the segmental scores; None keeps
    every class. ``fps`` turns false starts into a rate.

    Returns percentages ``mof`` (frame-wise accuracy over all frames), ``edit`` (segmental edit
    score, averaged over recordings), ``f1@10``, ``f1@25``, ``f1@50`` (from true/false
    positives summed over recordings), ``class_recall`` ({label: percent of its true frames
    predicted right}), ``class_f1@10``, ``class_f1@25``, ``class_f1@50`` ({label: F1 of its
    segments alone}, the background left out), the online figures ``delay_mean``, ``delay_median`` (frames from a true
    segment's start to its class's first prediction inside it; None where none was found),
    ``missed`` and ``true_segments`` (counts), ``false_starts_per_minute``, and ``recordings``,
    ``frames``.
    """
    def plain(label: Any) -> Any:
        return label.item() if isinstance(label, np.generic) else label

    def recordings(x: Any) -> List[List[Any]]:
        x = list(x)
        if x and not isinstance(x[0], (str, bytes)) and isinstance(x[0], Iterable):
            return [[plain(label) for label in r] for r in x]
        return [[plain(label) for label in x]]

    t, p = recordings(truth), recordings(prediction)
    bg = None if background is None else plain(background)
    # Class indices in order of first appearance; the native side checks the recordings' counts.
    names = list(dict.fromkeys([label for r in t + p for label in r] + ([] if bg is None else [bg])))
    index = {name: i for i, name in enumerate(names)}
    ints = lambda rs: [[index[label] for label in r] for r in rs]
    m = dict(_skelfuse.segment_metrics(ints(t), ints(p), len(names), None if bg is None else index[bg], float(fps)))
    m["class_recall"] = {names[i]: v for i, v in enumerate(m["class_recall"]) if v is not None}
    for k in (10, 25, 50):
        m[f"class_f1@{k}"] = {names[i]: v for i, v in enumerate(m[f"class_f1@{k}"]) if v is not None}
    return m
