"""A detector's classes against a pack's labels: ``for_pack`` checks, before a run, that the
detector can report every label the pack has (a detector trained for another device is refused,
naming the labels it lacks), and gives back a detector that reports the pack's labels.

A class is a pack label by its own name or by the pack's ``detector_classes`` map
(``Bottom_Cover_Screw: bottom_cover_screw``); detections of a class that stands for no label
of the pack (an extra class the detector was also trained on) are dropped, never passed on
to the loop as a label it does not know.
"""
from __future__ import annotations

from engine.errors import UsageError
from engine.pack.model import Pack
from engine.protocols.perception import Detection, Detector, HasImage


def missing_labels(detector: Detector, pack: Pack) -> list[str]:
    """The pack's labels that none of the detector's classes stands for, in the pack's order."""
    covered = {pack.label_for(name) for name in detector.labels}
    return [label for label in pack.labels if label not in covered]


def for_pack(detector: Detector, pack: Pack) -> Detector:
    """``detector`` reporting ``pack``'s labels; UsageError naming the labels it cannot report (an
    oracle's classes are the labels of the device in front of it, which may lack some: not checked)."""
    missing = [] if detector.oracle else missing_labels(detector, pack)
    if missing:
        raise UsageError(
            f"{detector.describe()} cannot see {len(missing)} of the {len(pack.labels)} labels of pack "
            f"'{pack.name}': {', '.join(missing)} (its classes: "
            f"{', '.join(detector.labels) or 'none'}); give a detector trained on the pack's labels "
            f"(--detector, --weights), map its class names in the pack's detector_classes, or use "
            f"--scanner oracle")
    return PackLabelled(detector, pack)


class PackLabelled(Detector):
    """A detector whose classes are reported as the pack's labels (see the module docstring)."""

    def __init__(self, inner: Detector, pack: Pack):
        self.inner = inner
        self.name = inner.name
        self.oracle = inner.oracle
        self._label_of = {name: label for name in inner.labels if (label := pack.label_for(name)) is not None}

    @property
    def labels(self) -> tuple[str, ...]:
        return tuple(dict.fromkeys(self._label_of.values()))

    def detect(self, frame: HasImage) -> list[Detection]:
        """The inner detector's detections of the pack's labels, each under its label's name."""
        return [Detection(self._label_of[d.label], d.confidence, d.box)
                for d in self.inner.detect(frame) if d.label in self._label_of]

    def describe(self) -> str:
        return self.inner.describe()
