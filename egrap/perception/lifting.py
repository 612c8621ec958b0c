"""From a box in an RGB-D frame to a point in the world frame: back-projection through the camera
intrinsics with the median depth of a small neighbourhood at the box centre, then the camera pose
(the hand-eye transform composed with the arm's pose; the sim gives it with every frame). A large
part's height is the most common one over its box (the centre may be a small part on it) and its
footprint its top face as the depth shows it around the box (a regressed box size can fall short
of the face or pass it); where that face is whole (``WHOLE_FACE``, not a piece between parts lying
on it), its centre is the part's too (a regressed box can sit millimetres off, and a clamp ring's
cup seats within 1 mm); a small part's is its box cast onto the part's plane."""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from engine.protocols.perception import Detection

RADII = (3, 6, 10)  # px: half-sides of the depth neighbourhoods tried, smallest first
LARGE_PART = 0.02   # m: a part whose box is wider than this gets its footprint from the depth as well
PLANE_TOLERANCE = 0.0008  # m: depth points this close to the part's height lie on its top face
HEIGHT_BIN = 0.001  # m: the bins a large part's height is the most common one of
BORDER_PX = 2       # a box this near the image's border is clipped by it
GROW = 0.25         # of the box's size on each side: how far past the box the top face is followed
WHOLE_FACE = 0.8    # of the box's footprint either way: a face this wide is the part's whole top, its centre the part's


@dataclass(frozen=True, slots=True)
class Lifted:
    label: str
    confidence: float
    position: np.ndarray          # (3,) world, m
    extent: tuple[float, float]   # box size at that depth, m
    clipped: bool = False         # the box touches the image's border: the part may reach past the view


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
    extent = _footprint(detection, world[2], intrinsics, camera_to_world)
    if max(extent) > LARGE_PART:
        # the depth at a large part's centre can be a small part's lying on it (a clamp on its platter):
        # its height is the most common one over its box; its footprint, since a box's size is a
        # regression, its top face in the depth
        world[2] = _face_height(detection, depth, intrinsics, camera_to_world) or world[2]
        face = _top_face(detection, depth, intrinsics, camera_to_world, world[2])
        if face is not None:
            centre, size = face
            if all(size[i] >= WHOLE_FACE * extent[i] for i in range(2)):
                world[:2] = centre  # the whole face in view, not a piece of it between parts lying on it
            extent = size
    x0, y0, x1, y1 = detection.box
    clipped = x0 <= BORDER_PX or y0 <= BORDER_PX or x1 >= depth.shape[1] - 1 - BORDER_PX \
        or y1 >= depth.shape[0] - 1 - BORDER_PX
    return Lifted(detection.label, detection.confidence, world, extent, bool(clipped))


def _points(depth: np.ndarray, intrinsics: np.ndarray, camera_to_world: np.ndarray,
            u0: int, v0: int, u1: int, v1: int) -> tuple[np.ndarray, np.ndarray]:
    """World points of the pixels [v0:v1, u0:u1] (h, w, 3) and the depths they come from (h, w)."""
    z = depth[v0:v1, u0:u1].astype(np.float64)
    vs, us = np.mgrid[v0:v1, u0:u1]
    rays = np.stack([(us - intrinsics[0, 2]) / intrinsics[0, 0], (vs - intrinsics[1, 2]) / intrinsics[1, 1],
                     np.ones_like(z)], axis=-1) * z[..., None]
    return rays @ camera_to_world[:3, :3].T + camera_to_world[:3, 3], z


def _face_height(detection: Detection, depth: np.ndarray, intrinsics: np.ndarray,
                 camera_to_world: np.ndarray) -> float | None:
    """The most common height (in 1 mm bins, three bins at a time) of the depth points in the box."""
    h, w = depth.shape
    x0, y0, x1, y1 = detection.box
    u0, v0, u1, v1 = max(0, int(x0)), max(0, int(y0)), min(w, int(x1) + 1), min(h, int(y1) + 1)
    if u1 <= u0 or v1 <= v0:
        return None
    points, z = _points(depth, intrinsics, camera_to_world, u0, v0, u1, v1)
    heights = points[..., 2][z > 0]
    if heights.size < 20:
        return None
    bins = np.round(heights / HEIGHT_BIN).astype(int)
    first = bins.min()
    counts = np.bincount(bins - first)
    triples = np.convolve(counts, np.ones(3, dtype=int), mode="same")
    mode = first + int(np.argmax(triples))
    return float(np.median(heights[np.abs(bins - mode) <= 1]))


def _top_face(detection: Detection, depth: np.ndarray, intrinsics: np.ndarray, camera_to_world: np.ndarray,
              plane_z: float) -> tuple[np.ndarray, tuple[float, float]] | None:
    """World x, y centre and extent of the top face the box centre lies on: the depth points within
    ``PLANE_TOLERANCE`` of the part's height, connected to the centre, in the box grown by ``GROW``
    (the middle of their 0.5 and 99.5 percentiles, and the span between)."""
    h, w = depth.shape
    x0, y0, x1, y1 = detection.box
    gx, gy = GROW * (x1 - x0), GROW * (y1 - y0)
    u0, v0 = max(0, int(x0 - gx)), max(0, int(y0 - gy))
    u1, v1 = min(w, int(np.ceil(x1 + gx)) + 1), min(h, int(np.ceil(y1 + gy)) + 1)
    if u1 <= u0 or v1 <= v0:
        return None
    points, z = _points(depth, intrinsics, camera_to_world, u0, v0, u1, v1)
    on_face = ((z > 0) & (np.abs(points[..., 2] - plane_z) <= PLANE_TOLERANCE)).astype(np.uint8)
    cu, cv = round(detection.center[0]) - u0, round(detection.center[1]) - v0
    if not (0 <= cv < on_face.shape[0] and 0 <= cu < on_face.shape[1]):
        return None
    _, labels = cv2.connectedComponents(on_face)
    centre = labels[max(0, cv - 3):cv + 4, max(0, cu - 3):cu + 4]
    ids = centre[centre > 0]
    if ids.size == 0:
        return None
    face = points[labels == np.bincount(ids).argmax()]
    if len(face) < 20:
        return None
    lo, hi = np.percentile(face[:, :2], 0.5, axis=0), np.percentile(face[:, :2], 99.5, axis=0)
    return (lo + hi) / 2, (float(hi[0] - lo[0]), float(hi[1] - lo[1]))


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
