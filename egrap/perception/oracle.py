"""The ``oracle`` back-end: the simulator's ground truth as detections, with a configurable noise
model. Used only when asked for by name; everything it yields is labelled as an oracle."""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from egrap.perception.truth_boxes import truth_boxes
from engine.errors import UsageError
from engine.protocols.perception import Detection, Detector, HasImage
from engine.protocols.plugins import check_options


@dataclass(frozen=True, slots=True)
class OracleNoise:
    """Centre jitter (px, 1 sigma), size jitter (fraction, 1 sigma), chance to miss a part, confidence."""

    centre_px: float = 0.0
    size: float = 0.0
    miss: float = 0.0
    confidence: float = 0.99

    @staticmethod
    def parse(text: str) -> OracleNoise:
        """``centre_px=1.5,size=0.05,miss=0.02`` (any subset; empty text: no noise)."""
        fields = {"centre_px", "size", "miss", "confidence"}
        values: dict[str, float] = {}
        for item in filter(None, (p.strip() for p in text.split(","))):
            name, sep, raw = item.partition("=")
            if not sep or name not in fields:
                raise UsageError(f"oracle noise '{item}': expected name=value with name one of "
                                 f"{', '.join(sorted(fields))}")
            try:
                values[name] = float(raw)
            except ValueError:
                raise UsageError(f"oracle noise '{item}': '{raw}' is not a number") from None
            if values[name] < 0 or (name in ("miss", "confidence") and values[name] > 1):
                raise UsageError(f"oracle noise '{item}': {name} must be "
                                 f"{'between 0 and 1' if name in ('miss', 'confidence') else 'at least 0'}")
        return OracleNoise(**values)


class OracleDetector(Detector):
    """Reads the frame's segmentation (sim ground truth), not its pixels."""

    name = "oracle"
    oracle = True
    options = ("label_of_body", "noise", "seed")

    @classmethod
    def from_options(cls, options: Mapping[str, Any]) -> OracleDetector:
        """Options ``label_of_body`` (the sim's truth: needed), ``noise`` (as OracleNoise.parse reads it), ``seed``."""
        check_options("detector", cls.name, cls.options, options)
        if options.get("label_of_body") is None:
            raise UsageError("the oracle detector reads the simulator's ground truth: it runs only on "
                             "simulated frames (egrap scan)")
        noise = OracleNoise.parse(options.get("noise") or "")
        return cls(options["label_of_body"], noise, int(options.get("seed") or 0))

    def __init__(self, label_of_body: Mapping[int, str], noise: OracleNoise | None = None, seed: int = 0):
        self.label_of_body = dict(label_of_body)
        self.noise = noise or OracleNoise()
        self.rng = np.random.default_rng(seed)

    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(sorted(set(self.label_of_body.values())))

    def detect(self, frame: HasImage) -> list[Detection]:
        segmentation = getattr(frame, "segmentation", None)
        if segmentation is None:
            raise UsageError("the oracle detector needs a simulator frame with its segmentation (ground "
                             "truth); this image has none: use the 'torch' or 'onnx' detector")
        out = []
        n = self.noise
        for truth in truth_boxes(segmentation, self.label_of_body):
            if n.miss and self.rng.random() < n.miss:
                continue
            (cx, cy), w, h = truth.center, truth.box[2] - truth.box[0], truth.box[3] - truth.box[1]
            cx, cy = cx + self.rng.normal(0, n.centre_px), cy + self.rng.normal(0, n.centre_px)
            w, h = w * max(0.1, 1 + self.rng.normal(0, n.size)), h * max(0.1, 1 + self.rng.normal(0, n.size))
            out.append(Detection(truth.label, n.confidence, (cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2)))
        return out
