"""State, not only presence, on the kinematic executor: what holds a part comes from the device
model's relations (what threads into what, what mates with what), an operation that carries no part
to a bin undoes a fastener in place (loosened, unplugged), the scan reports that state and the loop
does not re-open it; a part re-opened again and again stops the run with the reason."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from engine.cell.loader import load_cell
from engine.pack.loader import load_pack
from engine.pack.model import Pack
from executors.kinematic.device import Fastening, KinematicDevice
from sim.ground_truth import ground_truth_scene
from sim.model import DeviceModel, load_device_model
from tests.conftest import REPO, egrap


@pytest.fixture(scope="module")
def laptop() -> Pack:
    return load_pack("laptop_14")


@pytest.fixture(scope="module")
def ultrabook(laptop: Pack) -> DeviceModel:
    return load_device_model("ultrabook_14", laptop)


def _device(laptop: Pack, model: DeviceModel) -> KinematicDevice:
    parts = ground_truth_scene(model, laptop, load_cell("laptop_cell")).instances
    return KinematicDevice(laptop, parts, frozenset({"fastener"}), Fastening.of_model(model))


def test_a_screw_holds_what_it_threads_into_not_whatever_lies_under_it(laptop: Pack, ultrabook: DeviceModel) -> None:
    device = _device(laptop, ultrabook)
    battery, board = device.parts["battery"], device.parts["mainboard"]
    assert battery.footprint.distance_outside(device.parts["cover_screw_1"].xy) <= 1e-9  # above it, on its edge
    # its screws and its plug in the board's socket, not the cover's screws above it
    assert device.holding(battery, 0.0) == ["battery_connector", "battery_screw_1", "battery_screw_2"]
    # the heat sink's captive screws thread into the board; the plugs mate with it
    assert device.holding(board, 0.0) == sorted(["battery_connector", "fan_connector", *(
        f"board_screw_{n}" for n in range(1, 5)), *(f"heatsink_screw_{c}" for c in "abcd")])


def test_loosened_and_unplugged_parts_stay_hold_nothing_and_leave_with_their_host(laptop: Pack,
                                                                                  ultrabook: DeviceModel) -> None:
    device = _device(laptop, ultrabook)
    heatsink, board = device.parts["heatsink"], device.parts["mainboard"]
    assert device.undo("heatsink_screw_a", ["approach", "seat", "retract"], 1.0) is None  # no rotate: still tight
    for n, screw in enumerate(f"heatsink_screw_{c}" for c in "abcd"):
        assert device.undo(screw, ["approach", "seat", "rotate", "retract"], 10.0 + n) == "loosened"
    assert device.undo("battery_connector", ["grasp", "pull", "release"], 20.0) == "unplugged"
    assert device.holding(heatsink, 5.0) == sorted(f"heatsink_screw_{c}" for c in "abcd")  # before the turns
    assert device.holding(heatsink, 20.0) == []
    assert "battery_connector" not in device.holding(board, 20.0)
    assert device.state_at("heatsink_screw_a", 20.0) == "loosened" and not device.gone_by("heatsink_screw_a", 20.0)
    # a captive screw cannot be carried off while its host is in the device
    assert device.holding(device.parts["heatsink_screw_a"], 20.0) == ["heatsink"]
    device.remove("heatsink", 30.0)
    assert all(device.gone_by(f"heatsink_screw_{c}", 30.0) for c in "abcd")
    assert not device.gone_by("battery_connector", 30.0)
    device.remove("battery", 40.0)
    assert device.gone_by("battery_connector", 40.0)  # the plug rides its cable out


def test_the_laptop_is_taken_apart_on_the_kinematic_executor_its_plugs_never_reopened(tmp_path: Path) -> None:
    folder = tmp_path / "run"
    result = egrap("teardown", "--pack", "laptop_14", "--executor", "kinematic", "--seed", "4",
                   "--run-dir", str(folder), "--no-live")
    assert result.returncode == 0, result.stdout + result.stderr
    assert "teardown: pack laptop_14, device ultrabook_14, seed 4, executor kinematic" in result.stderr
    assert "result          complete" in result.stdout and "re-opened       0" in result.stdout
    report = json.loads((folder / "report.json").read_text())
    assert report["config"]["cell"] == "laptop_cell"  # the cell the pack names
    assert report["verdict"]["passed"] and report["verdict"]["parts_left"] == []
    assert report["verdict"]["device_parts"] == 33 and report["audit"].startswith("passed")
    assert report["reopened"] == []


def _pack_copy(tmp_path: Path, edit: dict[str, str]) -> Path:
    """laptop_14 copied to ``tmp_path`` with text replaced in its pack.yaml, its model beside it."""
    folder = tmp_path / "laptop_14"
    shutil.copytree(REPO / "device_packs" / "laptop_14", folder)
    pack_file = folder / "pack.yaml"
    text = pack_file.read_text()
    for old, new in edit.items():
        assert old in text
        text = text.replace(old, new)
    pack_file.write_text(text)
    return folder


def test_a_part_reopened_again_and_again_stops_the_run_with_the_reason(tmp_path: Path) -> None:
    # a keyboard whose chain only pries it (nothing takes it out), with tries to spare: seen again each time
    tries = "offsets: [[0, 0.02, 0], [0, -0.02, 0], [0.02, 0, 0], [-0.02, 0, 0], [0, 0.01, 0]]"
    pack = _pack_copy(tmp_path, {"    actions: [pry_keyboard, take_cover, drop_cover]": "    actions: [pry_keyboard]",
                                 "retry: {tries: 2, on: [resistance_stop], offsets: [[0, 0.02, 0]]}":
                                 f"retry: {{tries: 6, on: [resistance_stop], {tries}}}"})
    result = egrap("teardown", "--pack", str(pack), "--executor", "kinematic", "--seed", "1",
                   "--run-dir", str(tmp_path / "run"), "--no-live")
    assert result.returncode == 1, result.stdout + result.stderr
    assert "Traceback" not in result.stderr
    assert ("the run stopped: keyboard: keyboard (keyboard) re-opened 4 times: still in the device after its "
            "removal was reported; its chain (pry_keyboard) neither takes it out") in result.stdout
    assert "result          incomplete" in result.stdout
