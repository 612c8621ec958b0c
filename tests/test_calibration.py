"""Calibration (docs/calibration.md): the ArUco board rendered in the sim, hand-eye and arm bases against
the sim's truth, the calibration file and a cell that refers to it, and every refusal."""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from egrap.calibration_document import write_calibration
from egrap.calibration_session import CellCalibration
from egrap.perception.calibration import (
    BoardView,
    CalibrationError,
    Camera,
    board_pose,
    detect_markers,
    eye_in_hand,
    pose_difference,
)
from egrap.sim_calibration import PRINT_PIXEL, TABLE_BOARD, SimCalibrationSettings, ViewRecorder, calibrate_in_sim
from engine.cell.loader import load_cell
from engine.cell.model import Cell
from engine.errors import InvalidInputError
from engine.pack.model import Pack
from sim.calibration_stage import CalibrationStage
from sim.markers import Sheet
from sim.model import load_device_model
from sim.testbed import SimWorld
from sim.world import SimSettings
from tests.conftest import REPO, egrap

PAPER_CELL = REPO / "device_packs" / "cells" / "paper_testbed.yaml"
TARGET_M, TARGET_DEG = 0.001, 0.5  # issue 8: calibration error against the sim's truth


def _shifted(cell: Cell, by: dict[str, tuple[float, float]]) -> Cell:
    """``cell`` with arm bases moved in x, y: where the arms 'really' stand, unlike the cell file says."""
    arms = {name: dataclasses.replace(arm, base=(arm.base[0] + by.get(name, (0, 0))[0],
                                                 arm.base[1] + by.get(name, (0, 0))[1], arm.base[2]))
            for name, arm in cell.arms.items()}
    return dataclasses.replace(cell, arms=arms)


def _base_truth(cell: Cell, arm: str) -> np.ndarray:
    """An arm base as the sim stands it: at the cell's base, turned about z to face the holder."""
    base = np.asarray(cell.arms[arm].base)
    yaw = math.atan2(cell.holder[1] - base[1], cell.holder[0] - base[0])
    out = np.eye(4)
    out[:3, :3] = [[math.cos(yaw), -math.sin(yaw), 0.0], [math.sin(yaw), math.cos(yaw), 0.0], [0.0, 0.0, 1.0]]
    out[:3, 3] = base
    return out


# the RGB-D camera's mount on the screwdriver (docs/sim.md): 45 mm off the axis, 50 mm down the tool,
# looking 30 degrees ahead of the tool axis; OpenCV axes, in the flange frame
HAND_EYE_TRUTH = np.array([[1, 0, 0, 0], [0, math.cos(math.radians(30)), -math.sin(math.radians(30)), -0.045],
                           [0, math.sin(math.radians(30)), math.cos(math.radians(30)), 0.05], [0, 0, 0, 1]])
OFF = {"tooling": (0.012, -0.008), "manipulation": (-0.01, 0.015)}


@pytest.fixture(scope="module")
def calibrated(hdd_pack: Pack) -> tuple[CellCalibration, Cell]:
    truth = _shifted(load_cell(), OFF)
    return calibrate_in_sim(load_cell(), hdd_pack, SimCalibrationSettings(), truth_cell=truth), truth


def test_the_board_on_the_bench_is_detected_where_it_lies(hdd_pack: Pack) -> None:
    board = Sheet(TABLE_BOARD.image(PRINT_PIXEL), PRINT_PIXEL)
    cell = load_cell()
    with SimWorld(cell, load_device_model("seagate", hdd_pack), settings=SimSettings(render_frames=False)) as world:
        stage = CalibrationStage(world, board, (0.0, -0.13, 0.0))
        world.move_tool("tooling", (0.0, -0.33, 0.25))
        frame = stage.render("rgbd_camera")
    assert sorted(detect_markers(frame.rgb, TABLE_BOARD)) == list(range(12))
    view = board_pose(frame.rgb, TABLE_BOARD, Camera(frame.intrinsics, np.zeros(5), 640, 480))
    assert view is not None and view.markers == 12
    world_from_board = np.eye(4)
    world_from_board[:3, 3] = (0.0, -0.13, cell.holder[2] - 0.02 + 0.0005)  # on the bench, 20 mm below the holder
    metres, degrees = pose_difference(frame.camera_to_world @ view.camera_from_board, world_from_board)
    assert metres < 0.003 and degrees < 0.5, (metres, degrees)  # one view; the calibration uses many


@pytest.mark.slow
def test_the_camera_arm_and_its_hand_eye_are_within_the_targets(calibrated: tuple[CellCalibration, Cell]) -> None:
    result, truth = calibrated
    base = pose_difference(result.world_from_base("tooling"), _base_truth(truth, "tooling"))
    hand_eye = pose_difference(result.camera.solution.flange_from_camera, HAND_EYE_TRUTH)
    assert base[0] <= TARGET_M and base[1] <= TARGET_DEG, base
    assert hand_eye[0] <= TARGET_M and hand_eye[1] <= TARGET_DEG, hand_eye
    # the cell said otherwise: the calibration found where the arm stands, not where the file put it
    assert math.dist(result.world_from_base("tooling")[:3, 3], load_cell().arms["tooling"].base) > 0.01


@pytest.mark.slow
def test_the_plate_carrying_arm_is_brought_into_the_same_frame(calibrated: tuple[CellCalibration, Cell]) -> None:
    result, truth = calibrated
    metres, degrees = pose_difference(result.world_from_base("manipulation"), _base_truth(truth, "manipulation"))
    assert metres <= TARGET_M and degrees <= TARGET_DEG, (metres, degrees)


@pytest.mark.slow
def test_the_calibration_file_sets_the_bases_of_a_cell_that_refers_to_it(
        calibrated: tuple[CellCalibration, Cell], tmp_path: Path) -> None:
    result, truth = calibrated
    write_calibration(tmp_path / "calibration.yaml", result)
    text = PAPER_CELL.read_text().replace("egrap_cell: 1\n", "egrap_cell: 1\ncalibration: calibration.yaml\n")
    (tmp_path / "cell.yaml").write_text(text)
    cell = load_cell(tmp_path / "cell.yaml")
    assert cell.calibration is not None and cell.calibration.endswith("calibration.yaml")
    for arm in ("tooling", "manipulation"):
        assert math.dist(cell.arms[arm].base, truth.arms[arm].base) < 0.003
        assert math.dist(cell.arms[arm].base, load_cell().arms[arm].base) > 0.01
    assert cell.arms["tooling"].home == load_cell().arms["tooling"].home  # nothing else changes


@pytest.mark.slow
def test_egrap_calibrate_writes_a_file_whose_poses_a_cell_takes(tmp_path: Path) -> None:
    out = tmp_path / "calibration.yaml"
    result = egrap("calibrate", "--out", str(out), "--views", "4", "--plate-views", "4")
    assert result.returncode == 0, result.stderr
    assert "(simulated)" in result.stdout
    data = yaml.safe_load(out.read_text())
    assert data["egrap_calibration"] == 1 and data["source"] == "simulated"
    assert set(data["arms"]) == {"tooling", "manipulation"} and data["camera"]["name"] == "rgbd_camera"
    text = PAPER_CELL.read_text().replace("base: [0.0, -0.45, 0.0]", "base: [0.05, -0.40, 0.0]")
    (tmp_path / "cell.yaml").write_text(text.replace("egrap_cell: 1\n", "egrap_cell: 1\ncalibration: "
                                                                          "calibration.yaml\n"))
    assert load_cell(tmp_path / "cell.yaml").arms["tooling"].base == tuple(data["arms"]["tooling"]["base"]["position"])


def test_a_board_out_of_reach_is_refused(hdd_pack: Pack) -> None:
    settings = SimCalibrationSettings(views=3, board_at=(1.5, 1.5, 0.0))
    with pytest.raises(CalibrationError, match=r"arm 'tooling' could reach none of the 18 poses aimed at the "
                                               r"board at \(1.500, 1.500, "):
        calibrate_in_sim(load_cell(), hdd_pack, settings)


@pytest.mark.slow
def test_a_board_whose_markers_are_not_seen_is_refused(hdd_pack: Pack) -> None:
    """The camera looks at the printed board, but the board it is told to find has other ids."""
    printed = Sheet(TABLE_BOARD.image(PRINT_PIXEL), PRINT_PIXEL)
    expected = dataclasses.replace(TABLE_BOARD, first_id=40)
    settings = SimCalibrationSettings(views=1, board=expected)
    model = load_device_model("seagate", hdd_pack)
    with SimWorld(load_cell(), model, settings=SimSettings(render_frames=False)) as world:
        stage = CalibrationStage(world, printed, settings.board_at)
        recorder = ViewRecorder(stage, load_cell(), "rgbd_camera", settings, np.random.default_rng(0))
        with pytest.raises(CalibrationError, match=r"camera 'rgbd_camera' saw no marker of the board "
                                                   r"\(DICT_5X5_100, ids 40..51\) in any of its frames"):
            recorder.board_views()


def _turn(axis: tuple[float, float, float], degrees: float, at: tuple[float, float, float]) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = cv2.Rodrigues(np.radians(degrees) * np.asarray(axis, dtype=float))[0]
    out[:3, 3] = at
    return out


def test_too_few_or_too_alike_poses_are_refused() -> None:
    camera = Camera(np.eye(3), np.zeros(5), 640, 480)
    view = BoardView(np.eye(4), 12, 0.1, np.zeros((4, 3)), np.zeros((4, 2)))
    with pytest.raises(CalibrationError, match="2 usable pose"):
        eye_in_hand([np.eye(4), _turn((1, 0, 0), 20, (0, 0, 0))], [view] * 2, camera, np.eye(4))
    about_z = [_turn((0, 0, 1), a, (0.1 * i, 0, 0)) for i, a in enumerate((0, 15, 30, 45))]
    with pytest.raises(CalibrationError, match="about one axis only"):
        eye_in_hand(about_z, [view] * 4, camera, np.eye(4))


# --- a bad calibration file, refused with its location -----------------------------------------
def _cell_with(tmp_path: Path, calibration: dict | None, reference: str = "cal.yaml") -> Path:
    if calibration is not None:
        (tmp_path / "cal.yaml").write_text(yaml.safe_dump(calibration, sort_keys=False))
    cell = tmp_path / "cell.yaml"
    cell.write_text(PAPER_CELL.read_text().replace("egrap_cell: 1\n", f"egrap_cell: 1\ncalibration: {reference}\n"))
    return cell


def _good(calibrated: tuple[CellCalibration, Cell], tmp_path: Path) -> dict:
    write_calibration(tmp_path / "written.yaml", calibrated[0])
    return yaml.safe_load((tmp_path / "written.yaml").read_text())


def _problems(cell: Path) -> str:
    with pytest.raises(InvalidInputError) as raised:
        load_cell(cell)
    return str(raised.value)


def test_a_missing_calibration_file_is_located_in_the_cell(tmp_path: Path) -> None:
    message = _problems(_cell_with(tmp_path, None, "nowhere.yaml"))
    assert "cell.yaml:9:14: calibration: calibration file 'nowhere.yaml' not found" in message
    assert "egrap calibrate" in message


@pytest.mark.slow
def test_a_wrong_version_is_refused(calibrated: tuple[CellCalibration, Cell], tmp_path: Path) -> None:
    data = _good(calibrated, tmp_path)
    data["egrap_calibration"] = 7
    message = _problems(_cell_with(tmp_path, data))
    assert "cal.yaml:1:20: egrap_calibration: unsupported version 7; this eGRAP reads version 1" in message


@pytest.mark.slow
def test_an_arm_the_cell_lacks_and_an_arm_left_out_are_refused(
        calibrated: tuple[CellCalibration, Cell], tmp_path: Path) -> None:
    data = _good(calibrated, tmp_path)
    data["arms"]["third"] = data["arms"].pop("manipulation")
    message = _problems(_cell_with(tmp_path, data))
    assert "arms.third: cell 'paper_testbed' has no arm 'third' (its arms: tooling, manipulation)" in message
    assert "has no base for arm(s) manipulation; every arm must be calibrated" in message


@pytest.mark.slow
def test_a_tilted_base_or_another_cell_is_refused(calibrated: tuple[CellCalibration, Cell], tmp_path: Path) -> None:
    data = _good(calibrated, tmp_path)
    data["arms"]["tooling"]["base"]["rpy_deg"][1] = 3.0
    data["cell"] = "laptop_cell"
    message = _problems(_cell_with(tmp_path, data))
    assert "arms.tooling.base.rpy_deg: the base of arm 'tooling' is tilted 3.00 deg from level" in message
    assert "cell: this calibration is for cell 'laptop_cell', not 'paper_testbed'" in message


def test_calibrate_refuses_a_folder_for_its_file_and_nothing_to_write(tmp_path: Path) -> None:
    assert egrap("calibrate", "--out", str(tmp_path)).returncode == 2
    refused = egrap("calibrate")
    assert refused.returncode == 2 and "give --out" in refused.stderr
