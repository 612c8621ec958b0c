"""A calibration session: the recorded views of a cell, and the one solve that turns them into a calibration.

A session holds what a calibration may see, and nothing else: the camera's intrinsics, the board and
plate as printed, where the board lies in the world, and per view an image with the flange poses the
arms' controllers reported. The sim renders one in memory (``egrap/sim_calibration.py``); a real cell's
is read from a folder (``session.yaml`` and its PNG images, docs/calibration.md); both are solved by
:func:`solve_session` with the same solver functions. A folder is written whole by :func:`write_session`.
"""
from __future__ import annotations

import os
import shutil
import tempfile
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import cv2
import numpy as np
import yaml

from egrap.perception.calibration import (
    MIN_POSES,
    BoardView,
    CalibrationError,
    Camera,
    CarriedPlate,
    EyeInHand,
    MarkerBoard,
    board_pose,
    carried_plate,
    eye_in_hand,
    inverse,
)
from engine.cell.model import Cell
from engine.errors import EgrapError, InvalidInputError, Problem, UsageError
from engine.geometry import quat_from_rpy, rpy_of
from engine.pack.documents import DocumentKind, load_checked, parse_checked
from engine.pack.yaml_source import Document, JsonPath, display_path
from engine.suggest import did_you_mean
from sim.poses import matrix, quaternion

SESSION = DocumentKind("egrap_calibration_session", "calibration-session.schema.json")
SESSION_FILE = "session.yaml"
BOARD_MIN_MARKERS = 4        # board markers a view must show
PLATE_MIN_MARKERS = 2        # a plate has few markers; two give a pose
UNIT_TOLERANCE = 1e-3        # how far from 1 a reported quaternion's norm may be (it is normalised)
ORTHONORMAL_TOLERANCE = 1e-4  # how far a reported 4x4's rotation may be from a rotation
DISTORTION_LENGTHS = (4, 5, 8, 12, 14)  # what OpenCV reads as distortion coefficients
MAX_CAMERA_CONDITION = 1e12  # a camera matrix worse conditioned than this cannot be inverted to rays

Kind = Literal["board", "plate"]
RecordedIn = Literal["sim", "real"]


@dataclass(frozen=True)
class SessionView:
    """One recorded image: a board view (the camera's arm moved) or a plate view (``arm`` showed its
    plate); ``flange`` is ``arm``'s flange in its base frame, ``camera_flange`` the camera arm's (plate views)."""

    kind: Kind
    arm: str
    image: np.ndarray                   # RGB
    flange: np.ndarray                  # base_from_flange, 4x4
    camera_flange: np.ndarray | None = None
    name: str = ""                      # the image file, for messages


@dataclass(frozen=True)
class RecordedSession:
    """Everything a calibration may see. ``document`` is the session.yaml it was read from (None in memory)."""

    cell: str
    recorded_in: RecordedIn
    camera_name: str
    camera_arm: str
    camera: Camera
    board: MarkerBoard
    world_from_board: np.ndarray
    plate: MarkerBoard | None
    views: tuple[SessionView, ...]
    min_markers: int = BOARD_MIN_MARKERS
    document: Document | None = field(default=None, repr=False)
    folder: str | None = None

    def fail(self, path: JsonPath, message: str) -> EgrapError:
        """A problem at ``path`` of session.yaml (located) or, for a session in memory, a CalibrationError."""
        if self.document is None:
            where = f"view {path[1]} " if len(path) > 1 and path[0] == "views" else ""
            return CalibrationError(f"{where}{message}".strip())
        return InvalidInputError([self.document.problem(path, message)])


@dataclass(frozen=True)
class CameraCalibration:
    name: str
    arm: str
    camera: Camera
    solution: EyeInHand
    rms_px: float             # mean over the views of each view's RMS corner reprojection error


@dataclass(frozen=True)
class CellCalibration:
    """Everything one calibration found, with where the board was declared to lie."""

    cell: str
    source: str                              # "simulated" (recorded in the sim) or "measured" (on a real cell)
    recorded_in: RecordedIn
    board: MarkerBoard
    world_from_board: np.ndarray
    plate: MarkerBoard
    camera: CameraCalibration
    plates: dict[str, CarriedPlate]
    session: str | None = None               # the session folder solved, if it came from one
    truth_error: dict[str, tuple[float, float]] = field(default_factory=dict)  # (m, deg), simulated only

    def world_from_base(self, arm: str) -> np.ndarray:
        if arm == self.camera.arm:
            return self.camera.solution.world_from_base
        return self.plates[arm].world_from_base


# --- the solve ----------------------------------------------------------------------------------
def _indices(session: RecordedSession, kind: Kind, arm: str) -> list[int]:
    return [i for i, v in enumerate(session.views) if v.kind == kind and v.arm == arm]


def _seen(session: RecordedSession, index: int, board: MarkerBoard, least: int) -> BoardView:
    view = session.views[index]
    seen = board_pose(view.image, board, session.camera, least)
    if seen is None:
        what = "board" if view.kind == "board" else f"plate on arm '{view.arm}'"
        raise session.fail(("views", index, "image"), f"image {view.name or index}: the {what} is not seen "
                           f"(fewer than {least} of its markers {board.dictionary} ids {board.ids.start}.."
                           f"{board.ids.stop - 1} found); retake the view with the whole {view.kind} in sight, "
                           f"or leave the view out")
    return seen


@contextmanager
def _located(session: RecordedSession, indices: Sequence[int]) -> Iterator[None]:
    """A solver's refusal (too few or too alike poses), located at the first of the views it was given."""
    try:
        yield
    except CalibrationError as refused:
        raise session.fail(("views", indices[0]) if indices else ("views",), str(refused)) from None


def _views_of(indices: Sequence[int]) -> str:
    return f"views {', '.join(str(i) for i in indices)}"


def solve_session(session: RecordedSession, report: Callable[[str], None] = lambda _: None) -> CellCalibration:
    """The camera's hand-eye transform and arm base from its board views, then each other arm's base
    from its plate views; only the images, the intrinsics and the reported flange poses are used."""
    arm, camera = session.camera_arm, session.camera
    board_indices = _indices(session, "board", arm)
    boards = [_seen(session, i, session.board, session.min_markers) for i in board_indices]
    with _located(session, board_indices):
        solution = eye_in_hand([session.views[i].flange for i in board_indices], boards, camera,
                               session.world_from_board,
                               f"camera '{session.camera_name}' on arm '{arm}' ({_views_of(board_indices)})")
    report(f"{session.camera_name}: {len(boards)} views of the board, hand-eye solved")
    plates: dict[str, CarriedPlate] = {}
    carriers = list(dict.fromkeys(v.arm for v in session.views if v.kind == "plate"))
    for carrier in carriers:
        if session.plate is None:
            raise session.fail((), "the session has plate views but no 'plate': give the plate's markers")
        indices = _indices(session, "plate", carrier)
        seen = [_seen(session, i, session.plate, PLATE_MIN_MARKERS) for i in indices]
        watching = []
        for i in indices:
            chain = session.views[i].camera_flange
            if chain is None:
                raise session.fail(("views", i), "a plate view needs 'camera_flange': the camera arm's flange "
                                   "pose when the image was taken")
            watching.append(inverse(solution.world_from_base @ chain @ solution.flange_from_camera))
        with _located(session, indices):
            plates[carrier] = carried_plate([session.views[i].flange for i in indices], watching, seen, camera,
                                            f"plate on arm '{carrier}' ({_views_of(indices)})")
        report(f"{carrier}: {len(seen)} views of its plate, base solved")
    return CellCalibration(
        session.cell, "simulated" if session.recorded_in == "sim" else "measured", session.recorded_in,
        session.board, session.world_from_board, session.plate or session.board,
        CameraCalibration(session.camera_name, arm, camera, solution, float(np.mean([b.rms_px for b in boards]))),
        plates, session.folder)


# --- the folder: writing --------------------------------------------------------------------------
def markers_entry(board: MarkerBoard) -> dict[str, Any]:
    return {"dictionary": board.dictionary, "columns": board.columns, "rows": board.rows, "marker": board.marker,
            "gap": board.gap, "first_id": board.first_id, "margin": board.margin}


def pose_entry(pose: np.ndarray) -> dict[str, list[float]]:
    """A 4x4 pose as ``position`` (m) and ``rpy_deg`` (R = Rz Ry Rx), rounded for reading."""
    return {"position": [round(float(v), 6) for v in pose[:3, 3]],
            "rpy_deg": [round(v, 4) for v in rpy_of(quaternion(pose[:3, :3]))]}


def _flange_entry(pose: np.ndarray) -> dict[str, list[float]]:
    """A reported flange pose, unrounded: position (m) and quaternion (x, y, z, w)."""
    return {"position": [float(v) for v in pose[:3, 3]], "quaternion_xyzw": list(quaternion(pose[:3, :3]))}


def session_document(session: RecordedSession, images: Sequence[str]) -> dict[str, Any]:
    k = session.camera.matrix
    views = []
    for view, image in zip(session.views, images, strict=True):
        entry: dict[str, Any] = {"image": image, "kind": view.kind, "arm": view.arm,
                                 "flange": _flange_entry(view.flange)}
        if view.camera_flange is not None:
            entry["camera_flange"] = _flange_entry(view.camera_flange)
        views.append(entry)
    return {
        SESSION.version_key: SESSION.supported[-1],
        "cell": session.cell,
        "recorded_in": session.recorded_in,
        "camera": {"name": session.camera_name, "width": session.camera.width, "height": session.camera.height,
                   "fx": float(k[0, 0]), "fy": float(k[1, 1]), "cx": float(k[0, 2]), "cy": float(k[1, 2]),
                   "distortion": [float(v) for v in session.camera.distortion]},
        "board": {**markers_entry(session.board), "pose": {
            "position": [float(v) for v in session.world_from_board[:3, 3]],
            "rpy_deg": list(rpy_of(quaternion(session.world_from_board[:3, :3])))}},
        **({"plate": markers_entry(session.plate)} if session.plate is not None else {}),
        "min_markers": session.min_markers,
        "views": views,
    }


def write_session(folder: Path, session: RecordedSession) -> None:
    """``folder``/session.yaml and ``folder``/views/NN_<kind>_<arm>.png, written whole: into a temporary
    folder beside it, renamed into place. ``folder`` must not exist, or be empty."""
    if folder.exists() and (not folder.is_dir() or any(folder.iterdir())):
        raise UsageError(f"{folder} already exists and is not an empty folder; give a new folder for the session")
    folder.parent.mkdir(parents=True, exist_ok=True)
    temporary = Path(tempfile.mkdtemp(prefix=f".{folder.name}.", suffix=".tmp", dir=folder.parent))
    try:
        (temporary / "views").mkdir()
        names = []
        for i, view in enumerate(session.views):
            name = f"views/{i:02d}_{view.kind}_{view.arm}.png"
            ok, data = cv2.imencode(".png", np.ascontiguousarray(view.image[:, :, ::-1]))
            if not ok:
                raise EgrapError(f"could not encode view {i} as PNG")
            (temporary / name).write_bytes(data.tobytes())
            names.append(name)
        text = (f"# eGRAP calibration session of cell '{session.cell}' (recorded in the {session.recorded_in}); "
                f"solve it with 'egrap calibrate --session {folder.name} --out calibration.yaml'\n"
                + yaml.safe_dump(session_document(session, names), sort_keys=False, width=120,
                                 default_flow_style=None))
        parse_checked(text, str(folder / SESSION_FILE), SESSION)
        (temporary / SESSION_FILE).write_text(text, encoding="utf-8")
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(temporary, 0o777 & ~umask)  # mkdtemp's folder is private; a session folder is not
        os.replace(temporary, folder)
    except BaseException:
        shutil.rmtree(temporary, ignore_errors=True)
        raise


# --- the folder: reading --------------------------------------------------------------------------
class _Reader:
    """Reads a checked session.yaml against the cell, collecting every problem."""

    def __init__(self, document: Document, folder: Path, cell: Cell):
        self.document, self.folder, self.cell = document, folder, cell
        self.problems: list[Problem] = []

    def problem(self, path: JsonPath, message: str) -> None:
        self.problems.append(self.document.problem(path, message))

    def pose(self, path: JsonPath, entry: dict[str, Any]) -> np.ndarray | None:
        """A reported flange pose: position (m) + quaternion_xyzw, or a 4x4 matrix."""
        out = np.eye(4)
        if "matrix" in entry:
            if "position" in entry or "quaternion_xyzw" in entry:
                self.problem(path, "give either 'matrix' or 'position' with 'quaternion_xyzw', not both")
                return None
            m = np.asarray(entry["matrix"], dtype=float)
            rotation = m[:3, :3]
            if not np.allclose(m[3], (0, 0, 0, 1)):
                self.problem((*path, "matrix", 3), f"the last row of a pose matrix must be [0, 0, 0, 1]; got "
                                                   f"{[float(v) for v in m[3]]}")
                return None
            error = float(np.abs(rotation.T @ rotation - np.eye(3)).max())
            if error > ORTHONORMAL_TOLERANCE or np.linalg.det(rotation) < 0:
                self.problem((*path, "matrix"), f"the upper 3x3 is not a rotation (R^T R differs from I by "
                                                f"{error:.2g}, det {np.linalg.det(rotation):.3f}); give a "
                                                f"rotation with the translation in metres")
                return None
            u, _, vt = np.linalg.svd(rotation)
            out[:3, :3], out[:3, 3] = u @ vt, m[:3, 3]
            return out
        if "position" not in entry or "quaternion_xyzw" not in entry:
            missing = "quaternion_xyzw" if "position" in entry else "position"
            self.problem(path, f"missing '{missing}': give 'position' (m) with 'quaternion_xyzw', or 'matrix' (4x4)")
            return None
        q = np.asarray(entry["quaternion_xyzw"], dtype=float)
        norm = float(np.linalg.norm(q))
        if abs(norm - 1) > UNIT_TOLERANCE:
            self.problem((*path, "quaternion_xyzw"), f"not a unit quaternion (norm {norm:.4g}); give x, y, z, w "
                                                     f"of the flange's rotation, norm 1")
            return None
        out[:3, :3], out[:3, 3] = matrix(q / norm), entry["position"]
        return out

    def image(self, path: JsonPath, name: str, camera: Camera) -> np.ndarray | None:
        file = (self.folder / name).resolve()
        if Path(name).is_absolute() or not file.is_relative_to(self.folder.resolve()):
            self.problem(path, f"image '{name}' must be a path inside the session folder, relative to it")
            return None
        if not file.is_file():
            self.problem(path, f"image '{name}' not found (looked for {display_path(file)})")
            return None
        bgr = cv2.imread(str(file), cv2.IMREAD_COLOR)
        if bgr is None:
            self.problem(path, f"image '{name}' could not be read as an image; give a PNG")
            return None
        height, width = bgr.shape[:2]
        if (width, height) != (camera.width, camera.height):
            self.problem(path, f"image '{name}' is {width} x {height} px; the camera's images are "
                               f"{camera.width} x {camera.height} (camera.width, camera.height)")
            return None
        return np.ascontiguousarray(bgr[:, :, ::-1])

    def camera(self, data: dict[str, Any]) -> Camera:
        distortion = data.get("distortion", [0.0] * 5)
        if len(distortion) not in DISTORTION_LENGTHS:
            self.problem(("camera", "distortion"), f"{len(distortion)} distortion coefficients; OpenCV reads "
                                                   f"{', '.join(map(str, DISTORTION_LENGTHS))} (k1 k2 p1 p2 [k3 ...])")
            distortion = [0.0] * 5
        k = np.array([[data["fx"], 0.0, data["cx"]], [0.0, data["fy"], data["cy"]], [0.0, 0.0, 1.0]])
        self.check_intrinsics(data, k)
        return Camera(k, np.asarray(distortion, dtype=float), data["width"], data["height"])

    def check_intrinsics(self, data: dict[str, Any], k: np.ndarray) -> None:
        """A camera matrix the solver can invert to rays: a focal length of 1e-300 px, or one of 1e300,
        makes every ray, and so the calibration, singular (the reader refuses NaN and infinities)."""
        condition = float(np.linalg.cond(k))
        if not condition <= MAX_CAMERA_CONDITION:
            self.problem(("camera",), f"these intrinsics make the camera matrix singular (condition number "
                                      f"{condition:.3g}, above {MAX_CAMERA_CONDITION:g}): fx {data['fx']:g}, fy "
                                      f"{data['fy']:g}, cx {data['cx']:g}, cy {data['cy']:g} px; give the focal "
                                      f"lengths and principal point in pixels (fx and fy near the image's width "
                                      f"for a usual lens)")

    def camera_arm(self, name: str) -> str:
        holders = [a.name for a in self.cell.arms.values() if name in a.cameras]
        if not holders:
            on_arms = [c for a in self.cell.arms.values() for c in a.cameras]
            self.problem(("camera", "name"), f"camera '{name}' is not on an arm of cell '{self.cell.name}' (cameras "
                                             f"on arms: {', '.join(on_arms) or 'none'}){did_you_mean(name, on_arms)}")
            return ""
        return holders[0]

    def view(self, index: int, entry: dict[str, Any], camera_arm: str, camera: Camera) -> SessionView | None:
        path: JsonPath = ("views", index)
        kind, arm = entry["kind"], entry["arm"]
        if arm not in self.cell.arms:
            self.problem((*path, "arm"), f"cell '{self.cell.name}' has no arm '{arm}' (its arms: "
                                         f"{', '.join(self.cell.arms)}){did_you_mean(arm, self.cell.arms)}")
        elif camera_arm and kind == "board" and arm != camera_arm:
            self.problem((*path, "arm"), f"a board view is taken by the camera's arm '{camera_arm}', not '{arm}'; "
                                         f"a view of another arm is a plate view (kind: plate)")
        elif camera_arm and kind == "plate" and arm == camera_arm:
            self.problem((*path, "arm"), f"arm '{arm}' carries the camera; a plate view is of another arm "
                                         f"showing its plate")
        if kind == "plate" and "camera_flange" not in entry:
            self.problem(path, "a plate view needs 'camera_flange': the camera arm's flange pose (in its base "
                               "frame) when the image was taken")
        if kind == "board" and "camera_flange" in entry:
            self.problem((*path, "camera_flange"), "a board view has the camera's arm's pose in 'flange' only; "
                                                   "remove 'camera_flange'")
        flange = self.pose((*path, "flange"), entry["flange"])
        chain = self.pose((*path, "camera_flange"), entry["camera_flange"]) if "camera_flange" in entry else None
        image = self.image((*path, "image"), entry["image"], camera)
        if flange is None or image is None or (kind == "plate" and chain is None):
            return None
        return SessionView(kind, arm, image, flange, chain, entry["image"])

    def counts(self, views: Sequence[dict[str, Any]], camera_arm: str) -> None:
        """Every arm of the cell needs MIN_POSES views: board views for the camera's arm, plate views else."""
        for arm in self.cell.arms:
            kind = "board" if arm == camera_arm else "plate"
            n = sum(1 for v in views if v["arm"] == arm and v["kind"] == kind)
            if n < MIN_POSES:
                self.problem(("views",), f"arm '{arm}' has {n} {kind} view(s); its calibration needs at least "
                                         f"{MIN_POSES}, the tool turned about different axes between them "
                                         f"(every arm of cell '{self.cell.name}' must be calibrated)")


def load_session(folder: Path, cell: Cell) -> RecordedSession:
    """The session recorded in ``folder`` for ``cell``, images loaded; InvalidInputError with every problem."""
    file = folder / SESSION_FILE
    if not folder.is_dir():
        raise UsageError(f"session folder {folder} not found")
    if not file.is_file():
        raise UsageError(f"{display_path(folder)} has no {SESSION_FILE}; a session folder holds session.yaml and "
                         f"its images (docs/calibration.md)")
    document = load_checked(file, SESSION, display_name=display_path(file))
    data = document.data
    reader = _Reader(document, folder, cell)
    if data["cell"] != cell.name:
        reader.problem(("cell",), f"this session was recorded on cell '{data['cell']}', not '{cell.name}' "
                                  f"(give that cell's file with --cell)")
    camera = reader.camera(data["camera"])
    camera_arm = reader.camera_arm(data["camera"]["name"])
    views = [reader.view(i, v, camera_arm, camera) for i, v in enumerate(data["views"])]
    if camera_arm:
        reader.counts(data["views"], camera_arm)
    markers = data["board"]["columns"] * data["board"]["rows"]
    if data.get("min_markers", BOARD_MIN_MARKERS) > markers:
        reader.problem(("min_markers",), f"a board view cannot show {data['min_markers']} markers: the board has "
                                         f"{markers}; give at most {markers}")
    if any(v["kind"] == "plate" for v in data["views"]) and "plate" not in data:
        reader.problem((), "the session has plate views but no 'plate': give the plate's markers")
    if reader.problems:
        raise InvalidInputError(reader.problems)
    pose = data["board"]["pose"]
    world_from_board = np.eye(4)
    world_from_board[:3, :3] = matrix(quat_from_rpy(*pose["rpy_deg"]))
    world_from_board[:3, 3] = pose["position"]
    return RecordedSession(
        data["cell"], data["recorded_in"], data["camera"]["name"], camera_arm, camera,
        _markers(data["board"]), world_from_board, _markers(data["plate"]) if "plate" in data else None,
        tuple(v for v in views if v is not None), data.get("min_markers", BOARD_MIN_MARKERS), document,
        display_path(folder))


def _markers(entry: dict[str, Any]) -> MarkerBoard:
    return MarkerBoard(entry["dictionary"], entry["columns"], entry["rows"], entry["marker"], entry["gap"],
                       entry["first_id"], entry.get("margin", MarkerBoard.margin))
