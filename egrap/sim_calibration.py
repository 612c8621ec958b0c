"""Calibrating the simulated cell: the board rendered on the bench, a plate on each other arm.

The views are planned with the sim's nominal camera mount (as an operator aims a camera roughly) and
recorded as a session in memory (``egrap/calibration_session.py``): the rendered images, the camera's
intrinsics and the flange poses the arms report. The session is solved as a recorded one is, and
the sim's truth scores the result afterwards; every figure is simulated.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from egrap.calibration_session import (
    BOARD_MIN_MARKERS,
    PLATE_MIN_MARKERS,
    CellCalibration,
    RecordedSession,
    SessionView,
    solve_session,
)
from egrap.perception.calibration import CalibrationError, Camera, MarkerBoard, board_pose, pose_difference
from engine.cell.model import Cell
from engine.pack.model import Pack
from sim.calibration_stage import CalibrationStage, Plate
from sim.cameras import Frame
from sim.markers import Sheet
from sim.model import load_device_model
from sim.poses import Pose, frame_looking, matrix, quaternion
from sim.testbed import SimWorld
from sim.world import SimSettings

TABLE_BOARD = MarkerBoard("DICT_5X5_100", columns=4, rows=3, marker=0.04, gap=0.01, first_id=0)
TOOL_PLATE = MarkerBoard("DICT_5X5_100", columns=2, rows=2, marker=0.035, gap=0.005, first_id=20, margin=0.005)
PRINT_PIXEL = 0.0005                      # m per printed pixel (0.5 mm)
BOARD_AT = (0.0, -0.13, 0.0)              # x, y (m) and yaw (rad) of the board's frame on the bench
# the plate on another arm's tool: clear of the tool body, facing sideways and back up (tool frame)
PLATE_MOUNT: Pose = ((0.0, 0.075, 0.06), quaternion(frame_looking((0.0, 0.7071, -0.7071), (1.0, 0.0, 0.0))))
# where the plate is shown to the camera (from the holder, m)
PLATE_ZONE = (0.0, -0.05, 0.12)
PLATE_SPREAD = (0.08, 0.04, 0.05)
PLATE_TILT_DEG = (20.0, 40.0)            # the plate turned this far from facing the camera
PLATE_CAMERA = (0.0, -0.25, 0.22)         # the camera, from the zone, give or take PLATE_CAMERA_SPREAD
PLATE_CAMERA_SPREAD = (0.08, 0.04, 0.04)
PLATE_AIM = (0.0, -0.05, -0.08)           # where it looks, from the zone


FULL_ORIENTATION = 6  # joints an arm needs to take every tool orientation
AIM_SLACK = 0.02      # m the nearest pose of an arm with fewer may put the tool tip off the one asked
PLANAR_SPREAD = np.radians(25)  # how far round the board from its plane such an arm's views are taken

FrameSink = Callable[[str, Frame], None]


@dataclass(frozen=True)
class SimCalibrationSettings:
    views: int = 12           # eye-in-hand poses looking at the board
    plate_views: int = 20     # poses of each other arm showing its plate
    seed: int = 0
    device: str = "seagate"
    board: MarkerBoard = TABLE_BOARD
    plate: MarkerBoard = TOOL_PLATE
    board_at: tuple[float, float, float] = BOARD_AT
    min_markers: int = BOARD_MIN_MARKERS  # board markers a view must show to count


def _pose_matrix(pose: Pose) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = matrix(pose[1]), pose[0]
    return out


def _camera(frame: Frame) -> Camera:
    h, w = frame.rgb.shape[:2]
    return Camera(frame.intrinsics, np.zeros(5), w, h)


def _tip_for(flange_rotation: np.ndarray, flange: np.ndarray, length: float) -> np.ndarray:
    return flange + flange_rotation[:, 2] * length


def _tilted(direction: np.ndarray, angle: float, rng: np.random.Generator) -> np.ndarray:
    """``direction`` turned by ``angle`` towards a random side (a plate seen obliquely gives a better pose)."""
    d = direction / np.linalg.norm(direction)
    side = np.cross(d, rng.normal(size=3))
    side /= np.linalg.norm(side)
    return np.cos(angle) * d + np.sin(angle) * side


def _where(point: np.ndarray) -> str:
    return "(" + ", ".join(f"{v:.3f}" for v in point) + ") m"


def _looking(eye: np.ndarray, target: np.ndarray, roll: float) -> np.ndarray:
    """A camera rotation (OpenCV axes) at ``eye`` looking at ``target``, turned ``roll`` rad about its axis."""
    return frame_looking(target - eye, (np.cos(roll), np.sin(roll), 0.0))


class ViewRecorder:
    """Records a calibration's views on a stage: the eye-in-hand views of the board, then each arm's plate.
    A view is kept when its markers are found in it (as an operator keeps the views that show the board)."""

    def __init__(self, stage: CalibrationStage, cell: Cell, camera: str, settings: SimCalibrationSettings,
                 rng: np.random.Generator, on_frame: FrameSink | None = None):
        self.stage, self.cell, self.camera, self.settings, self.rng = stage, cell, camera, settings, rng
        self.on_frame = on_frame or (lambda what, frame: None)
        self.spec = stage.world.cameras[camera]
        self.arm = self.spec.arm
        mount = stage.true_hand_eye(camera)  # the nominal mount: aims the views only
        self.nominal = _pose_matrix(mount)
        self.leans_freely = len(stage.world.rigs[self.arm].joint_ids) >= FULL_ORIENTATION

    def aim(self, eye: np.ndarray, rotation: np.ndarray) -> bool:
        """Move the camera's arm so that the camera sits at ``eye`` turned to ``rotation`` (nominally);
        whether it is there. An arm of fewer than six joints cannot take every orientation (an
        xArm5 leans its tool only towards or away from its base): the nearest pose its joints give
        counts where it puts the tool tip within AIM_SLACK of the one asked, as an operator jogging
        it would take it (a view is kept only where it shows the markers, with the flange pose it
        was taken at)."""
        tool = rotation @ self.nominal[:3, :3].T
        flange = eye - tool @ self.nominal[:3, 3]
        tip = _tip_for(tool, flange, self.cell.arms[self.arm].tool.length)
        if self.stage.move(self.arm, tip, tool):
            return True
        missed = float(np.linalg.norm(self.stage.world.rigs[self.arm].tip()[0] - tip))
        return not self.leans_freely and missed <= AIM_SLACK

    def _azimuth(self, centre: np.ndarray) -> float:
        """Where round the board a view is taken from: anywhere on the camera arm's side, or for an
        arm that cannot take every orientation near the vertical plane through its base and the
        board (where its tool can lean), within PLANAR_SPREAD."""
        if self.leans_freely:
            return float(self.rng.uniform(-np.pi, 0.0))
        base = self.cell.arms[self.arm].base
        towards = np.arctan2(base[1] - centre[1], base[0] - centre[0])
        return float(towards + self.rng.uniform(-PLANAR_SPREAD, PLANAR_SPREAD))

    def _leanable(self, target: np.ndarray, eye: np.ndarray) -> np.ndarray:
        """Where the camera looks at ``target`` from: ``eye``, or for an arm that cannot take every
        orientation the point beside it on the vertical plane through its base and ``target``, where
        its tool can lean (as far out from its base axis, as high)."""
        if self.leans_freely:
            return eye
        base = np.asarray(self.cell.arms[self.arm].base, dtype=float)
        towards = (target - base) * np.array([1.0, 1.0, 0.0])
        towards /= np.linalg.norm(towards)
        out = float(np.linalg.norm((eye - base)[:2])) * np.sign(np.dot(eye - base, towards))
        return np.array([base[0] + out * towards[0], base[1] + out * towards[1], eye[2]])

    def board_views(self) -> tuple[list[SessionView], Camera]:
        s = self.settings
        centre = _pose_matrix(self.stage.board_pose)[:3, 3]
        views: list[SessionView] = []
        camera: Camera | None = None
        for _ in range(6 * s.views):
            if len(views) == s.views:
                break
            polar, azimuth = np.radians(self.rng.uniform(5, 35)), self._azimuth(centre)
            distance = self.rng.uniform(0.24, 0.34)
            eye = centre + distance * np.array([np.sin(polar) * np.cos(azimuth), np.sin(polar) * np.sin(azimuth),
                                                np.cos(polar)])
            if not self.aim(eye, _looking(eye, centre, self.rng.uniform(-0.6, 0.6))):
                continue
            frame = self.stage.render(self.camera)
            self.on_frame("board", frame)
            camera = _camera(frame)
            if board_pose(frame.rgb, s.board, camera, s.min_markers) is not None:
                views.append(SessionView("board", self.arm, frame.rgb,
                                         _pose_matrix(self.stage.flange_in_base(self.arm))))
        if camera is None:
            raise CalibrationError(f"arm '{self.arm}' could reach none of the {6 * s.views} poses aimed at the "
                                   f"board at {_where(centre)}: is the board within its reach?")
        if not views:
            raise CalibrationError(f"camera '{self.camera}' saw no marker of the board "
                                   f"({s.board.dictionary}, ids {s.board.ids.start}..{s.board.ids.stop - 1}) "
                                   f"in any of its frames")
        return views, camera

    def plate_views(self, arm: str) -> list[SessionView]:
        """Poses of ``arm`` showing its plate to the camera, which moves between views, with the flange
        poses of both arms each time."""
        s = self.settings
        zone = np.asarray(self.cell.holder) + np.asarray(PLATE_ZONE)
        mount = _pose_matrix(self.stage.true_plate_mount())  # the nominal mount: aims the views only
        views: list[SessionView] = []
        rendered = False
        for _ in range(6 * s.plate_views):
            if len(views) == s.plate_views:
                break
            eye = zone + np.asarray(PLATE_CAMERA) + self.rng.uniform(-1, 1, 3) * np.asarray(PLATE_CAMERA_SPREAD)
            aim_at = zone + np.asarray(PLATE_AIM)
            eye = self._leanable(aim_at, eye)
            if not self.aim(eye, _looking(eye, aim_at, self.rng.uniform(-0.6, 0.6))):
                continue
            centre = zone + self.rng.uniform(-1, 1, 3) * np.asarray(PLATE_SPREAD)
            facing = _tilted(eye - centre, np.radians(self.rng.uniform(*PLATE_TILT_DEG)), self.rng)
            roll = self.rng.uniform(-0.5, 0.5)
            tool = frame_looking(facing, (np.cos(roll), np.sin(roll), 0.0)) @ mount[:3, :3].T
            flange = centre - tool @ mount[:3, 3]
            if not self.stage.move(arm, _tip_for(tool, flange, self.cell.arms[arm].tool.length), tool):
                continue
            frame = self.stage.render(self.camera)
            self.on_frame(f"plate {arm}", frame)
            rendered = True
            if board_pose(frame.rgb, s.plate, _camera(frame), PLATE_MIN_MARKERS) is not None:
                views.append(SessionView("plate", arm, frame.rgb, _pose_matrix(self.stage.flange_in_base(arm)),
                                         _pose_matrix(self.stage.flange_in_base(self.arm))))
        if not rendered:
            raise CalibrationError(f"arms '{self.arm}' and '{arm}' could reach none of the {6 * s.plate_views} "
                                   f"poses that show the plate near {_where(zone)}")
        if not views:
            raise CalibrationError(f"camera '{self.camera}' on arm '{self.arm}' never saw the plate on arm "
                                   f"'{arm}' ({s.plate.dictionary}, ids {s.plate.ids.start}..{s.plate.ids.stop - 1})")
        return views


def eye_in_hand_camera(cell: Cell, camera: str | None) -> str:
    """The camera to calibrate: the one named, or the cell's first RGB-D camera on an arm."""
    on_arms = [c for arm in cell.arms.values() for c in arm.cameras]
    if camera is None:
        rgbd = [c for c in on_arms if cell.cameras.get(c) == "rgbd"]
        if not rgbd:
            raise CalibrationError(f"cell '{cell.name}' has no RGB-D camera on an arm to calibrate")
        return rgbd[0]
    if camera not in on_arms:
        raise CalibrationError(f"camera '{camera}' is not on an arm of cell '{cell.name}' "
                               f"(cameras on arms: {', '.join(on_arms) or 'none'})")
    return camera


@dataclass(frozen=True)
class SimTruth:
    """Where the sim put what a calibration finds: each arm's base, the camera and the plate on their flanges."""

    bases: dict[str, np.ndarray]
    hand_eye: np.ndarray
    plate_mount: np.ndarray

    def errors(self, result: CellCalibration) -> dict[str, tuple[float, float]]:
        """Distance (m) and angle (deg) of each of ``result``'s transforms from the truth."""
        out = {f"base {a}": pose_difference(result.world_from_base(a), pose) for a, pose in self.bases.items()}
        out[f"hand-eye {result.camera.name}"] = pose_difference(result.camera.solution.flange_from_camera,
                                                                self.hand_eye)
        for arm, found in result.plates.items():
            out[f"plate mount {arm}"] = pose_difference(found.flange_from_plate, self.plate_mount)
        return out


def record_in_sim(cell: Cell, pack: Pack, settings: SimCalibrationSettings | None = None, *,
                  camera: str | None = None, truth_cell: Cell | None = None,
                  on_frame: FrameSink | None = None) -> tuple[RecordedSession, SimTruth]:
    """Render the calibration views of ``cell`` into a session (``recorded_in: sim``), with the sim's truth
    kept apart for scoring. The world is built from ``truth_cell`` (default: ``cell``), so a cell whose
    declared bases are off is recorded where the arms really are. ``on_frame`` gets every frame rendered,
    with what it was taken for ('board', 'plate <arm>')."""
    s = settings or SimCalibrationSettings()
    name = eye_in_hand_camera(cell, camera)
    rng = np.random.default_rng(s.seed)
    board, plate = Sheet(s.board.image(PRINT_PIXEL), PRINT_PIXEL), Sheet(s.plate.image(PRINT_PIXEL), PRINT_PIXEL)
    carriers = [a for a in cell.arms.values() if name not in a.cameras]  # each will carry the plate
    with SimWorld(truth_cell or cell, load_device_model(s.device, pack), seed=s.seed,
                  settings=SimSettings(render_frames=False)) as world:
        stage = CalibrationStage(world, board, s.board_at,
                                 Plate(carriers[0].name, plate, PLATE_MOUNT) if carriers else None)
        recorder = ViewRecorder(stage, cell, name, s, rng, on_frame)
        views, intrinsics = recorder.board_views()
        for carrier in carriers:
            stage.carry_plate(carrier.name)
            views += recorder.plate_views(carrier.name)
        session = RecordedSession(cell.name, "sim", name, recorder.arm, intrinsics, s.board,
                                  _pose_matrix(stage.board_pose), s.plate if carriers else None, tuple(views),
                                  s.min_markers)
        truth = SimTruth({a: _pose_matrix(stage.true_base(a)) for a in cell.arms},
                         _pose_matrix(stage.true_hand_eye(name)), _pose_matrix(PLATE_MOUNT))
    return session, truth


def calibrate_in_sim(cell: Cell, pack: Pack, settings: SimCalibrationSettings | None = None, *,
                     camera: str | None = None, truth_cell: Cell | None = None,
                     report: Callable[[str], None] = lambda _: None,
                     on_frame: FrameSink | None = None) -> CellCalibration:
    """Calibrate ``cell`` in the sim: record its views (:func:`record_in_sim`), solve them as a recorded
    session is solved, and score the result against the sim's truth (``truth_error``)."""
    session, truth = record_in_sim(cell, pack, settings, camera=camera, truth_cell=truth_cell, on_frame=on_frame)
    return solve_scored(session, truth, report)


def solve_scored(session: RecordedSession, truth: SimTruth,
                 report: Callable[[str], None] = lambda _: None) -> CellCalibration:
    """Solve a session the sim recorded, then score the result against the sim's truth (``truth_error``)."""
    result = solve_session(session, report)
    return replace(result, truth_error=truth.errors(result))
