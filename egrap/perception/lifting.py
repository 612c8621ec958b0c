"""From a box in an RGB-D frame to a point in the world frame: back-projection through the camera
intrinsics with the median depth of a small neighbourhood at the box centre, then the camera pose
(the hand-eye transform composed with the arm's pose; the sim gives it with every frame)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from engine.perception import Detection

RADII = (3, 6, 10)  # px: half-sides of the depth neighbourhoods tried, smallest first


@dataclass(frozen=True, slots=True)
class Lifted:
    label: str
    confidence: float
    position: np.ndarray          # (3,) world, m
    extent: tuple[float, float]   # box size at that depth, m


def median_depth(depth: np.ndarray, u: float, v: float) -> float | None:
    """Median of the valid (non-zero) depths around pixel (u, v), widening the window until one has
    enough returns (a quarter of its pixels); None when even the widest has too few."""
    h, w = depth.shape
    x, y = round(u), round(v)
    for r in RADII:
        patch = depth[max(0, y - r):min(h, y + r + 1), max(0, x - r):min(w, x + r + 1)]
        valid = patch[patch > 0]
        if valid.size >= max(4, patch.size // 4):
            return float(np.median(valid))
    return None


def lift(detection: Detection, depth: np.ndarray, intrinsics: np.ndarray, camera_to_world: np.ndarray) -> Lifted | None:
    """The detection's centre in the world frame (None where the depth has no return there)."""
    u, v = detection.center
    z = median_depth(depth, u, v)
    if z is None:
        return None
    fx, fy, cx, cy = intrinsics[0, 0], intrinsics[1, 1], intrinsics[0, 2], intrinsics[1, 2]
    camera = np.array([(u - cx) / fx * z, (v - cy) / fy * z, z, 1.0])
    world = (camera_to_world @ camera)[:3]
    return Lifted(detection.label, detection.confidence, world, _footprint(detection, world[2], intrinsics,
                                                                           camera_to_world))


def _footprint(detection: Detection, plane_z: float, intrinsics: np.ndarray,
               camera_to_world: np.ndarray) -> tuple[float, float]:
    """World x and y extent of the box's corners cast onto the horizontal plane through the part."""
    x0, y0, x1, y1 = detection.box
    pixels = np.array([[x0, y0, 1.0], [x1, y0, 1.0], [x1, y1, 1.0], [x0, y1, 1.0]])
    rays = camera_to_world[:3, :3] @ (np.linalg.inv(intrinsics) @ pixels.T)
    eye = camera_to_world[:3, 3]
    reach = (plane_z - eye[2]) / np.where(np.abs(rays[2]) > 1e-9, rays[2], 1e-9)
    corners = eye[:, None] + rays * reach
    return (float(np.ptp(corners[0])), float(np.ptp(corners[1])))
