"""Detector plugins for the registry tests: one usable, one that is not a Detector."""
from __future__ import annotations

from engine.protocols.perception import Detection, Detector, HasImage


class BrightSpotDetector(Detector):
    """Reports the brightest pixel as a 'spot': a plugin as a third party would write one."""

    name = "bright_spot"

    @property
    def labels(self) -> tuple[str, ...]:
        return ("spot",)

    def detect(self, frame: HasImage) -> list[Detection]:
        grey = frame.rgb.sum(axis=2)
        v, u = divmod(int(grey.argmax()), grey.shape[1])
        return [Detection("spot", 1.0, (u - 0.5, v - 0.5, u + 0.5, v + 0.5))]


NOT_A_DETECTOR = object()
