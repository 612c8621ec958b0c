"""The controller fields of a cell: read into typed fields, checked with located messages."""
from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from engine.cell.loader import load_cell
from engine.cell.model import IOPoint
from engine.errors import InvalidInputError

EXAMPLE = Path(__file__).resolve().parents[1] / "device_packs" / "cells" / "xarm_example.yaml"


def test_the_example_cell_reads_into_typed_fields() -> None:
    cell = load_cell("xarm_example")
    tooling = cell.arms["tooling"].controller
    assert tooling is not None and tooling.screwdriver is not None
    assert tooling.ip == "192.168.1.201" and tooling.base_yaw == 90
    assert tooling.tcp_offset == (0, 0, 0.14, 0, 0, 0) and tooling.payload_mass == 0.9
    assert tooling.screwdriver.run == IOPoint("tool", 0) and tooling.screwdriver.release == IOPoint("controller", 0)
    assert tooling.vacuum is None and tooling.force.source == "ft_sensor"
    manipulation = cell.arms["manipulation"].controller
    assert manipulation is not None and manipulation.vacuum is not None
    assert manipulation.vacuum.hardware_version == 1 and manipulation.force.amps_per_newton == 0.05
    assert cell.box is not None and cell.box.lo == (-0.45, -0.45, -0.20) and cell.watchdog == 30
    assert load_cell("paper_testbed").arms["tooling"].controller is None


def test_the_example_cell_fits_the_hdd_pack() -> None:
    from egrap.cli import app

    result = CliRunner().invoke(app, ["validate", "hdd_3_5", "--cell", "xarm_example"])
    assert result.exit_code == 0, result.output
    assert "checked against cell 'xarm_example'" in result.output


def broken(tmp_path: Path, old: str, new: str) -> Path:
    text = EXAMPLE.read_text()
    assert old in text
    file = tmp_path / "cell.yaml"
    file.write_text(text.replace(old, new, 1))
    return file


@pytest.mark.parametrize(("old", "new", "message"), [
    ("ip: 192.168.1.201", "ip: 192.168.1.301",
     "arms.tooling.controller.ip: '192.168.1.301' is not an IPv4 address (four numbers 0..255, e.g. 192.168.1.10)"),
    ("ip: 192.168.1.202", "ip: 192.168.1.201",
     "arms.manipulation.controller.ip: arm 'tooling' already uses controller 192.168.1.201; each arm has its "
     "own control box"),
    ("tcp_offset: [0, 0, 0.14, 0, 0, 0]", "tcp_offset: [0, 0, 0.14]",
     "arms.tooling.controller.tcp_offset: needs at least 6 items; has 3"),
    ("force: {source: joint_current, amps_per_newton: 0.05}", "force: {source: joint_current}",
     "arms.manipulation.controller.force: force source joint_current needs amps_per_newton (A/N, from a "
     "calibration)"),
    ("reverse: {bus: tool, ionum: 1}", "reverse: {bus: tool, ionum: 7}",
     "arms.tooling.controller.io.screwdriver.reverse.ionum: tool GPIO has lines 0..4, not 7"),
    ("reverse: {bus: tool, ionum: 1}", "reverse: {bus: tool, ionum: 0}",
     "arms.tooling.controller.io.screwdriver.reverse: tool line 0 is already the 'run' output"),
    ("box: {min: [-0.45, -0.45, -0.20], max: [0.45, 0.45, 0.40]}",
     "box: {min: [-0.45, -0.45, -0.20], max: [0.45, 0.45, 0.04]}",
     "arms.tooling.home: home of arm 'tooling' [0.0, -0.25, 0.2] lies outside the safety box"),
    ("box: {min: [-0.45, -0.45, -0.20], max: [0.45, 0.45, 0.40]}",
     "box: {min: [0.45, -0.45, -0.20], max: [-0.45, 0.45, 0.40]}",
     "safety.box: min [0.45, -0.45, -0.2] must be below max [-0.45, 0.45, 0.4] on every axis"),
])
def test_controller_mistakes_are_located(tmp_path: Path, old: str, new: str, message: str) -> None:
    with pytest.raises(InvalidInputError) as caught:
        load_cell(broken(tmp_path, old, new), display_name="cell.yaml")
    assert any(message in p.format() for p in caught.value.problems), [p.format() for p in caught.value.problems]
    assert all(p.format().startswith("cell.yaml:") for p in caught.value.problems)
