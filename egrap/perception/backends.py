"""Building a detector by name with the options the command line gives it."""
from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from pathlib import Path

from egrap.perception.onnx_detector import OnnxDetector
from egrap.perception.oracle import OracleDetector, OracleNoise
from egrap.perception.registry import load_detector_registry
from egrap.perception.torch_detector import TorchDetector
from engine.errors import UsageError
from engine.perception import Detector

log = logging.getLogger("egrap")


def make_detector(name: str, *, weights: Path | None = None, labels: Sequence[str] | None = None,
                  label_of_body: Mapping[int, str] | None = None, noise: str = "", seed: int = 0) -> Detector:
    """The detector ``name``: ``torch`` (``weights`` or the shipped ones), ``onnx`` (``weights`` is the
    model file, ``labels`` its classes), ``oracle`` (needs the sim's ``label_of_body``; ``noise`` as
    OracleNoise.parse reads it), or a plugin (built with no arguments)."""
    registry = load_detector_registry()
    for problem in registry.problems:
        log.warning(problem)
    kind = registry.get(name)
    if kind is TorchDetector:
        return TorchDetector(weights)
    if kind is OnnxDetector:
        if weights is None or not labels:
            raise UsageError("the onnx detector needs its model file (--weights model.onnx) and its class "
                             "names in the model's order (--labels screw,lid,...)")
        return OnnxDetector(weights, labels)
    if kind is OracleDetector:
        if label_of_body is None:
            raise UsageError("the oracle detector reads the simulator's ground truth: it runs only on "
                             "simulated frames (egrap scan)")
        return OracleDetector(label_of_body, OracleNoise.parse(noise), seed)
    return kind()
