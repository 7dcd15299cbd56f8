"""Removes outputs from an ONNX model, and every node only they need:

    python drop-onnx-outputs.py IN.onnx OUT.onnx SHAPE...

SHAPE is an output's shape as written by ONNX (for example 1x256x256x1); every output of that
shape is dropped, and the script refuses where none or all would go. The outputs kept are
computed by the same nodes as before, so their values do not change. Used by
scripts/hand-models.sh on pose_landmark_full.onnx: skelfuse does not read the pose's
segmentation mask (MediaPipe computes it even with enable_segmentation off), and its decoder is
about a third of the model's time. Runs in the throw-away venv that has tf2onnx (and with it
the onnx package).
"""
import sys

import onnx
import onnx.utils


def shape_of(value):
    return "x".join(str(d.dim_value) if d.HasField("dim_value") else "?" for d in value.type.tensor_type.shape.dim)


def main():
    src, dst, drop = sys.argv[1], sys.argv[2], set(sys.argv[3:])
    model = onnx.load(src)
    outputs = [(o.name, shape_of(o)) for o in model.graph.output]
    kept = [name for name, shape in outputs if shape not in drop]
    if len(kept) == len(outputs) or not kept:
        sys.exit(f"{src}: outputs {outputs}; dropping shapes {sorted(drop)} would leave {kept}")
    inputs = [i.name for i in model.graph.input if i.name not in {t.name for t in model.graph.initializer}]
    onnx.utils.extract_model(src, dst, inputs, kept)
    onnx.checker.check_model(onnx.load(dst))
    print(f"{dst}: kept outputs {kept} of {[n for n, _ in outputs]}")


if __name__ == "__main__":
    main()
