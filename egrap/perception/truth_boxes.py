"""Ground-truth boxes from a rendered frame's segmentation: the visible pixels of each part.

Only the simulator knows these; they label the data set, score the detectors, and drive the
oracle back-end."""
from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from engine.protocols.perception import Detection

MIN_PIXELS = 12  # a part with fewer visible pixels than this is not counted as seen


def truth_boxes(segmentation: np.ndarray, label_of_body: Mapping[int, str],
                min_pixels: int = MIN_PIXELS) -> list[Detection]:
    """One box per part body visible in ``segmentation`` (body id per pixel), labelled from
    ``label_of_body``; bodies not in the map (arms, bins, holder) are ignored."""
    out = []
    ids, counts = np.unique(segmentation, return_counts=True)
    for body, count in zip(ids.tolist(), counts.tolist(), strict=True):
        if body not in label_of_body or count < min_pixels:
            continue
        ys, xs = np.nonzero(segmentation == body)
        # pixel-index coordinates (pixel i spans i - 0.5 to i + 0.5, as the intrinsics K count)
        box = (float(xs.min()) - 0.5, float(ys.min()) - 0.5, float(xs.max()) + 0.5, float(ys.max()) + 0.5)
        out.append(Detection(label_of_body[body], 1.0, box))
    return out
