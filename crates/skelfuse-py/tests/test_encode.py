"""Python encodings equal, bit for bit, what `skelfuse encode --save` writes (the tensors the
model receives), for every fusion variant, on the synthetic data and the shared recordings."""

import os
import threading
import time

import numpy as np
import pytest
from safetensors.numpy import load_file

import skelfuse

VARIANTS = [f for f in skelfuse.FUSIONS]


def cli_images(cli, data, clip, fusion, size, tmp_path, select=None, range="byte"):
    out = tmp_path / f"{fusion}-{clip.strip('#')}.safetensors"
    args = ["encode", "--data", data, "--clip", clip, "--fusion", fusion, "--size", size, "--range", range, "--save", out]
    if select:
        args += ["--select", select]
    cli(*args)
    return load_file(str(out))


def as_tuple(images):
    return images if isinstance(images, tuple) else (images,)


def check_equal(py_images, cli_tensors, fusion, where):
    names = skelfuse_image_names(fusion)
    py_images = as_tuple(py_images)
    assert sorted(cli_tensors) == sorted(names), where
    assert len(py_images) == len(names), where
    for name, im in zip(names, py_images):
        want = cli_tensors[name]
        assert im.dtype == np.float32 and want.dtype == np.float32, where
        assert im.shape == want.shape, f"{where} {name}: {im.shape} vs {want.shape}"
        # Bitwise: the same float32 values, not merely close ones.
        assert np.array_equal(im.view(np.uint32), want.view(np.uint32)), f"{where} {name}: values differ"


def skelfuse_image_names(fusion):
    names = {"multi2": ["body", "hands"], "multi3": ["body", "left", "right"], "graph-body": ["skeleton"], "graph-fused": ["skeleton"]}
    return names.get(fusion, ["image"])


@pytest.mark.parametrize("fusion", VARIANTS)
def test_every_fusion_equals_the_cli_on_synthetic_data(cli, synth_dir, tmp_path, fusion):
    ds = skelfuse.Dataset(synth_dir)
    for clip in (0, len(ds) - 1):
        for rng in ("byte", "unit"):
            py = ds.encode(clip, fusion=fusion, size=48, range=rng)
            check_equal(py, cli_images(cli, synth_dir, f"#{clip}", fusion, 48, tmp_path, range=rng), fusion, f"synthetic #{clip} {rng}")


@pytest.mark.parametrize("fusion", VARIANTS)
def test_every_fusion_equals_the_cli_on_bisindo7(cli, bisindo7, tmp_path, fusion):
    ds = skelfuse.Dataset(bisindo7)
    for clip in (0, 123, len(ds) - 1):
        py = ds.encode(clip, fusion=fusion, size=64)
        check_equal(py, cli_images(cli, bisindo7, f"#{clip}", fusion, 64, tmp_path), fusion, f"bisindo7 #{clip}")


def test_body_equals_the_cli_on_msr_action3d(cli, msr, tmp_path):
    ds = skelfuse.Dataset(msr)
    for clip in (0, 200, len(ds) - 1):
        check_equal(ds.encode(clip, fusion="body", size=64), cli_images(cli, msr, f"#{clip}", "body", 64, tmp_path), "body", f"msr #{clip}")
    with pytest.raises(skelfuse.DataError, match="no hand views"):
        ds.encode(0, fusion="stacked-s4")


def test_encode_split_is_every_clip_encoded_in_order(synth_dir):
    ds = skelfuse.Dataset(synth_dir)
    for fusion in ("stacked-s4", "multi3"):
        images, labels = ds.encode_split("val", fusion=fusion, size=32)
        idx = ds.splits["val"]
        assert labels.dtype == np.int64 and list(labels) == [ds.info(i).label for i in idx]
        for n, i in enumerate(idx):
            for batch, one in zip(as_tuple(images), as_tuple(ds.encode(i, fusion=fusion, size=32))):
                assert batch.shape[0] == len(idx)
                assert np.array_equal(batch[n], one)
        one_thread, _ = ds.encode_split("val", fusion=fusion, size=32, threads=1)
        for a, b in zip(as_tuple(images), as_tuple(one_thread)):
            assert np.array_equal(a, b)


def test_encode_split_releases_the_gil(synth_dir):
    """While encode_split runs, other Python threads run: a counter thread advances."""
    ds = skelfuse.Dataset(synth_dir)
    ds.encode_split("train", fusion="stacked-s8", size=128, threads=1)  # warm the page cache
    ticks = []
    stop = threading.Event()

    def count():
        while not stop.is_set():
            ticks.append(time.perf_counter())
            time.sleep(0.001)

    done = []

    def encode():
        t0 = time.perf_counter()
        for _ in range(3):
            ds.encode_split("train", fusion="stacked-s8", size=128, threads=1)
        done.append((t0, time.perf_counter()))

    counter = threading.Thread(target=count)
    counter.start()
    worker = threading.Thread(target=encode)
    worker.start()
    worker.join()
    stop.set()
    counter.join()
    t0, t1 = done[0]
    during = [t for t in ticks if t0 < t < t1]
    # Held GIL: no tick while the native call runs (one call lasts well over 10 ms).
    assert len(during) > 0.3 * (t1 - t0) / 0.0012, f"{len(during)} ticks in {t1 - t0:.3f} s"


def os_threads():
    """The threads of this process, as Linux lists them."""
    return len(os.listdir("/proc/self/task"))


@pytest.mark.skipif(not os.path.isdir("/proc/self/task"), reason="needs Linux's /proc/self/task")
@pytest.mark.parametrize("threads", [1, 2, 3])
def test_encode_clips_splits_the_work_over_its_threads(synth_dir, threads):
    """`threads=N` encodes on N threads of its own at once (the work split, not queued on one):
    a watcher thread, free to run while the native call holds no GIL, sees the process's
    thread count rise by N and never more. On a loaded machine the watcher may not be scheduled
    while a short call runs, so the call is repeated (up to 20 times) until it has been seen at
    its full count; the count never exceeding N is checked over every look. How much faster
    that is depends on the machine's cores and is not asserted here."""
    ds = skelfuse.Dataset(synth_dir)
    clips = ds.splits["train"] * 16
    assert len(clips) >= threads
    base = os_threads()
    want = base + 1 + threads  # base + the watcher + the encoding threads (the caller waits).
    seen = []
    stop = threading.Event()

    def watch():
        while not stop.is_set():
            seen.append(os_threads())

    watcher = threading.Thread(target=watch)
    watcher.start()
    while not seen:
        time.sleep(0.001)
    calls = 0
    while calls < 20 and (not seen or max(seen) < want):
        ds.encode_clips(clips, fusion="stacked-s8", size=224, threads=threads)
        calls += 1
    stop.set()
    watcher.join()
    assert max(seen) == want, f"{max(seen) - base - 1} encoding threads seen, {len(seen)} looks over {calls} calls"


def test_bad_arguments_say_what_is_valid(synth_dir):
    ds = skelfuse.Dataset(synth_dir)
    with pytest.raises(ValueError, match="stacked-s4"):
        ds.encode(0, fusion="stackd")
    with pytest.raises(ValueError, match="byte"):
        ds.encode(0, range="float")
    with pytest.raises(ValueError, match="body3d"):
        ds.encode(0, select="body4d")
    with pytest.raises(IndexError):
        ds.encode(len(ds))
    with pytest.raises(skelfuse.DataError, match="no split"):
        ds.encode_split("holdout")
    with pytest.raises(skelfuse.DataError, match="unknown clip"):
        ds.info("no-such-clip")
