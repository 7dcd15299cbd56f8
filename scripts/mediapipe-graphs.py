"""Prints the MediaPipe graphs compiled into an installed mediapipe wheel, as text, so that
skelfuse's pose and holistic pipelines can be checked against the settings the wheel really
runs (the pbtxt files in MediaPipe's repository have changed since 0.10.21):

    python3 -m venv /tmp/mp && /tmp/mp/bin/pip install mediapipe==0.10.21
    /tmp/mp/bin/python scripts/mediapipe-graphs.py PoseLandmarkFiltering PoseDetectionCpu ...

Subgraphs (PoseLandmarkCpu, PoseLandmarkFiltering, HandLandmarksFromPoseCpu, ...) are stored in
`mediapipe/python/_framework_bindings*.so` as serialized CalculatorGraphConfig messages. For
each name given, this finds the message whose `type` field is that name (the field is written
last) by trying start offsets before it until a parse re-serializes to the same bytes, and prints
it with the options' extensions named.
"""
import glob
import importlib
import os
import pkgutil
import re
import sys

import mediapipe
from mediapipe.framework import calculator_pb2


def main():
    # Every options message registered, so that the extensions print by name.
    for m in pkgutil.walk_packages(mediapipe.__path__, "mediapipe."):
        if m.name.endswith("_pb2") and ".tasks." not in m.name:
            try:
                importlib.import_module(m.name)
            except Exception:
                pass
    (so,) = glob.glob(os.path.join(os.path.dirname(mediapipe.__file__), "python", "_framework_bindings*.so"))
    data = open(so, "rb").read()
    for name in sys.argv[1:]:
        want = name.encode()
        found = None
        # Field 20 (`type`), length-delimited: tag bytes 0xa2 0x01, then the length.
        for mt in re.finditer(b"\xa2\x01" + bytes([len(want)]) + re.escape(want), data):
            end = mt.end()
            for start in range(end - 3, max(0, end - 30000), -1):
                if data[start] != 0x0A:  # field 1 (`node`)
                    continue
                g = calculator_pb2.CalculatorGraphConfig()
                try:
                    g.ParseFromString(data[start:end])
                except Exception:
                    continue
                if g.SerializeToString() == data[start:end] and g.type == name and g.node:
                    found = g
        print(f"# {name} (mediapipe {mediapipe.__version__})")
        print(found if found is not None else "not found")


if __name__ == "__main__":
    main()
