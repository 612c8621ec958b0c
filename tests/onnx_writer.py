"""A minimal ONNX file writer for the tests: the protobuf wire format of ModelProto, by hand.

``torch.onnx.export`` needs the ``onnx`` package (and the dynamo exporter ``onnxscript``), which
the project does not depend on; this writes the few messages a YOLO-layout model needs."""
from __future__ import annotations

import numpy as np

FLOAT, INT64 = 1, 7


def _varint(value: int) -> bytes:
    out = bytearray()
    value &= (1 << 64) - 1
    while True:
        byte = value & 0x7F
        value >>= 7
        out.append(byte | (0x80 if value else 0))
        if not value:
            return bytes(out)


def _key(field: int, wire: int) -> bytes:
    return _varint(field << 3 | wire)


def _int(field: int, value: int) -> bytes:
    return _key(field, 0) + _varint(value)


def _bytes(field: int, value: bytes | str) -> bytes:
    raw = value.encode() if isinstance(value, str) else value
    return _key(field, 2) + _varint(len(raw)) + raw


def tensor(name: str, array: np.ndarray) -> bytes:
    kind = INT64 if array.dtype == np.int64 else FLOAT
    data = array.astype("<i8" if kind == INT64 else "<f4").tobytes()
    return b"".join(_int(1, d) for d in array.shape) + _int(2, kind) + _bytes(8, name) + _bytes(9, data)


def _attribute_int(name: str, value: int) -> bytes:
    return _bytes(1, name) + _int(3, value) + _int(20, 2)  # type INT


def node(op: str, inputs: list[str], outputs: list[str], **ints: int) -> bytes:
    body = b"".join(_bytes(1, i) for i in inputs) + b"".join(_bytes(2, o) for o in outputs)
    body += _bytes(3, f"{op}_{outputs[0]}") + _bytes(4, op)
    body += b"".join(_bytes(5, _attribute_int(k, v)) for k, v in ints.items())
    return body


def value_info(name: str, shape: tuple[int, ...]) -> bytes:
    dims = b"".join(_bytes(1, _int(1, d)) for d in shape)
    tensor_type = _int(1, FLOAT) + _bytes(2, dims)
    return _bytes(1, name) + _bytes(2, _bytes(1, tensor_type))


def yolo_layout_model(predictions: np.ndarray, size: int = 640) -> bytes:
    """A model with input ``images`` [1, 3, size, size] whose output ``output0`` is ``predictions``
    ([1, 4 + nc, N]) plus zero times the image mean (so the output depends on the input)."""
    graph = b"".join(_bytes(1, n) for n in (
        node("ReduceMean", ["images"], ["mean"], keepdims=0),
        node("Mul", ["mean", "zero"], ["nothing"]),
        node("Add", ["predictions", "nothing"], ["output0"])))
    graph += _bytes(2, "yolo_layout")
    graph += _bytes(5, tensor("zero", np.zeros((1,), np.float32)))
    graph += _bytes(5, tensor("predictions", predictions.astype(np.float32)))
    graph += _bytes(11, value_info("images", (1, 3, size, size)))
    graph += _bytes(12, value_info("output0", tuple(predictions.shape)))
    opset = _bytes(1, "") + _int(2, 13)
    return _int(1, 8) + _bytes(2, "egrap-tests") + _bytes(7, graph) + _bytes(8, opset)


