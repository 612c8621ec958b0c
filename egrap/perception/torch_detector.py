"""The ``torch`` back-end (the default): the project's compact detector with its shipped weights."""
from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from egrap.perception.centernet import FORMAT, INPUT, CenterNet, decode, fused, shrink, to_input
from egrap.perception.letterbox import letterbox
from egrap.perception.yolo_dataset import CANVAS
from engine.errors import UsageError
from engine.protocols.perception import Detection, Detector, HasImage
from engine.protocols.plugins import check_options

FORMATS = (FORMAT, "egrap-centernet-2")  # the latter: weights without a fine grid
WEIGHTS = Path(__file__).resolve().parent / "weights" / "hdd_centernet.pt"
THRESHOLD = 0.3


class TorchDetector(Detector):
    """Letterbox to 640 x 640, halve, run the network (one thread by default), decode the peaks."""

    name = "torch"
    options = ("weights",)

    @classmethod
    def from_options(cls, options: Mapping[str, Any]) -> TorchDetector:
        """Option ``weights``: a file of 'egrap train-detector' (the shipped weights without one)."""
        check_options("detector", cls.name, cls.options, options)
        return cls(options.get("weights"))

    def __init__(self, weights: Path | str | None = None, threshold: float = THRESHOLD, threads: int | None = 1):
        path = Path(weights) if weights is not None else WEIGHTS
        if not path.is_file():
            raise UsageError(f"no detector weights at {path} (train them with 'egrap train-detector')")
        try:
            saved = torch.load(path, map_location="cpu", weights_only=True)
        except Exception as exc:
            raise UsageError(f"{path}: not a weights file of 'egrap train-detector': {exc}") from None
        if not isinstance(saved, dict) or saved.get("format") not in FORMATS or saved.get("input") != INPUT:
            raise UsageError(f"{path}: not a weights file of 'egrap train-detector' (format "
                             f"{' or '.join(FORMATS)}, input {INPUT})")
        if threads is not None:
            torch.set_num_threads(threads)
        self.path, self.threshold = path, threshold
        self._names = tuple(saved["names"])
        model = CenterNet(len(self._names), int(saved["width"]), [int(c) for c in saved.get("fine", ())])
        model.load_state_dict({k: v.float() if v.is_floating_point() else v for k, v in saved["state"].items()})
        self.model = fused(model)

    @property
    def labels(self) -> tuple[str, ...]:
        return self._names

    def detect(self, frame: HasImage) -> list[Detection]:
        canvas, fit = letterbox(np.asarray(frame.rgb), CANVAS)
        return [Detection(self._names[c], score, fit.to_image(box)) for c, score, box in self.detect_canvas(canvas)]

    def detect_canvas(self, canvas: np.ndarray) -> list[tuple[int, float, tuple[float, float, float, float]]]:
        """Detections on a 640 x 640 canvas, boxes in canvas px (what the metrics score)."""
        with torch.inference_mode():
            coarse, fine = self.model(to_input(shrink(canvas)[None]))
            found = decode(coarse[0], self.threshold, None if fine is None else fine[0], self.model.fine)
        k = CANVAS / INPUT
        return [(c, s, (b[0] * k, b[1] * k, b[2] * k, b[3] * k)) for c, s, b in found]
