"""Letterboxing: an image scaled into a square canvas keeping its aspect, and boxes mapped back."""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from engine.protocols.perception import PixelBox

PAD_VALUE = 114  # the grey YOLO tooling pads with


@dataclass(frozen=True, slots=True)
class Letterbox:
    """How an image was put into a ``size`` x ``size`` canvas: scaled by ``scale``, shifted by the pads."""

    size: int
    scale: float
    pad_x: float
    pad_y: float

    def to_canvas(self, box: PixelBox) -> PixelBox:
        s = self.scale
        return (box[0] * s + self.pad_x, box[1] * s + self.pad_y, box[2] * s + self.pad_x, box[3] * s + self.pad_y)

    def to_image(self, box: PixelBox) -> PixelBox:
        s = self.scale
        return ((box[0] - self.pad_x) / s, (box[1] - self.pad_y) / s, (box[2] - self.pad_x) / s,
                (box[3] - self.pad_y) / s)


def letterbox(image: np.ndarray, size: int, interpolation: int = cv2.INTER_AREA,
              pad: int = PAD_VALUE) -> tuple[np.ndarray, Letterbox]:
    """``image`` (h, w[, c]) scaled to fit ``size`` x ``size``, centred on ``pad`` (YOLO's grey)."""
    h, w = image.shape[:2]
    scale = min(size / w, size / h)
    nw, nh = round(w * scale), round(h * scale)
    resized = cv2.resize(image, (nw, nh), interpolation=interpolation) if (nw, nh) != (w, h) else image
    pad_x, pad_y = (size - nw) // 2, (size - nh) // 2
    canvas = np.full((size, size, *image.shape[2:]), pad, dtype=image.dtype)
    canvas[pad_y:pad_y + nh, pad_x:pad_x + nw] = resized
    return canvas, Letterbox(size, scale, float(pad_x), float(pad_y))
