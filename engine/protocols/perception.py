"""The Perception protocol the loop consumes: detections in an image, and the parts they become.

Types only: the back-ends that fill them (a learned detector, an ONNX model,
the sim's ground truth) live in ``egrap/perception`` and may use torch or
OpenCV; the engine never does.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum
from typing import Any, Protocol

import numpy as np

from engine.geometry import Vec3
from engine.protocols.plugins import check_options

PixelBox = tuple[float, float, float, float]  # x0, y0, x1, y1 in pixels of the image given


class HasImage(Protocol):
    """What a detector looks at: an RGB image (h, w, 3) uint8. A sim Frame is one."""

    @property
    def rgb(self) -> np.ndarray: ...


@dataclass(frozen=True, slots=True)
class Image:
    """A bare RGB image for a detector (when there is no camera frame around it)."""

    rgb: np.ndarray


@dataclass(frozen=True, slots=True)
class Detection:
    """One detected part in an image: its class label, confidence and pixel box."""

    label: str
    confidence: float
    box: PixelBox

    @property
    def center(self) -> tuple[float, float]:
        return ((self.box[0] + self.box[2]) / 2, (self.box[1] + self.box[3]) / 2)


class Detector(ABC):
    """A detector back-end: an image in, labelled boxes out.

    ``oracle`` is True for a back-end that reads the simulator's ground truth instead of the
    image; everything it produces must say so (see :func:`provenance`)."""

    name: str = ""
    oracle: bool = False
    options: tuple[str, ...] = ()  # what ``from_options`` reads

    @classmethod
    def from_options(cls, options: Mapping[str, Any]) -> Detector:
        """Build from a command's options; a detector that takes none refuses any given."""
        check_options("detector", cls.name, cls.options, options)
        return cls()

    @property
    @abstractmethod
    def labels(self) -> tuple[str, ...]:
        """The class labels this detector can report."""

    @abstractmethod
    def detect(self, frame: HasImage) -> list[Detection]:
        """Detections in ``frame.rgb``, boxes in its pixel coordinates."""

    def describe(self) -> str:
        return provenance(self)


def provenance(detector: Detector) -> str:
    """How a result of ``detector`` is labelled in every output: an oracle says it is one."""
    what = f"detector '{detector.name}'"
    return f"{what} (oracle: simulator ground truth, not a detector)" if detector.oracle else what


class TrackEvent(str, Enum):
    appeared = "appeared"
    disappeared = "disappeared"


@dataclass(frozen=True, slots=True)
class PartEvent:
    """A tracked part came into view for the first time, or was not seen for long enough."""

    kind: TrackEvent
    track: int
    label: str
    position: Vec3
    time: float


@dataclass(frozen=True, slots=True)
class TrackedPart:
    """One physical part as perception keeps it: world position (smoothed), footprint, evidence."""

    track: int
    label: str
    position: Vec3
    extent: tuple[float, float]
    confidence: float
    hits: int
    last_seen: float

