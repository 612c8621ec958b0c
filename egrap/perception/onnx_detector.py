"""The ``onnx`` back-end: a YOLOv8/YOLO11 detector exported to ONNX in the standard layout
(output ``[1, 4 + nc, N]``: cx, cy, w, h in input px, then one score per class), run through
OpenCV's DNN module with letterboxing and non-maximum suppression, with only a label map; its boxes
are cut to the frame (a box wholly outside it is dropped)."""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from egrap.perception.letterbox import letterbox
from engine.errors import UsageError
from engine.protocols.perception import Detection, Detector, HasImage, PixelBox
from engine.protocols.plugins import check_options

NMS_IOU = 0.45


class OnnxDetector(Detector):
    name = "onnx"
    options = ("weights", "labels")

    @classmethod
    def from_options(cls, options: Mapping[str, Any]) -> OnnxDetector:
        """Options ``weights`` (the model file) and ``labels`` (its classes in the model's order), both needed."""
        check_options("detector", cls.name, cls.options, options)
        if not options.get("weights") or not options.get("labels"):
            raise UsageError("the onnx detector needs its model file (--weights model.onnx) and its class "
                             "names in the model's order (--labels screw,lid,...)")
        return cls(options["weights"], options["labels"])

    def __init__(self, model: Path | str, labels: Sequence[str], size: int = 640, threshold: float = 0.25):
        path = Path(model)
        if not path.is_file():
            raise UsageError(f"no ONNX model at {path}")
        try:
            self.net = cv2.dnn.readNetFromONNX(str(path))
        except cv2.error as exc:
            raise UsageError(f"{path}: OpenCV cannot read it as an ONNX model: {exc}") from None
        self._labels, self.size, self.threshold = tuple(labels), size, threshold
        self.path = path

    @property
    def labels(self) -> tuple[str, ...]:
        return self._labels

    def detect(self, frame: HasImage) -> list[Detection]:
        canvas, fit = letterbox(np.asarray(frame.rgb), self.size, cv2.INTER_LINEAR)
        self.net.setInput(cv2.dnn.blobFromImage(canvas, 1 / 255.0, (self.size, self.size), swapRB=False))
        output = np.asarray(self.net.forward())
        nc = len(self._labels)
        if output.ndim != 3 or output.shape[0] != 1 or output.shape[1] != 4 + nc:
            raise UsageError(f"{self.path}: output shape {list(output.shape)} is not the YOLOv8/YOLO11 layout "
                             f"[1, 4 + nc, N] for the {nc} labels given ([1, {4 + nc}, N])")
        rows = output[0].T
        scores = rows[:, 4:]
        classes = scores.argmax(axis=1)
        best = scores[np.arange(len(rows)), classes]
        keep = best >= self.threshold
        rows, classes, best = rows[keep], classes[keep], best[keep]
        boxes = [[float(cx - w / 2), float(cy - h / 2), float(w), float(h)] for cx, cy, w, h in rows[:, :4]]
        height, width = np.asarray(frame.rgb).shape[:2]
        out = []
        for c in np.unique(classes):  # class-wise NMS, as the YOLO tooling does
            members = np.nonzero(classes == c)[0]
            kept = cv2.dnn.NMSBoxes([boxes[i] for i in members], best[members].tolist(), self.threshold, NMS_IOU)
            for k in np.asarray(kept).reshape(-1):
                x, y, w, h = boxes[members[k]]
                box = _clipped(fit.to_image((x, y, x + w, y + h)), width, height)
                if box is not None:
                    out.append(Detection(self._labels[int(c)], float(best[members[k]]), box))
        return sorted(out, key=lambda d: -d.confidence)


def _clipped(box: PixelBox, width: int, height: int) -> PixelBox | None:
    """``box`` cut to the frame of ``width`` x ``height`` pixels; None where nothing of it is in it."""
    x0, y0 = min(max(box[0], 0.0), width), min(max(box[1], 0.0), height)
    x1, y1 = min(max(box[2], 0.0), width), min(max(box[3], 0.0), height)
    return (x0, y0, x1, y1) if x1 > x0 and y1 > y0 else None
