"""Calibration with ArUco markers (OpenCV): board poses, the eye-in-hand hand-eye transform, arm bases.

A board of markers on the bench defines where the world frame is (its pose in the world is
declared). The arm carrying the camera looks at it from several poses: with the flange poses its
controller reports, ``cv2.calibrateHandEye`` solves AX = XB for the camera on the flange, and the
closed chain base -> flange -> camera -> board gives the base in the world; both are then refined on
the corners' reprojection error. Every other arm carries a small plate of markers on its tool; the
calibrated camera (whose pose in the world is known from its arm) sees it while that arm moves, and
the same solver, in its eye-to-hand form, gives that arm's base and the plate's mount. Poses are 4x4
matrices; ``a_from_b`` maps coordinates in frame b to frame a.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from engine.errors import EgrapError

HAND_EYE_METHOD = cv2.CALIB_HAND_EYE_PARK


class CalibrationError(EgrapError):
    """A calibration cannot be made from what was seen (marker not found, too few or too alike poses)."""


@dataclass(frozen=True)
class MarkerBoard:
    """A grid of ArUco markers printed on one sheet. Board frame: origin at the grid's centre, x along
    its rows (left to right as printed), y up its columns, z out of the printed face."""

    dictionary: str       # an OpenCV predefined dictionary, e.g. DICT_5X5_100
    columns: int
    rows: int
    marker: float         # m: side of one marker, its black border included
    gap: float            # m between neighbouring markers
    first_id: int = 0     # ids run row by row from the top left
    margin: float = 0.01  # m of white around the grid

    @property
    def ids(self) -> range:
        return range(self.first_id, self.first_id + self.columns * self.rows)

    def aruco_dictionary(self) -> cv2.aruco.Dictionary:
        code = getattr(cv2.aruco, self.dictionary, None)
        if not self.dictionary.startswith("DICT_") or not isinstance(code, int):
            raise CalibrationError(f"'{self.dictionary}' is not an OpenCV ArUco dictionary (e.g. DICT_5X5_100)")
        dictionary = cv2.aruco.getPredefinedDictionary(code)
        if self.ids.stop > dictionary.bytesList.shape[0]:
            raise CalibrationError(f"{self.dictionary} has {dictionary.bytesList.shape[0]} markers; the board "
                                   f"needs ids {self.ids.start}..{self.ids.stop - 1}")
        return dictionary

    def corners(self) -> dict[int, np.ndarray]:
        """Each marker's corners (4 x 3, board frame) in ArUco's order: top left, top right, bottom right,
        bottom left as printed."""
        pitch, half = self.marker + self.gap, self.marker / 2
        found = {}
        for r in range(self.rows):
            for c in range(self.columns):
                x, y = (c - (self.columns - 1) / 2) * pitch, ((self.rows - 1) / 2 - r) * pitch
                found[self.first_id + r * self.columns + c] = np.array(
                    [[x - half, y + half, 0.0], [x + half, y + half, 0.0],
                     [x + half, y - half, 0.0], [x - half, y - half, 0.0]])
        return found

    def image(self, pixel: float) -> np.ndarray:
        """The sheet as grey pixels of ``pixel`` metres (margin included); every length must be a whole
        number of pixels, so that the printed corners are where :meth:`corners` says."""
        marker, gap, margin = (_pixels(v, pixel, name) for v, name in
                               ((self.marker, "marker"), (self.gap, "gap"), (self.margin, "margin")))
        dictionary = self.aruco_dictionary()
        width = 2 * margin + self.columns * marker + (self.columns - 1) * gap
        height = 2 * margin + self.rows * marker + (self.rows - 1) * gap
        sheet = np.full((height, width), 255, dtype=np.uint8)
        for r in range(self.rows):
            for c in range(self.columns):
                top, left = margin + r * (marker + gap), margin + c * (marker + gap)
                sheet[top:top + marker, left:left + marker] = cv2.aruco.generateImageMarker(
                    dictionary, self.first_id + r * self.columns + c, marker)
        return sheet


def _pixels(length: float, pixel: float, name: str) -> int:
    count = round(length / pixel)
    if count < 1 or abs(count * pixel - length) > 1e-9:
        raise CalibrationError(f"the board's {name} ({length} m) is not a whole number of {pixel} m pixels")
    return count


@dataclass(frozen=True)
class Camera:
    """Pinhole intrinsics (pixel-index coordinates) and OpenCV distortion coefficients."""

    matrix: np.ndarray
    distortion: np.ndarray
    width: int
    height: int


@dataclass(frozen=True)
class BoardView:
    """A board seen in one image: its pose in the camera frame, how many of its markers were found,
    the RMS reprojection error of their corners (px), and the corners (board frame) with the pixels
    they were found at."""

    camera_from_board: np.ndarray
    markers: int
    rms_px: float
    points: np.ndarray
    pixels: np.ndarray


def detect_markers(image: np.ndarray, board: MarkerBoard) -> dict[int, np.ndarray]:
    """The board's markers found in an RGB or grey image: id -> 4 x 2 corner pixels (sub-pixel)."""
    grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2GRAY)
    parameters = cv2.aruco.DetectorParameters()
    parameters.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    detector = cv2.aruco.ArucoDetector(board.aruco_dictionary(), parameters)
    corners, ids, _ = detector.detectMarkers(grey)
    if ids is None:
        return {}
    found: dict[int, list[np.ndarray]] = {}
    for marker_id, quad in zip((int(i) for i in ids.ravel()), corners, strict=True):
        if marker_id in board.ids:
            found.setdefault(marker_id, []).append(quad.reshape(4, 2).astype(np.float64))
    return {i: quads[0] for i, quads in found.items() if len(quads) == 1}  # an id seen twice is ambiguous


def board_pose(image: np.ndarray, board: MarkerBoard, camera: Camera, min_markers: int = 2) -> BoardView | None:
    """The board's pose from the markers found in ``image`` (None with fewer than ``min_markers``)."""
    found = detect_markers(image, board)
    if len(found) < min_markers:
        return None
    points = board.corners()
    ids = sorted(found)
    world = np.concatenate([points[i] for i in ids])
    pixels = np.concatenate([found[i] for i in ids])
    ok, rvec, tvec = cv2.solvePnP(world, pixels, camera.matrix, camera.distortion, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        return None
    rvec, tvec = cv2.solvePnPRefineLM(world, pixels, camera.matrix, camera.distortion, rvec, tvec)
    projected, _ = cv2.projectPoints(world, rvec, tvec, camera.matrix, camera.distortion)
    rms = float(np.sqrt(np.mean(np.sum((projected.reshape(-1, 2) - pixels) ** 2, axis=1))))
    return BoardView(_matrix(cv2.Rodrigues(rvec)[0], tvec.ravel()), len(ids), rms, world, pixels)


# --- poses --------------------------------------------------------------------------------------
def _matrix(rotation: np.ndarray, translation: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = rotation, np.asarray(translation, dtype=float).ravel()
    return out


def inverse(pose: np.ndarray) -> np.ndarray:
    r = pose[:3, :3].T
    return _matrix(r, -r @ pose[:3, 3])


def mean_pose(poses: Sequence[np.ndarray]) -> np.ndarray:
    """The mean position and the chordal mean rotation (the rotation nearest the mean matrix)."""
    u, _, vt = np.linalg.svd(np.mean([p[:3, :3] for p in poses], axis=0))
    rotation = u @ np.diag([1.0, 1.0, np.linalg.det(u @ vt)]) @ vt
    return _matrix(rotation, np.mean([p[:3, 3] for p in poses], axis=0))


def pose_difference(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """Distance (m) and rotation angle (degrees) between two poses."""
    relative = a[:3, :3].T @ b[:3, :3]
    angle = np.degrees(np.arccos(np.clip((np.trace(relative) - 1) / 2, -1.0, 1.0)))
    return float(np.linalg.norm(a[:3, 3] - b[:3, 3])), float(angle)


@dataclass(frozen=True)
class Residual:
    """How far the closed chain of each view lands from the mean: RMS distance (m) and angle (deg)."""

    position: float
    rotation: float


def _spread(poses: Sequence[np.ndarray], mean: np.ndarray) -> Residual:
    d = np.array([pose_difference(mean, p) for p in poses])
    return Residual(float(np.sqrt(np.mean(d[:, 0] ** 2))), float(np.sqrt(np.mean(d[:, 1] ** 2))))


MIN_POSES = 3  # AX = XB needs two motions with non-parallel axes, so three poses at the least
MIN_TURN_DEG = 5.0


def _check_motions(flange_in_base: Sequence[np.ndarray], what: str) -> None:
    """Enough poses, turned about at least two different axes (else the hand-eye rotation is unknown)."""
    if len(flange_in_base) < MIN_POSES:
        raise CalibrationError(f"{what}: {len(flange_in_base)} usable pose(s); the hand-eye calibration "
                               f"needs at least {MIN_POSES}, turned about different axes")
    axes = []
    for pose in flange_in_base[1:]:
        rvec = cv2.Rodrigues(flange_in_base[0][:3, :3].T @ pose[:3, :3])[0].ravel()
        if np.degrees(np.linalg.norm(rvec)) >= MIN_TURN_DEG:
            axes.append(rvec / np.linalg.norm(rvec))
    if not any(np.linalg.norm(np.cross(a, b)) > np.sin(np.radians(MIN_TURN_DEG)) for a in axes for b in axes):
        raise CalibrationError(f"{what}: the poses turn the tool about one axis only (or by less than "
                               f"{MIN_TURN_DEG:g} deg); tilt it about two different axes between views")


def _hand_eye(gripper_to_base: Sequence[np.ndarray], target_to_camera: Sequence[np.ndarray]) -> np.ndarray:
    rotation, translation = cv2.calibrateHandEye(
        [p[:3, :3] for p in gripper_to_base], [p[:3, 3] for p in gripper_to_base],
        [p[:3, :3] for p in target_to_camera], [p[:3, 3] for p in target_to_camera], method=HAND_EYE_METHOD)
    return _matrix(rotation, translation)


def _delta(p: np.ndarray) -> np.ndarray:
    return _matrix(cv2.Rodrigues(p[:3])[0], p[3:])


def _reprojection(transforms: Sequence[np.ndarray], views: Sequence[BoardView], camera: Camera) -> np.ndarray:
    """Pixel residuals of every view's corners seen through ``transforms`` (camera_from_board each)."""
    out = []
    for pose, view in zip(transforms, views, strict=True):
        projected, _ = cv2.projectPoints(view.points, cv2.Rodrigues(pose[:3, :3])[0], pose[:3, 3],
                                         camera.matrix, camera.distortion)
        out.append((projected.reshape(-1, 2) - view.pixels).ravel())
    return np.concatenate(out)


REFINE_ROUNDS = 40


def refine_chain(left: Sequence[np.ndarray], middle: Sequence[np.ndarray], u: np.ndarray, v: np.ndarray,
                 views: Sequence[BoardView], camera: Camera) -> tuple[np.ndarray, np.ndarray, float]:
    """The two unknown transforms of ``camera_from_board_i = left_i @ U @ middle_i @ V``, refined from
    ``u`` and ``v`` by Levenberg-Marquardt on the corners' reprojection error over all views at once;
    with the final RMS error (px)."""
    def residuals(x: np.ndarray) -> np.ndarray:
        uu, vv = u @ _delta(x[:6]), v @ _delta(x[6:])
        return _reprojection([a @ uu @ b @ vv for a, b in zip(left, middle, strict=True)], views, camera)

    x, damping, step_size = np.zeros(12), 1e-3, 1e-7
    r = residuals(x)
    for _ in range(REFINE_ROUNDS):
        jacobian = np.column_stack([(residuals(x + step_size * e) - r) / step_size for e in np.eye(12)])
        normal, gradient = jacobian.T @ jacobian, jacobian.T @ r
        step = -np.linalg.solve(normal + damping * np.diag(np.diag(normal)), gradient)
        trial = residuals(x + step)
        if trial @ trial < r @ r:
            x, r, damping = x + step, trial, damping / 10
            if np.linalg.norm(step) < 1e-10:
                break
        else:
            damping *= 10
            if damping > 1e8:
                break
    return u @ _delta(x[:6]), v @ _delta(x[6:]), float(np.sqrt(np.mean(r.reshape(-1, 2) ** 2) * 2))


@dataclass(frozen=True)
class EyeInHand:
    """The camera on the flange (``flange_from_camera``) and the arm base in the world."""

    flange_from_camera: np.ndarray
    world_from_base: np.ndarray
    residual: Residual
    rms_px: float
    views: int


def eye_in_hand(base_from_flange: Sequence[np.ndarray], views: Sequence[BoardView], camera: Camera,
                world_from_board: np.ndarray, what: str = "eye-in-hand camera") -> EyeInHand:
    """Solve AX = XB for the camera on the flange from paired views (``cv2.calibrateHandEye``), take the
    board in the base frame from the closed chain, refine both on the reprojection error, then place
    the base in the world through the board."""
    _check_motions(base_from_flange, what)
    boards = [v.camera_from_board for v in views]
    guess = _hand_eye(base_from_flange, boards)
    base_from_board = mean_pose([f @ guess @ c for f, c in zip(base_from_flange, boards, strict=True)])
    camera_from_flange, base_from_board, rms = refine_chain(
        [np.eye(4)] * len(views), [inverse(f) for f in base_from_flange], inverse(guess), base_from_board,
        views, camera)
    flange_from_camera = inverse(camera_from_flange)
    chains = [f @ flange_from_camera @ c for f, c in zip(base_from_flange, boards, strict=True)]
    return EyeInHand(flange_from_camera, world_from_board @ inverse(base_from_board),
                     _spread(chains, base_from_board), rms, len(views))


@dataclass(frozen=True)
class CarriedPlate:
    """An arm calibrated through a plate on its tool: its base in the world and the plate's mount."""

    world_from_base: np.ndarray
    flange_from_plate: np.ndarray
    residual: Residual
    rms_px: float
    views: int


def carried_plate(base_from_flange: Sequence[np.ndarray], camera_from_world: Sequence[np.ndarray],
                  views: Sequence[BoardView], camera: Camera, what: str = "marker plate") -> CarriedPlate:
    """The eye-to-hand form of AX = XB: the plate is fixed on the flange and seen by a calibrated camera
    (``camera_from_world`` of each view); the unknown fixed transform is the world in the base frame.
    Refined like :func:`eye_in_hand`."""
    _check_motions(base_from_flange, what)
    world_from_plate = [inverse(c) @ v.camera_from_board for c, v in zip(camera_from_world, views, strict=True)]
    flange_from_base = [inverse(p) for p in base_from_flange]
    base_from_world = _hand_eye(flange_from_base, world_from_plate)
    mount = mean_pose([f @ base_from_world @ w for f, w in zip(flange_from_base, world_from_plate, strict=True)])
    world_from_base, mount, rms = refine_chain(camera_from_world, base_from_flange, inverse(base_from_world),
                                               mount, views, camera)
    mounts = [f @ inverse(world_from_base) @ w for f, w in zip(flange_from_base, world_from_plate, strict=True)]
    return CarriedPlate(world_from_base, mount, _spread(mounts, mount), rms, len(views))
