"""Fine alignment on the micro-camera: find the screw head near the view's centre, turn its pixel
position into an in-plane correction of the tool, and iterate until within tolerance or out of tries.

The head is a circle of edges near the image centre, against whatever surrounds it: darker than a
lid, lighter than a board or a clamp ring, so edges of either polarity count. The bit, between the
camera and the head, hides part of it; its outline in the frame (the bit's cylinder projected from
the tool tip, grown by a margin) is masked out, so the bit's own rim is never taken for a head.
Each edge point votes for the centres of the head-sized circles through it (along its intensity
gradient); the best-voted centre near the view's centre (votes discounted with the distance from
it, so a neighbour in full view does not outscore a head the bit half hides) is the head, when the
points that bear its circle out (gradient along the radius, of one polarity) span enough of its
rim. The head's pixel centre, cast onto the horizontal plane of the head (its z from the coarse
RGB-D pose), against where the tool axis meets that plane, is the correction."""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from sim.cameras import Frame
from sim.rig import BIT_LENGTH, BIT_RADIUS, past_the_bit

EDGE_THRESHOLDS = (15, 40)  # Canny's hysteresis thresholds on the lightly blurred grey image
BIT_MARGIN = 0.0003     # m the bit's outline is grown by: the lens blur at its rendered rim
BIT_PAD_PX = 3          # px more: the edge detector's reach past an outline
MAX_OFF_CENTRE_PX = 38  # a head farther from the centre is a neighbour (about 4 mm at the alignment height;
                        # the heads of an actuator stand 7-7.5 mm apart, 50-55 px)
RADIUS_PX = (15.0, 45.0)  # T8 heads of 4-7 mm seen from 5-8 cm
INLIER_PX = 1.5         # an edge point this near a circle lies on it...
RADIAL_COS = 0.8        # ...when its gradient runs this close to the circle's radius
PEAKS = 3               # best-voted centres tried before giving up
FIT_STEPS = 10          # Gauss-Newton steps of the circle fit at most
READ_SIDE_PX = 200      # the centre square the finder reads: the gate, the largest head and the edge
                        # detector's reach ((38 + 45 + 2) px each way), with room to spare
MIN_ARC_DEGREES = 60    # of a head's rim the points on its circle must span
FAR_DISCOUNT = 0.75     # a circle's support counts this much less at the edge of the gate than at the
                        # centre (a neighbour in full view must not outscore a head the bit half hides)
TOP_FACE = (0.7, 0.9)   # of a head's outline radius: where the rim of a bevelled head's top face shows
TOP_FACE_SHIFT_PX = 3.0  # the top face's circle lies this near the outline's centre at most


def project(frame: Frame, points: np.ndarray) -> np.ndarray:
    """Pixels (u, v) of world points (..., 3) in ``frame``: (..., 2)."""
    points = np.asarray(points, dtype=float)
    world_to_camera = np.linalg.inv(frame.camera_to_world)
    x, y, z = np.moveaxis(points @ world_to_camera[:3, :3].T + world_to_camera[:3, 3], -1, 0)
    k = frame.intrinsics
    return np.stack([k[0, 0] * x / z + k[0, 2], k[1, 1] * y / z + k[1, 2]], axis=-1)


@dataclass(frozen=True, slots=True)
class _Edges:
    """Edge points (n, 2) in px and their unit intensity gradients (n, 2)."""

    points: np.ndarray
    normals: np.ndarray


def head_centre(frame: Frame, tip: np.ndarray) -> tuple[np.ndarray, float] | None:
    """The screw head's centre (u, v) and radius in px, or None when no head is in view."""
    h, w = frame.rgb.shape[:2]
    centre = np.array([(w - 1) / 2, (h - 1) / 2])  # where the tool axis meets the head's plane
    edges = _edges(frame, tip)
    near = np.linalg.norm(edges.points - centre, axis=1) <= MAX_OFF_CENTRE_PX + RADIUS_PX[1] + INLIER_PX
    return _voted_circle(_Edges(edges.points[near], edges.normals[near]), centre)


def _edges(frame: Frame, tip: np.ndarray) -> _Edges:
    """The frame's edge points outside the bit's outline, with their gradient directions."""
    grey = cv2.GaussianBlur(frame.rgb.astype(np.float32).mean(axis=2), (5, 5), 1.0)
    found = cv2.Canny(np.clip(grey, 0, 255).astype(np.uint8), *EDGE_THRESHOLDS, L2gradient=True)
    found[bit_outline(frame, tip)] = 0
    v, u = np.nonzero(found)
    gx = cv2.Sobel(grey, cv2.CV_32F, 1, 0, ksize=3)[v, u]
    gy = cv2.Sobel(grey, cv2.CV_32F, 0, 1, ksize=3)[v, u]
    normals = np.column_stack([gx, gy]) / np.maximum(np.hypot(gx, gy), 1e-9)[:, None]
    return _Edges(np.column_stack([u, v]).astype(float), normals)


def bit_outline(frame: Frame, tip: np.ndarray) -> np.ndarray:
    """Which pixels of ``frame`` the bit may cover (bool, h x w): its cylinder, grown by
    ``BIT_MARGIN``, from the ``tip`` up the tool axis (vertical), projected, and ``BIT_PAD_PX`` more."""
    h, w = frame.rgb.shape[:2]
    around = np.linspace(0.0, 2 * np.pi, 32, endpoint=False)
    rim = (BIT_RADIUS + BIT_MARGIN) * np.column_stack([np.cos(around), np.sin(around), np.zeros_like(around)])
    ends = [np.asarray(tip, dtype=float) + rim + (0.0, 0.0, z) for z in (0.0, BIT_LENGTH)]
    corners = project(frame, np.concatenate(ends)).astype(np.float32)
    mask = np.zeros((h, w), np.uint8)
    cv2.fillConvexPoly(mask, cv2.convexHull(corners).astype(np.int32), 1)
    pad = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * BIT_PAD_PX + 1, 2 * BIT_PAD_PX + 1))
    return cv2.dilate(mask, pad).astype(bool)


def _voted_circle(edges: _Edges, centre: np.ndarray) -> tuple[np.ndarray, float] | None:
    """The head: each edge point votes for the centres a head-sized circle through it could have
    (along its gradient, either way); the best-voted centre within the gate (votes discounted by
    ``FAR_DISCOUNT`` towards its edge) and the radius most of its voters agree on make a circle,
    least-squares refitted on the points that lie on it (``_rim``); None when none bears one out.
    The ``PEAKS`` best-voted centres are tried in turn."""
    if len(edges.points) < 8:
        return None
    size = int(2 * (MAX_OFF_CENTRE_PX + 2)) + 1
    origin = np.rint(centre) - size // 2
    radii = np.arange(RADIUS_PX[0], RADIUS_PX[1] + 1.0)
    tally = np.zeros((size, size), np.float32)
    for sign in (1.0, -1.0):
        cells = np.rint(edges.points[:, None, :] + sign * radii[None, :, None] * edges.normals[:, None, :]
                        - origin).reshape(-1, 2).astype(int)
        inside = (cells >= 0).all(axis=1) & (cells < size).all(axis=1)
        np.add.at(tally, (cells[inside, 1], cells[inside, 0]), 1.0)
    votes = cv2.GaussianBlur(tally, (5, 5), 1.0)
    yy, xx = np.mgrid[0:size, 0:size]
    off = np.hypot(xx + origin[0] - centre[0], yy + origin[1] - centre[1]) / MAX_OFF_CENTRE_PX
    votes *= np.where(off <= 1.0, 1.0 - FAR_DISCOUNT * off ** 2, 0.0)
    for _ in range(PEAKS):
        v, u = np.unravel_index(int(np.argmax(votes)), votes.shape)
        if votes[v, u] <= 0:
            return None
        found = _circle_at(edges, origin + np.array([u, v]), radii, centre)
        if found is not None:
            return _top_face(edges, found) or found
        votes[max(v - 8, 0):v + 9, max(u - 8, 0):u + 9] = 0  # on to the next peak
    return None


def _circle_at(edges: _Edges, middle: np.ndarray, radii: np.ndarray,
               centre: np.ndarray) -> tuple[np.ndarray, float] | None:
    """The circle about ``middle`` with the radius (of ``radii``) most edge points bear out, refitted
    on its own points until stable; None when its points do not bear it out (``_rim``)."""
    rel = edges.points - middle
    distance = np.linalg.norm(rel, axis=1)
    radial = np.abs(np.einsum("ij,ij->i", edges.normals, rel)) >= RADIAL_COS * np.maximum(distance, 1e-9)
    counts = [int((radial & (np.abs(distance - r) <= INLIER_PX)).sum()) for r in radii]
    fitted = (middle, float(radii[int(np.argmax(counts))]))
    for _ in range(3):  # the circle's own points, refitted, and again
        on = _rim(edges, fitted)
        if on is None:
            return None
        fitted = _circle(edges.points[on])
    return fitted if _plausible(fitted, centre) else None


def _top_face(edges: _Edges, head: tuple[np.ndarray, float]) -> tuple[np.ndarray, float] | None:
    """The rim of the head's top face inside its outline, where it shows: a bevelled or rounded head
    has one, and it lies in the plane of the head's top, where the correction is cast, while the
    outline on the camera's side is the foot of the head's wall, lower down, which the oblique view
    pushes outwards. The ``TOP_FACE`` radius its points bear out best, refitted, near the outline's
    centre; None where no such rim shows."""
    middle, radius = head
    rims = [on for scale in np.linspace(*TOP_FACE, 9) if (on := _rim(edges, (middle, radius * scale))) is not None]
    if not rims:
        return None
    face = _circle(edges.points[max(rims, key=np.count_nonzero)])
    inside = face[1] <= TOP_FACE[1] * radius + INLIER_PX and np.linalg.norm(face[0] - middle) <= TOP_FACE_SHIFT_PX
    return face if inside else None


def _rim(edges: _Edges, circle: tuple[np.ndarray, float]) -> np.ndarray | None:
    """Which edge points lie on ``circle`` (within ``INLIER_PX``, gradient along the radius, of the
    polarity most of them share), when they bear it out: they span ``MIN_ARC_DEGREES`` of it, about
    a point per pixel of rim; else None."""
    middle, radius = circle
    rel = edges.points - middle
    distance = np.linalg.norm(rel, axis=1)
    along = np.einsum("ij,ij->i", edges.normals, rel) / np.maximum(distance, 1e-9)
    near = np.abs(distance - radius) <= INLIER_PX
    outward, inward = near & (along >= RADIAL_COS), near & (along <= -RADIAL_COS)
    on = outward if outward.sum() >= inward.sum() else inward
    if on.sum() < max(8, 0.5 * radius * np.radians(MIN_ARC_DEGREES)):
        return None
    angles = np.sort(np.degrees(np.arctan2(rel[on, 1], rel[on, 0])))
    spread = 360.0 - float(np.max(np.diff(angles, append=angles[0] + 360.0)))  # less the widest gap
    return on if spread >= MIN_ARC_DEGREES else None


def _plausible(circle: tuple[np.ndarray, float], centre: np.ndarray) -> bool:
    """A head, not an edge of something else: near the view's centre and head-sized."""
    middle, radius = circle
    return bool(np.linalg.norm(middle - centre) <= MAX_OFF_CENTRE_PX and RADIUS_PX[0] <= radius <= RADIUS_PX[1])


def _circle(points: np.ndarray) -> tuple[np.ndarray, float]:
    """The circle through ``points`` (n, 2) nearest them (least squares of their distances to it):
    centre and radius. The algebraic fit it starts from pulls a short arc's circle in, towards the
    arc (a head the bit half hides); a few Gauss-Newton steps on the distances undo that."""
    a = np.column_stack([2 * points, np.ones(len(points))])
    (cx, cy, c), *_ = np.linalg.lstsq(a, (points ** 2).sum(axis=1), rcond=None)
    middle, radius = np.array([cx, cy]), float(np.sqrt(max(c + cx * cx + cy * cy, 0.0)))
    for _ in range(FIT_STEPS):
        rel = points - middle
        distance = np.maximum(np.linalg.norm(rel, axis=1), 1e-9)
        jacobian = np.column_stack([-rel / distance[:, None], -np.ones(len(points))])
        step, *_ = np.linalg.lstsq(jacobian, radius - distance, rcond=None)
        middle, radius = middle + step[:2], radius + float(step[2])
        if np.abs(step).max() < 1e-4:
            break
    return middle, radius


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


class MicroCameraLocator:
    """The sim world's recess locator (``sim.world.RecessLocator``) from this module's head finder:
    the tool tip's lateral offset (m) from the head seen in the micro-camera frame (minus the
    correction), or None. It reads the ``READ_SIDE_PX`` square at the frame's centre."""

    window_side: int | None = READ_SIDE_PX

    def __call__(self, frame: Frame, tip: np.ndarray, head_z: float) -> np.ndarray | None:
        shift = correction(frame, tip, head_z)
        return None if shift is None else -shift


@dataclass(frozen=True, slots=True)
class Alignment:
    aligned: bool
    iterations: int
    last_correction: float  # m: size of the last measured correction


def align(frame_at: Callable[[], tuple[Frame, np.ndarray]], move: Callable[[np.ndarray], None], head_z: float,
          tolerance: float = 0.0003, tries: int = 6, trust_within: float = 0.0) -> Alignment:
    """Measure and correct until the measured offset is within ``tolerance`` or ``tries`` run out;
    a measured offset within ``trust_within`` is corrected and the loop ends with no frame to check
    it; a frame with no head found is followed by one from past the bit (``past_the_bit``), and
    the tool goes back where no head is found from there (as the sim's ``align`` primitive); a
    head found from there is corrected for as any other. ``frame_at`` gives a micro-camera frame
    and the tool tip now; ``move`` applies an in-plane shift. ``iterations``: the frames it took."""
    size = float("inf")
    peek: np.ndarray | None = None  # the look past the bit, while no head has been found from it
    attempt = 0
    for attempt in range(1, tries + 1):
        frame, tip = frame_at()
        shift = correction(frame, tip, head_z)
        if shift is None and peek is None:
            peek = past_the_bit(frame.camera_to_world, tip)
            move(peek)
            continue
        if shift is None:
            break
        peek = None
        size = float(np.hypot(*shift))
        if size <= tolerance:
            return Alignment(True, attempt, size)
        move(shift)
        if size <= trust_within:
            return Alignment(True, attempt, size)
    if peek is not None:
        move(-peek)  # nothing found past the bit: back where the look began
    return Alignment(False, attempt, size)
