"""Fine alignment on the micro-camera: find the screw head near the view's centre, turn its pixel
position into an in-plane correction of the tool, and iterate until within tolerance or out of tries.

The head is the dark disc near the image centre (the screw's steel is shaded darker than its
surroundings). The bit, between the camera and the head, hides the side of the head towards the tool
tip, so the centre comes from a circle fitted to the visible arc: the boundary points facing away
from the tip's image. The head's pixel centre, cast onto the horizontal plane of the head (its z
from the coarse RGB-D pose), against where the tool axis meets that plane, is the correction."""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from sim.cameras import Frame

DARKER = 30.0       # grey levels under the surroundings that make a pixel part of the head
SURROUND_PX = 121   # side of the box that gives each pixel's surroundings (several head diameters)
ARC_DEGREES = 100
MIN_AREA_PX = 30       # dark specks smaller than this are no head
MAX_OFF_CENTRE_PX = 120  # a head farther from the centre is not the one under the bit
RADIUS_PX = (15.0, 60.0)  # T8 heads of 4-7 mm seen from 5-8 cm
MAX_RESIDUAL_PX = 1.5   # half-width of the visible arc used for the circle fit, away from the tip


def project(frame: Frame, point: np.ndarray) -> np.ndarray:
    """Pixel (u, v) of a world point in ``frame``."""
    x, y, z = (np.linalg.inv(frame.camera_to_world) @ np.append(point, 1.0))[:3]
    k = frame.intrinsics
    return np.array([k[0, 0] * x / z + k[0, 2], k[1, 1] * y / z + k[1, 2]])


def head_centre(frame: Frame, tip: np.ndarray) -> tuple[np.ndarray, float] | None:
    """The screw head's centre (u, v) and radius in px, or None when no head is in view."""
    grey = frame.rgb.astype(np.float32).mean(axis=2)
    h, w = grey.shape
    surround = cv2.blur(grey, (SURROUND_PX, SURROUND_PX), borderType=cv2.BORDER_REFLECT)
    dark = (grey < surround - DARKER).astype(np.uint8)
    count, labels, stats, centroids = cv2.connectedComponentsWithStats(dark)
    if count <= 1:
        return None
    centre = np.array([(w - 1) / 2, (h - 1) / 2])
    distance = np.linalg.norm(centroids[1:] - centre, axis=1)
    distance[stats[1:, cv2.CC_STAT_AREA] < MIN_AREA_PX] = np.inf
    pick = 1 + int(np.argmin(distance))
    if not np.isfinite(distance[pick - 1]):
        return None
    contours, _ = cv2.findContours((labels == pick).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    points = max(contours, key=len)[:, 0, :].astype(float)
    away = centroids[pick] - project(frame, tip)
    away /= max(np.linalg.norm(away), 1e-9)
    fitted = None
    guess = centroids[pick]
    for _ in range(3):  # the arc facing away from the tip, then refit around the fitted centre
        rel = points - guess
        angle = np.degrees(np.arccos(np.clip((rel @ away) / np.maximum(np.linalg.norm(rel, axis=1), 1e-9), -1, 1)))
        arc = points[angle <= ARC_DEGREES]
        if len(arc) < 8:
            break
        fitted = _circle(arc)
        guess = fitted[0]
    if fitted is None or not _plausible(fitted, arc, centre):
        return None
    return fitted


def _plausible(circle: tuple[np.ndarray, float], arc: np.ndarray, centre: np.ndarray) -> bool:
    """A head, not an edge of something else: near the view's centre, head-sized, and the arc round."""
    middle, radius = circle
    residual = float(np.sqrt(np.mean((np.linalg.norm(arc - middle, axis=1) - radius) ** 2)))
    return bool(np.linalg.norm(middle - centre) <= MAX_OFF_CENTRE_PX and RADIUS_PX[0] <= radius <= RADIUS_PX[1]
                and residual <= MAX_RESIDUAL_PX)


def _circle(points: np.ndarray) -> tuple[np.ndarray, float]:
    """Least-squares circle through ``points`` (n, 2): centre and radius."""
    a = np.column_stack([2 * points, np.ones(len(points))])
    b = (points ** 2).sum(axis=1)
    (cx, cy, c), *_ = np.linalg.lstsq(a, b, rcond=None)
    return np.array([cx, cy]), float(np.sqrt(max(c + cx * cx + cy * cy, 0.0)))


def on_plane(frame: Frame, pixel: np.ndarray, z: float) -> np.ndarray:
    """Where the ray through ``pixel`` meets the horizontal plane at height ``z`` (world xyz)."""
    ray = frame.camera_to_world[:3, :3] @ (np.linalg.inv(frame.intrinsics) @ np.array([pixel[0], pixel[1], 1.0]))
    eye = frame.camera_to_world[:3, 3]
    return eye + ray * (z - eye[2]) / ray[2]


def correction(frame: Frame, tip: np.ndarray, head_z: float) -> np.ndarray | None:
    """The in-plane move (dx, dy, m) that puts the tool axis (vertical, through ``tip``) over the head
    seen in the micro-camera ``frame``; None when the head is not found."""
    found = head_centre(frame, tip)
    if found is None:
        return None
    head = on_plane(frame, found[0], head_z)
    return head[:2] - np.asarray(tip)[:2]


def recess_locator(frame: Frame, tip: np.ndarray, head_z: float) -> np.ndarray | None:
    """The tool tip's lateral offset (m) from the screw head seen in the micro-camera ``frame``
    (minus the correction), or None: what the sim's world measures fine alignment with when it is
    given one (``sim.world.RecessLocator``)."""
    shift = correction(frame, tip, head_z)
    return None if shift is None else -shift


@dataclass(frozen=True, slots=True)
class Alignment:
    aligned: bool
    iterations: int
    last_correction: float  # m: size of the last measured correction


def align(frame_at: Callable[[], tuple[Frame, np.ndarray]], move: Callable[[np.ndarray], None], head_z: float,
          tolerance: float = 0.0003, tries: int = 6) -> Alignment:
    """Measure and correct until the measured offset is within ``tolerance`` or ``tries`` run out.
    ``frame_at`` gives a micro-camera frame and the tool tip now; ``move`` applies an in-plane shift."""
    size = float("inf")
    for attempt in range(1, tries + 1):
        frame, tip = frame_at()
        shift = correction(frame, tip, head_z)
        if shift is None:
            return Alignment(False, attempt, size)
        size = float(np.hypot(*shift))
        if size <= tolerance:
            return Alignment(True, attempt, size)
        move(shift)
    return Alignment(False, tries, size)
