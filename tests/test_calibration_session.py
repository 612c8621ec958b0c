"""Calibration sessions (docs/calibration.md): the sim's views saved as a session folder and solved from it
with the numbers of the in-sim calibration, the file saying the views were recorded in the sim, and
every hostile session refused at its place in session.yaml."""
from __future__ import annotations

import re
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pytest
import yaml

from egrap.calibration_document import write_calibration
from egrap.calibration_session import (
    SESSION,
    CellCalibration,
    RecordedSession,
    load_session,
    solve_session,
    write_session,
)
from egrap.perception.calibration import pose_difference
from egrap.sim_calibration import SimCalibrationSettings, SimTruth, record_in_sim
from engine.cell.loader import load_cell
from engine.errors import InvalidInputError, UsageError
from engine.pack.documents import load_checked
from engine.pack.model import Pack
from tests.conftest import REPO, egrap

TARGET_M, TARGET_DEG = 0.001, 0.5   # issue 8: calibration error against the sim's truth
FEW = SimCalibrationSettings(views=6, plate_views=6)  # few views that solve within the targets (the xArm5 leans
# its camera only towards or away from its base: four board views were enough for a 6-DoF arm, not for it)
SAME = 1e-9                         # a folder's solve against the in-memory one, per matrix entry: float noise


pytestmark = pytest.mark.slow  # most of these read the session the module records in the sim (seconds)

@pytest.fixture(scope="module")
def recorded(hdd_pack: Pack, tmp_path_factory: pytest.TempPathFactory
             ) -> tuple[RecordedSession, SimTruth, CellCalibration, Path]:
    session, truth = record_in_sim(load_cell(), hdd_pack, FEW)
    folder = tmp_path_factory.mktemp("sessions") / "sim_session"
    write_session(folder, session)
    return session, truth, solve_session(session), folder


def _transforms(result: CellCalibration) -> dict[str, np.ndarray]:
    out = {f"base {arm}": result.world_from_base(arm) for arm in ("tooling", "manipulation")}
    out["hand-eye"] = result.camera.solution.flange_from_camera
    out["plate mount"] = result.plates["manipulation"].flange_from_plate
    return out


def test_a_saved_sim_session_solves_to_the_in_sim_numbers_and_the_truth(
        recorded: tuple[RecordedSession, SimTruth, CellCalibration, Path]) -> None:
    session, truth, in_sim, folder = recorded
    from_folder = solve_session(load_session(folder, load_cell()))
    for name, pose in _transforms(from_folder).items():
        assert np.abs(pose - _transforms(in_sim)[name]).max() <= SAME, name
    assert from_folder.camera.rms_px == pytest.approx(in_sim.camera.rms_px, abs=1e-9)
    for name, (metres, degrees) in truth.errors(from_folder).items():
        if not name.startswith("plate mount"):
            assert metres <= TARGET_M and degrees <= TARGET_DEG, (name, metres, degrees)
    assert from_folder.source == "simulated" and from_folder.recorded_in == "sim"
    assert len(session.views) == 12 and sorted(p.name for p in (folder / "views").iterdir())[0] == \
        "00_board_tooling.png"


def test_the_file_of_a_sim_session_says_it_was_recorded_in_the_sim(
        recorded: tuple[RecordedSession, SimTruth, CellCalibration, Path], tmp_path: Path) -> None:
    folder = recorded[3]
    out = tmp_path / "calibration.yaml"
    result = egrap("calibrate", "--session", str(folder), "--out", str(out))
    assert result.returncode == 0, result.stderr
    data = yaml.safe_load(out.read_text())
    assert data["source"] == "simulated" and data["recorded_in"] == "sim" and data["session"].endswith("sim_session")
    assert "truth_error" not in data  # the solve of a folder never sees the sim's truth
    assert "(simulated)" in result.stdout and "measured" not in result.stdout
    # a real session's is measured; a hand-edited file claiming measured numbers from the sim is refused
    real = solve_session(load_session(_edited(folder, tmp_path, lambda d: d.update(recorded_in="real")), load_cell()))
    assert real.source == "measured"
    write_calibration(tmp_path / "real.yaml", real)
    assert yaml.safe_load((tmp_path / "real.yaml").read_text())["source"] == "measured"
    claimed = (tmp_path / "real.yaml").read_text().replace("recorded_in: real", "recorded_in: sim")
    (tmp_path / "claimed.yaml").write_text(claimed)
    cell = tmp_path / "cell.yaml"
    cell.write_text((REPO / "device_packs/cells/paper_testbed.yaml").read_text().replace(
        "egrap_cell: 1\n", "egrap_cell: 1\ncalibration: claimed.yaml\n"))
    with pytest.raises(InvalidInputError, match=r"claimed.yaml:\d+:\d+: source: must be 'simulated'; got 'measured'"):
        load_cell(cell)


def test_egrap_calibrate_saves_the_sims_views_as_a_session_whole(tmp_path: Path) -> None:
    folder = tmp_path / "session"
    result = egrap("calibrate", "--sim", "--save-session", str(folder), "--views", "3", "--plate-views", "3")
    assert result.returncode == 0, result.stderr
    assert "wrote session" in result.stdout and (folder / "session.yaml").is_file()
    assert len(list((folder / "views").glob("*.png"))) == 6
    assert [p.name for p in tmp_path.iterdir()] == ["session"]  # no temporary folder left beside it
    again = egrap("calibrate", "--save-session", str(folder), "--views", "3", "--plate-views", "3")
    assert again.returncode == 2 and f"--save-session {folder}: is not empty" in again.stderr  # before rendering
    mixed = egrap("calibrate", "--session", str(folder), "--out", str(tmp_path / "c.yaml"), "--seed", "2")
    assert mixed.returncode == 2 and "--seed: for the sim only" in mixed.stderr


# --- hostile sessions ---------------------------------------------------------------------------
def _edited(folder: Path, tmp_path: Path, edit: Callable[[dict[str, Any]], object]) -> Path:
    """A copy of the session ``folder`` whose session.yaml ``edit`` changed."""
    copy = tmp_path / "edited"
    shutil.rmtree(copy, ignore_errors=True)
    shutil.copytree(folder, copy)
    data = yaml.safe_load((copy / "session.yaml").read_text())
    edit(data)
    (copy / "session.yaml").write_text(yaml.safe_dump(data, sort_keys=False, width=120, default_flow_style=None))
    return copy


def _refusal(folder: Path) -> str:
    with pytest.raises(InvalidInputError) as raised:
        solve_session(load_session(folder, load_cell()))
    return str(raised.value)


def _line_of(folder: Path, text: str, nth: int = 0) -> int:
    lines = [i + 1 for i, line in enumerate((folder / "session.yaml").read_text().splitlines()) if text in line]
    return lines[nth]


def test_a_missing_image_is_located_at_its_view(recorded: tuple[Any, ...], tmp_path: Path) -> None:
    folder = _edited(recorded[3], tmp_path, lambda d: d["views"][2].update(image="views/gone.png"))
    message = _refusal(folder)
    assert re.search(rf"session.yaml:{_line_of(folder, 'views/gone.png')}:\d+: views\[2\].image: image "
                     r"'views/gone.png' not found \(looked for .*edited/views/gone.png\)", message), message


def test_a_view_whose_board_is_not_seen_is_refused(recorded: tuple[Any, ...], tmp_path: Path) -> None:
    folder = _edited(recorded[3], tmp_path, lambda d: None)
    cv2.imwrite(str(folder / "views/01_board_tooling.png"), np.full((480, 640, 3), 128, np.uint8))
    message = _refusal(folder)
    assert "views[1].image: image views/01_board_tooling.png: the board is not seen (fewer than 4 of its markers " \
           "DICT_5X5_100 ids 0..11 found)" in message, message


def test_an_image_of_another_size_or_not_an_image_is_refused(recorded: tuple[Any, ...], tmp_path: Path) -> None:
    folder = _edited(recorded[3], tmp_path, lambda d: None)
    cv2.imwrite(str(folder / "views/00_board_tooling.png"), np.zeros((240, 320, 3), np.uint8))
    (folder / "views/06_plate_manipulation.png").write_bytes(b"not a png")
    message = _refusal(folder)
    assert "views[0].image: image 'views/00_board_tooling.png' is 320 x 240 px; the camera's images are " \
           "640 x 480" in message
    assert "views[6].image: image 'views/06_plate_manipulation.png' could not be read as an image" in message


def test_an_unknown_arm_and_a_view_of_the_wrong_kind_are_refused(recorded: tuple[Any, ...], tmp_path: Path) -> None:
    def edit(d: dict[str, Any]) -> None:
        d["views"][0]["arm"] = "toolng"
        d["views"][1]["arm"] = "manipulation"      # a board view by the arm without the camera
        del d["views"][7]["camera_flange"]           # a plate view without the camera's pose
    message = _refusal(_edited(recorded[3], tmp_path, edit))
    assert "views[0].arm: cell 'paper_testbed' has no arm 'toolng' (its arms: tooling, manipulation); did you " \
           "mean 'tooling'?" in message, message
    assert "views[1].arm: a board view is taken by the camera's arm 'tooling', not 'manipulation'" in message
    assert "views[7]: a plate view needs 'camera_flange'" in message


@pytest.mark.parametrize("pose, expected", [
    ({"position": [0.1, 0.2, 0.3], "quaternion_xyzw": [0.0, 0.0, 0.5, 0.5]},
     r"views\[3\].flange.quaternion_xyzw: not a unit quaternion \(norm 0.7071\)"),
    ({"position": [0.1, 0.2, 0.3]}, r"views\[3\].flange: missing 'quaternion_xyzw'"),
    ({"matrix": [[1, 0, 0, 0.1], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 1, 1]]},
     r"views\[3\].flange.matrix\[3\]: the last row of a pose matrix must be \[0, 0, 0, 1\]"),
    ({"matrix": [[2, 0, 0, 0.1], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]},
     r"views\[3\].flange.matrix: the upper 3x3 is not a rotation"),
    ({"position": [0.1, 0.2], "quaternion_xyzw": [0, 0, 0, 1]},
     r"views\[3\].flange.position: needs at least 3 items; has 2"),
    ({"position": [0.1, 0.2, 0.3], "quaternion": [0, 0, 0, 1]},
     r"views\[3\].flange.quaternion: unknown key 'quaternion'; did you mean 'quaternion_xyzw'\?"),
])
def test_a_malformed_flange_pose_is_refused(recorded: tuple[Any, ...], tmp_path: Path, pose: dict[str, Any],
                                            expected: str) -> None:
    folder = _edited(recorded[3], tmp_path, lambda d: d["views"][3].update(flange=pose))
    assert re.search(r"edited/session.yaml:\d+:\d+: " + expected, _refusal(folder)), _refusal(folder)


def test_a_4x4_flange_pose_reads_like_its_quaternion(recorded: tuple[Any, ...], tmp_path: Path) -> None:
    session = recorded[0]

    def as_matrix(d: dict[str, Any]) -> None:
        for view, entry in zip(session.views, d["views"], strict=True):
            entry["flange"] = {"matrix": [[float(v) for v in row] for row in view.flange]}
    solved = solve_session(load_session(_edited(recorded[3], tmp_path, as_matrix), load_cell()))
    assert pose_difference(solved.world_from_base("tooling"), recorded[2].world_from_base("tooling"))[0] < 1e-9


def test_too_few_views_and_turns_about_one_axis_are_refused(recorded: tuple[Any, ...], tmp_path: Path) -> None:
    few = _edited(recorded[3], tmp_path, lambda d: d.update(views=d["views"][4:]))
    assert "views: arm 'tooling' has 2 board view(s); its calibration needs at least 3" in _refusal(few)

    def same_turn(d: dict[str, Any]) -> None:
        for entry in d["views"][:6]:
            entry["flange"]["quaternion_xyzw"] = d["views"][0]["flange"]["quaternion_xyzw"]
    message = _refusal(_edited(recorded[3], tmp_path, same_turn))
    assert re.search(r"session.yaml:\d+:\d+: views\[0\]: camera 'rgbd_camera' on arm 'tooling' "
                     r"\(views 0, 1, 2, 3, 4, 5\): the poses turn the tool about one axis only", message), message


def test_a_session_of_another_cell_a_stray_camera_and_a_bad_kind_are_refused(
        recorded: tuple[Any, ...], tmp_path: Path) -> None:
    def edit(d: dict[str, Any]) -> None:
        d["cell"] = "laptop_cell"
        d["camera"]["name"] = "rgbd_camra"
    message = _refusal(_edited(recorded[3], tmp_path, edit))
    assert "cell: this session was recorded on cell 'laptop_cell', not 'paper_testbed'" in message
    assert "camera.name: camera 'rgbd_camra' is not on an arm of cell 'paper_testbed'" in message
    too_many = _refusal(_edited(recorded[3], tmp_path, lambda d: d.update(min_markers=13)))
    assert "min_markers: a board view cannot show 13 markers: the board has 12; give at most 12" in too_many
    bad_kind = _edited(recorded[3], tmp_path, lambda d: d["views"][0].update(kind="bord"))
    assert "views[0].kind: must be one of 'board', 'plate'; got 'bord'; did you mean 'board'?" in _refusal(bad_kind)


@pytest.mark.parametrize("intrinsics", [{"fx": 1e-300}, {"fy": 1e300}])
def test_intrinsics_that_make_the_calibration_singular_are_refused_at_the_camera(
        recorded: tuple[Any, ...], tmp_path: Path, intrinsics: dict[str, float]) -> None:
    folder = _edited(recorded[3], tmp_path, lambda d: d["camera"].update(intrinsics))
    message = _refusal(folder)
    assert re.search(r"session.yaml:\d+:\d+: camera: these intrinsics make the camera "
                     r"matrix singular \(condition number [\d.e+]+, above 1e\+12\)", message), message


def test_a_folder_without_a_session_is_refused(tmp_path: Path) -> None:
    with pytest.raises(UsageError, match=r"has no session\.yaml"):
        load_session(tmp_path, load_cell())
    result = egrap("calibrate", "--session", str(tmp_path / "nowhere"), "--out", str(tmp_path / "c.yaml"))
    assert result.returncode == 2 and "session folder" in result.stderr and "not found" in result.stderr


def test_the_session_in_the_docs_reads_against_the_schema(tmp_path: Path) -> None:
    text = (REPO / "docs" / "calibration.md").read_text()
    start = text.index("egrap_calibration_session: 1")
    (tmp_path / "session.yaml").write_text(text[start:text.index("```", start)])
    document = load_checked(tmp_path / "session.yaml", SESSION)
    assert [v["kind"] for v in document.data["views"]] == ["board", "plate"]
