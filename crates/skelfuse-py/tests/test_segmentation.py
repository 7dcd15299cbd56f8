"""skelfuse.segment_metrics against the independent reference of skelfuse-core's tests."""

import json
from pathlib import Path

import numpy as np
import pytest

import skelfuse

REFERENCE = Path(__file__).resolve().parents[2] / "skelfuse-core" / "tests" / "fixtures" / "segmentation_reference.json"


def test_metrics_equal_the_reference_with_integer_labels():
    for case in json.loads(REFERENCE.read_text())["cases"]:
        truth = [r["truth"] for r in case["recordings"]]
        pred = [r["pred"] for r in case["recordings"]]
        m = skelfuse.segment_metrics(truth, pred, background=case["background"], fps=case["fps"])
        want = case["expected"]
        for k in ["mof", "edit", "f1@10", "f1@25", "f1@50", "false_starts_per_minute"]:
            assert m[k] == pytest.approx(want[k], abs=1e-9), (case["name"], k)
        assert m["missed"] == want["missed"], case["name"]
        for c, v in enumerate(want["class_recall"]):
            if v is not None:
                assert m["class_recall"][c] == pytest.approx(v, abs=1e-9), (case["name"], c)
        for c, v in enumerate(want["class_f1"]):
            for j, k in enumerate((10, 25, 50)):
                if v is None:
                    assert c not in m[f"class_f1@{k}"], (case["name"], c)
                else:
                    assert m[f"class_f1@{k}"][c] == pytest.approx(v[j], abs=1e-9), (case["name"], c, k)


def test_class_names_and_one_recording():
    truth = ["idle"] * 3 + ["screw"] * 4 + ["idle"] * 3
    pred = np.array(["idle"] * 5 + ["screw"] * 2 + ["idle"] * 3)
    m = skelfuse.segment_metrics(truth, pred, background="idle")
    assert m["recordings"] == 1 and m["frames"] == 10
    assert m["mof"] == pytest.approx(80.0)
    assert m["edit"] == 100.0 and m["f1@25"] == 100.0 and m["f1@50"] == 100.0
    assert m["delay_mean"] == 2 and m["missed"] == 0
    assert m["class_recall"] == {"idle": 100.0, "screw": 50.0}
    assert m["class_f1@25"] == {"screw": 100.0}


def test_bad_input_names_the_recording():
    with pytest.raises(ValueError, match="recording 1"):
        skelfuse.segment_metrics([[0, 1], [0, 1, 1]], [[0, 1], [0, 1]])
    with pytest.raises(ValueError, match="predicted recordings"):
        skelfuse.segment_metrics([[0, 1], [1]], [[0, 1]])
