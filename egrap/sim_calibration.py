"""Calibrating the simulated cell: the board rendered on the bench, a plate on each other arm.

The views are planned with the sim's nominal camera mount (as an operator aims a camera roughly);
the calibration itself sees only the rendered images and the flange poses the arms report. The
sim's truth scores the result afterwards; every figure is simulated.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from egrap.perception.calibration import (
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
    pose_difference,
)
from engine.cell import Cell
from engine.pack_model import Pack
from sim.calibration_stage import CalibrationStage, Plate
from sim.cameras import Frame
from sim.markers import Sheet
from sim.model import load_device_model
from sim.poses import Pose, frame_looking, matrix, quaternion
from sim.world import SimSettings, SimWorld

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
    min_markers: int = 4      # board markers a view must show to count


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
    source: str                              # "simulated" or "measured"
    board: MarkerBoard
    world_from_board: np.ndarray
    plate: MarkerBoard
    camera: CameraCalibration
    plates: dict[str, CarriedPlate]
    truth_error: dict[str, tuple[float, float]] = field(default_factory=dict)  # (m, deg), simulated only

    def world_from_base(self, arm: str) -> np.ndarray:
        if arm == self.camera.arm:
            return self.camera.solution.world_from_base
        return self.plates[arm].world_from_base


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


class CalibrationSession:
    """One calibration run on a stage: the eye-in-hand views of the board, then each arm's plate."""

    def __init__(self, stage: CalibrationStage, cell: Cell, camera: str, settings: SimCalibrationSettings,
                 rng: np.random.Generator, on_frame: FrameSink | None = None):
        self.stage, self.cell, self.camera, self.settings, self.rng = stage, cell, camera, settings, rng
        self.on_frame = on_frame or (lambda what, frame: None)
        self.spec = stage.world.cameras[camera]
        self.arm = self.spec.arm
        mount = stage.true_hand_eye(camera)  # the nominal mount: aims the views only
        self.nominal = _pose_matrix(mount)

    def aim(self, eye: np.ndarray, rotation: np.ndarray) -> bool:
        """Move the camera's arm so that the camera sits at ``eye`` turned to ``rotation`` (nominally)."""
        tool = rotation @ self.nominal[:3, :3].T
        flange = eye - tool @ self.nominal[:3, 3]
        return self.stage.move(self.arm, _tip_for(tool, flange, self.cell.arms[self.arm].tool.length), tool)

    def board_views(self) -> tuple[list[np.ndarray], list[BoardView], Camera]:
        s = self.settings
        centre = _pose_matrix(self.stage.board_pose)[:3, 3]
        flanges: list[np.ndarray] = []
        views: list[BoardView] = []
        camera: Camera | None = None
        for _ in range(6 * s.views):
            if len(views) == s.views:
                break
            polar, azimuth = np.radians(self.rng.uniform(5, 35)), self.rng.uniform(-np.pi, 0.0)
            distance = self.rng.uniform(0.24, 0.34)
            eye = centre + distance * np.array([np.sin(polar) * np.cos(azimuth), np.sin(polar) * np.sin(azimuth),
                                                np.cos(polar)])
            if not self.aim(eye, _looking(eye, centre, self.rng.uniform(-0.6, 0.6))):
                continue
            frame = self.stage.render(self.camera)
            self.on_frame("board", frame)
            camera = _camera(frame)
            view = board_pose(frame.rgb, s.board, camera, s.min_markers)
            if view is not None:
                flanges.append(_pose_matrix(self.stage.flange_in_base(self.arm)))
                views.append(view)
        if camera is None:
            raise CalibrationError(f"arm '{self.arm}' could reach none of the {6 * s.views} poses aimed at the "
                                   f"board at {_where(centre)}: is the board within its reach?")
        if not views:
            raise CalibrationError(f"camera '{self.camera}' saw no marker of the board "
                                   f"({s.board.dictionary}, ids {s.board.ids.start}..{s.board.ids.stop - 1}) "
                                   f"in any of its frames")
        return flanges, views, camera

    def plate_views(self, arm: str, hand_eye: EyeInHand
                    ) -> tuple[list[np.ndarray], list[np.ndarray], list[BoardView], Camera]:
        """Poses of ``arm`` showing its plate to the calibrated camera (``hand_eye``), which moves between
        views, with the camera's pose in the world each time (its arm's chain)."""
        s = self.settings
        zone = np.asarray(self.cell.holder) + np.asarray(PLATE_ZONE)
        mount = _pose_matrix(self.stage.true_plate_mount())  # the nominal mount: aims the views only
        flanges: list[np.ndarray] = []
        watching: list[np.ndarray] = []
        views: list[BoardView] = []
        camera: Camera | None = None
        for _ in range(6 * s.plate_views):
            if len(views) == s.plate_views:
                break
            eye = zone + np.asarray(PLATE_CAMERA) + self.rng.uniform(-1, 1, 3) * np.asarray(PLATE_CAMERA_SPREAD)
            if not self.aim(eye, _looking(eye, zone + np.asarray(PLATE_AIM), self.rng.uniform(-0.3, 0.3))):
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
            camera = _camera(frame)
            plate = board_pose(frame.rgb, s.plate, camera, 2)
            if plate is not None:
                flanges.append(_pose_matrix(self.stage.flange_in_base(arm)))
                watching.append(inverse(hand_eye.world_from_base @ _pose_matrix(self.stage.flange_in_base(self.arm))
                                        @ hand_eye.flange_from_camera))
                views.append(plate)
        if camera is None:
            raise CalibrationError(f"arms '{self.arm}' and '{arm}' could reach none of the {6 * s.plate_views} "
                                   f"poses that show the plate near {_where(zone)}")
        if not views:
            raise CalibrationError(f"camera '{self.camera}' on arm '{self.arm}' never saw the plate on arm "
                                   f"'{arm}' ({s.plate.dictionary}, ids {s.plate.ids.start}..{s.plate.ids.stop - 1})")
        return flanges, watching, views, camera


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


def calibrate_in_sim(cell: Cell, pack: Pack, settings: SimCalibrationSettings | None = None, *,
                     camera: str | None = None, truth_cell: Cell | None = None,
                     report: Callable[[str], None] = lambda _: None,
                     on_frame: FrameSink | None = None) -> CellCalibration:
    """Calibrate ``cell`` in the sim: the world is built from ``truth_cell`` (default: ``cell``), so a
    cell whose declared bases are off is calibrated against where the arms really are. ``on_frame``
    gets every frame rendered, with what it was taken for ('board', 'plate <arm>')."""
    s = settings or SimCalibrationSettings()
    name = eye_in_hand_camera(cell, camera)
    rng = np.random.default_rng(s.seed)
    board, plate = Sheet(s.board.image(PRINT_PIXEL), PRINT_PIXEL), Sheet(s.plate.image(PRINT_PIXEL), PRINT_PIXEL)
    world_cell = truth_cell or cell
    carriers = [a for a in cell.arms.values() if name not in a.cameras]  # each will carry the plate
    with SimWorld(world_cell, load_device_model(s.device, pack), seed=s.seed,
                  settings=SimSettings(render_frames=False)) as world:
        stage = CalibrationStage(world, board, s.board_at,
                                 Plate(carriers[0].name, plate, PLATE_MOUNT) if carriers else None)
        session = CalibrationSession(stage, cell, name, s, rng, on_frame)
        flanges, views, intrinsics = session.board_views()
        world_from_board = _pose_matrix(stage.board_pose)
        solution = eye_in_hand(flanges, views, intrinsics, world_from_board,
                               f"camera '{name}' on arm '{session.arm}'")
        report(f"{name}: {len(views)} views of the board, hand-eye solved")
        plates = {}
        for carrier in carriers:
            stage.carry_plate(carrier.name)
            plate_flanges, watching, seen, plate_camera = session.plate_views(carrier.name, solution)
            plates[carrier.name] = carried_plate(plate_flanges, watching, seen, plate_camera,
                                                 f"plate on arm '{carrier.name}'")
            report(f"{carrier.name}: {len(seen)} views of its plate, base solved")
        result = CellCalibration(cell.name, "simulated", s.board, world_from_board, s.plate,
                                 CameraCalibration(name, session.arm, intrinsics, solution,
                                                   float(np.mean([v.rms_px for v in views]))), plates)
        truth = {f"base {a}": pose_difference(result.world_from_base(a), _pose_matrix(stage.true_base(a)))
                 for a in cell.arms}
        truth[f"hand-eye {name}"] = pose_difference(solution.flange_from_camera,
                                                    _pose_matrix(stage.true_hand_eye(name)))
        for arm, found in plates.items():
            truth[f"plate mount {arm}"] = pose_difference(found.flange_from_plate, _pose_matrix(PLATE_MOUNT))
    return replace(result, truth_error=truth)
