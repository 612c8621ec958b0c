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
MAX_OFF_CENTRE_PX = 38  # a head farther from the centre is a neighbour (about 4 mm at the alignment height;
                        # the heads of an actuator stand 7-7.5 mm apart, 50-55 px)
RADIUS_PX = (15.0, 60.0)  # T8 heads of 4-7 mm seen from 5-8 cm
EDGE_STEP_PX = 3       # how far across the boundary its two sides are sampled
INLIER_PX = 1.5        # a boundary point this near a circle lies on it
CONSENSUS_DRAWS = 200  # circles tried through three boundary points
MIN_ARC_DEGREES = 60   # of a head's rim the points on its circle must span


def project(frame: Frame, point: np.ndarray) -> np.ndarray:
    """Pixel (u, v) of a world point in ``frame``."""
    x, y, z = (np.linalg.inv(frame.camera_to_world) @ np.append(point, 1.0))[:3]
    k = frame.intrinsics
    return np.array([k[0, 0] * x / z + k[0, 2], k[1, 1] * y / z + k[1, 2]])


def head_centre(frame: Frame, tip: np.ndarray) -> tuple[np.ndarray, float] | None:
    """The screw head's centre (u, v) and radius in px, or None when no head is in view."""
    grey = frame.rgb.astype(np.float32).mean(axis=2)
    h, w = grey.shape
    # what surrounds a pixel on every side (a grey closing): the lid around a head; a dark surface
    # larger than the box (the bench past the lid's edge) is its own surroundings, not a head
    box = cv2.getStructuringElement(cv2.MORPH_RECT, (SURROUND_PX, SURROUND_PX))
    surround = cv2.morphologyEx(grey, cv2.MORPH_CLOSE, box, borderType=cv2.BORDER_REPLICATE)
    dark = (grey < surround - DARKER).astype(np.uint8)
    _, labels, stats, _ = cv2.connectedComponentsWithStats(dark)
    dark[stats[labels, cv2.CC_STAT_AREA] < MIN_AREA_PX] = 0  # specks
    contours, _ = cv2.findContours(dark, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return None
    points = np.concatenate([c[:, 0, :] for c in contours]).astype(float)
    centre = np.array([(w - 1) / 2, (h - 1) / 2])  # where the tool axis meets the head's plane
    points = points[np.linalg.norm(points - centre, axis=1) <= MAX_OFF_CENTRE_PX + RADIUS_PX[1]]
    points = _contrast_edge(grey, points)
    away = centre - project(frame, tip)
    away /= max(np.linalg.norm(away), 1e-9)
    fitted: tuple[np.ndarray, float] | None = None
    guess = centre
    for _ in range(3):  # the rim facing away from the tip, then again around the fitted centre
        rel = points - guess
        angle = np.degrees(np.arccos(np.clip((rel @ away) / np.maximum(np.linalg.norm(rel, axis=1), 1e-9), -1, 1)))
        found = _consensus_circle(points[angle <= ARC_DEGREES], centre)
        if found is None:
            break
        fitted = found
        guess = fitted[0]
    return fitted


def _contrast_edge(grey: np.ndarray, points: np.ndarray) -> np.ndarray:
    """The outline points where the dark region meets something brighter by ``DARKER`` within
    ``EDGE_STEP_PX`` (the head against the lid), not where it only ends (the head's image against
    the darker bench past the lid's edge)."""
    side = 2 * EDGE_STEP_PX + 1
    spread = cv2.morphologyEx(grey, cv2.MORPH_GRADIENT, cv2.getStructuringElement(cv2.MORPH_RECT, (side, side)))
    return points[spread[points[:, 1].astype(int), points[:, 0].astype(int)] >= DARKER]


def _consensus_circle(points: np.ndarray, centre: np.ndarray) -> tuple[np.ndarray, float] | None:
    """The head: of the head-sized circles near the view's centre that the outline ``points`` bear
    out (``_rim``), the one most of them lie on, least-squares refitted on its points; None when no
    circle is borne out (the rest is the edge of something else: the bit's shaded rim, a lid edge).
    The circles are those through three of the points, a fixed sequence of ``CONSENSUS_DRAWS`` draws."""
    if len(points) < 8:
        return None
    rng = np.random.default_rng(0)
    best: tuple[float, np.ndarray] | None = None
    for _ in range(CONSENSUS_DRAWS):
        circle = _through(points[rng.choice(len(points), 3, replace=False)])
        if circle is None or not _plausible(circle, centre):
            continue
        on = _rim(points, circle)
        if on is not None and (best is None or on.sum() > best[0]):
            best = (float(on.sum()), on)
    if best is None:
        return None
    fitted = _circle(points[best[1]])
    for _ in range(2):  # the refitted circle's own points, and again
        on = _rim(points, fitted)
        if on is None or not _plausible(fitted, centre):
            return None
        fitted = _circle(points[on])
    return fitted if _plausible(fitted, centre) else None


def _rim(points: np.ndarray, circle: tuple[np.ndarray, float]) -> np.ndarray | None:
    """Which ``points`` lie on ``circle`` (within ``INLIER_PX``), when they bear it out: they span
    ``MIN_ARC_DEGREES`` of it, about a point per pixel of rim; else None."""
    middle, radius = circle
    on = np.abs(np.linalg.norm(points - middle, axis=1) - radius) <= INLIER_PX
    if on.sum() < max(8, 0.5 * radius * np.radians(MIN_ARC_DEGREES)):
        return None
    rel = points[on] - middle
    angles = np.sort(np.degrees(np.arctan2(rel[:, 1], rel[:, 0])))
    spread = 360.0 - float(np.max(np.diff(angles, append=angles[0] + 360.0)))  # less the widest gap
    return on if spread >= MIN_ARC_DEGREES else None


def _through(three: np.ndarray) -> tuple[np.ndarray, float] | None:
    """The circle through three points (None when they lie on a line)."""
    (ax, ay), (bx, by), (cx, cy) = three
    d = 2 * (ax * (by - cy) + bx * (cy - ay) + cx * (ay - by))
    if abs(d) < 1e-9:
        return None
    a2, b2, c2 = ax * ax + ay * ay, bx * bx + by * by, cx * cx + cy * cy
    middle = np.array([(a2 * (by - cy) + b2 * (cy - ay) + c2 * (ay - by)) / d,
                       (a2 * (cx - bx) + b2 * (ax - cx) + c2 * (bx - ax)) / d])
    return middle, float(np.linalg.norm(three[0] - middle))


def _plausible(circle: tuple[np.ndarray, float], centre: np.ndarray) -> bool:
    """A head, not an edge of something else: near the view's centre and head-sized."""
    middle, radius = circle
    return bool(np.linalg.norm(middle - centre) <= MAX_OFF_CENTRE_PX and RADIUS_PX[0] <= radius <= RADIUS_PX[1])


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
