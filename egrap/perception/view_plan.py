"""Which of a scan's views to take for a look at part of the device (``plan_views``).

A view is a scan pose (a tool-tip offset from the holder). What a view sees is known from the frame
an earlier scan took there (``ViewGeometry``: its intrinsics, image size and camera pose): the
camera's arm goes back to the same pose for the same view, so the same points fall in its frame.
An area (the footprint a removal revealed) is sampled on a grid, and views are picked greedily,
the one that adds most to the points still short of ``SIGHTINGS`` views first, until every point
has them (or no view adds to any point); ties go to the view the scan takes first.
"""
from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from engine.protocols.camera import RgbdFrame

Pose = tuple[float, float, float]  # a view's tool-tip offset from the holder (m)
SIGHTINGS = 3       # views each point of an area must fall in: a tracker confirms a part at 2, one spare
AREA_MARGIN = 0.01  # m the area is grown by on every side: what lay under a part may stick out of it
GRID_STEP = 0.01    # m between the area's sample points


@dataclass(frozen=True)
class ViewGeometry:
    """Where a view's camera stood and how it projects: from the frame taken there."""

    intrinsics: np.ndarray       # 3x3 K
    camera_to_world: np.ndarray  # 4x4, OpenCV camera axes
    width: int
    height: int

    @classmethod
    def of(cls, frame: RgbdFrame) -> ViewGeometry:
        """The geometry of the view ``frame`` was taken from."""
        height, width = frame.rgb.shape[:2]
        return cls(frame.intrinsics, frame.camera_to_world, width, height)

    def sees(self, point: np.ndarray) -> bool:
        """Whether the world ``point`` falls in the view's frame (in front of the camera)."""
        x, y, z = (np.linalg.inv(self.camera_to_world) @ np.append(point, 1.0))[:3]
        if z <= 0:
            return False
        u = self.intrinsics[0, 0] * x / z + self.intrinsics[0, 2]
        v = self.intrinsics[1, 1] * y / z + self.intrinsics[1, 2]
        return bool(0 <= u < self.width and 0 <= v < self.height)


def area_points(bbox: Sequence[float], height: float) -> list[np.ndarray]:
    """Sample points of the world x/y box ``bbox`` (xmin, ymin, xmax, ymax), grown by ``AREA_MARGIN``,
    at ``height``: a grid at most ``GRID_STEP`` apart, its corners and edges included."""
    low = np.asarray(bbox[:2], float) - AREA_MARGIN
    high = np.asarray(bbox[2:4], float) + AREA_MARGIN
    axes = [np.linspace(lo, hi, max(2, math.ceil((hi - lo) / GRID_STEP) + 1)) for lo, hi in zip(low, high, strict=True)]
    return [np.array([x, y, height]) for x in axes[0] for y in axes[1]]


def plan_views(points: Sequence[np.ndarray], known: Mapping[Pose, ViewGeometry]) -> list[Pose]:
    """The fewest of the ``known`` views (greedily) that put every one of ``points`` in ``SIGHTINGS``
    frames (or in as many as all of them can), in the order ``known`` gives them."""
    seen = {pose: [geometry.sees(p) for p in points] for pose, geometry in known.items()}
    reach = [min(SIGHTINGS, sum(seen[pose][i] for pose in seen)) for i in range(len(points))]
    have = [0] * len(points)
    chosen: set[Pose] = set()
    while any(h < r for h, r in zip(have, reach, strict=True)):
        gains = {pose: sum(1 for i, s in enumerate(sights) if s and have[i] < reach[i])
                 for pose, sights in seen.items() if pose not in chosen}
        pose, best = max(gains.items(), key=lambda item: item[1], default=(None, 0))
        if pose is None or best == 0:
            break
        chosen.add(pose)
        have = [h + s for h, s in zip(have, seen[pose], strict=True)]
    return [pose for pose in known if pose in chosen]
