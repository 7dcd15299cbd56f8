"""Rewrites a TFLite model whose weights are stored sparse (DENSIFY operators) with those
weights stored dense, so that tf2onnx, which cannot read sparse tensors, converts it:

    python densify-tflite.py IN.tflite OUT.tflite

Each DENSIFY operator's sparse input (dense leading dimensions, the last one in CSR form, no
blocks: the form MediaPipe's models use; any other is refused) is expanded into a dense tensor,
the operator is removed and its users read that tensor. Nothing else changes. The script checks
that TensorFlow Lite's interpreter gives the same outputs for both models on a random input.
Used by scripts/hand-models.sh for MediaPipe's pose_detection.tflite, in the throw-away venv
that has tensorflow-cpu.
"""
import sys

import numpy as np
import tensorflow as tf
from tensorflow.lite.python import schema_py_generated as schema


def main():
    src, dst = sys.argv[1], sys.argv[2]
    buf = open(src, "rb").read()
    model = schema.ModelT.InitFromPackedBuf(buf, 0)
    codes = [c.builtinCode if c.builtinCode else c.deprecatedBuiltinCode for c in model.operatorCodes]
    densify = [i for i, c in enumerate(codes) if c == schema.BuiltinOperator.DENSIFY]
    (graph,) = model.subgraphs
    replaced = {}
    kept = []
    for op in graph.operators:
        if op.opcodeIndex not in densify:
            kept.append(op)
            continue
        (i_in,), (i_out,) = op.inputs, op.outputs
        t = graph.tensors[i_in]
        dense = expand(t, model.buffers[t.buffer].data)
        t.sparsity = None
        t.shape = list(dense.shape)
        b = schema.BufferT()
        b.data = np.frombuffer(dense.tobytes(), dtype=np.uint8)
        model.buffers.append(b)
        t.buffer = len(model.buffers) - 1
        replaced[i_out] = i_in
    for op in kept:
        op.inputs = [replaced.get(i, i) for i in op.inputs]
    graph.operators = kept
    builder = __import__("flatbuffers").Builder(len(buf) * 2)
    builder.Finish(model.Pack(builder), file_identifier=b"TFL3")
    open(dst, "wb").write(builder.Output())
    diff = max_output_difference(src, dst)
    if not diff < 1e-3:
        sys.exit(f"{dst}: outputs differ from {src} by {diff}")
    print(f"{dst}: {len(replaced)} DENSIFY operators replaced by dense tensors (outputs within {diff:.1e})")


DTYPES = {schema.TensorType.FLOAT32: np.float32, schema.TensorType.FLOAT16: np.float16, schema.TensorType.INT8: np.int8}


def vector(v):
    """The values of a sparse index vector (Int32Vector, Uint16Vector or Uint8Vector)."""
    return np.asarray(v.values, dtype=np.int64)


def expand(t, data):
    """The dense array of sparse tensor `t` whose values are the bytes `data`."""
    sp = t.sparsity
    dims = sp.dimMetadata
    shape = [int(s) for s in t.shape]
    ok = (sp.blockMap is None or len(sp.blockMap) == 0) and list(sp.traversalOrder) == list(range(len(shape)))
    ok = ok and all(d.format == schema.DimensionType.DENSE for d in dims[:-1]) and dims[-1].format == schema.DimensionType.SPARSE_CSR
    if not ok:
        sys.exit(f"tensor {t.name}: a sparse layout this script does not expand")
    values = np.frombuffer(bytes(bytearray(data)), dtype=DTYPES[t.type])
    segments, indices = vector(dims[-1].arraySegments), vector(dims[-1].arrayIndices)
    rows = int(np.prod(shape[:-1]))
    out = np.zeros((rows, shape[-1]), dtype=values.dtype)
    for r in range(rows):
        for k in range(segments[r], segments[r + 1]):
            out[r, indices[k]] = values[k]
    return out.reshape(shape)


def max_output_difference(a, b):
    x = np.random.RandomState(0).rand(*tf.lite.Interpreter(model_path=a).get_input_details()[0]["shape"]).astype(np.float32) * 2 - 1
    outs = []
    for p in [a, b]:
        it = tf.lite.Interpreter(model_path=p)
        it.allocate_tensors()
        it.set_tensor(it.get_input_details()[0]["index"], x)
        it.invoke()
        outs.append([it.get_tensor(d["index"]) for d in it.get_output_details()])
    return max(float(np.abs(u - v).max()) for u, v in zip(*outs))


if __name__ == "__main__":
    main()
