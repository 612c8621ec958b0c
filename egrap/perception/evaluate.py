"""A detector scored on YOLO data sets, per device family (images it never saw in training)."""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from egrap.perception.metrics import Metrics, Scored, score
from egrap.perception.yolo_dataset import read_dataset, read_rgb
from engine.errors import UsageError
from engine.protocols.perception import Detector, Image


def evaluate(detector: Detector, roots: Sequence[Path], split: str | None = None) -> dict[str, Metrics]:
    """Metrics per family over every image of ``roots`` (one split, or both), plus ``all``."""
    by_family: dict[str, list[Scored]] = {}
    names: list[str] | None = None
    for root in roots:
        found, samples = read_dataset(root, split)
        names = names or found
        if found != names:
            raise UsageError(f"{root}: classes {found} differ from the first data set's {names}")
        unknown = sorted(set(found) - set(detector.labels))
        if unknown:
            raise UsageError(f"{root}: detector {detector.describe()} has no class {', '.join(unknown)}")
        index = {n: i for i, n in enumerate(found)}
        for s in samples:
            rgb = read_rgb(s.image)
            found_boxes = [d for d in detector.detect(Image(rgb)) if d.label in index]
            by_family.setdefault(s.family, []).append(Scored(
                np.array([d.box for d in found_boxes]).reshape(-1, 4),
                np.array([index[d.label] for d in found_boxes], dtype=int),
                np.array([d.confidence for d in found_boxes]), s.boxes, s.classes))
    if names is None or not by_family:
        raise UsageError(f"no images in {', '.join(map(str, roots))}")
    result = {family: score(images, names) for family, images in sorted(by_family.items())}
    result["all"] = score([i for images in by_family.values() for i in images], names)
    return result


def metrics_table(metrics: dict[str, Metrics], title: str) -> str:
    """A Markdown table of the metrics per family."""
    lines = [title, "", "| family | images | instances | precision | recall | mAP@0.5 | loc. error (px) |",
             "| --- | --- | --- | --- | --- | --- | --- |"]
    for family, m in metrics.items():
        lines.append(f"| {family} | {m.images} | {m.instances} | {m.precision:.3f} | {m.recall:.3f} | "
                     f"{m.map50:.3f} | {m.localisation_px:.2f} |")
    return "\n".join(lines)
