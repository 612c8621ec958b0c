"""A cell's calibration file (``egrap calibrate``): the arm bases it measured, applied to the cell.

A cell that names one (``calibration: <file>``, relative to the cell file) takes each arm's base
position from it, and the base yaw of each arm with a controller; everything else stays the cell's.
The file must cover every arm of the cell (one world frame for all) and no other, be for this cell,
and give level bases (the cell models a base by its position and yaw only).
"""
from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, replace
from pathlib import Path

from engine.cell.model import Arm
from engine.errors import Problem
from engine.geometry import Vec3
from engine.pack.documents import CALIBRATION, read_document
from engine.pack.yaml_source import Document, display_path

MAX_TILT_DEG = 1.0  # a base tilted more than this is not level: the cell cannot represent it


@dataclass(frozen=True, slots=True)
class CalibratedBase:
    position: Vec3
    yaw: float  # degrees about the world z axis


@dataclass(frozen=True)
class Calibration:
    file: str
    source: str  # simulated | measured
    bases: Mapping[str, CalibratedBase]


def read_cell_calibration(cell: Document, cell_file: Path) -> tuple[Calibration | None, list[Problem]]:
    """The calibration a cell document names (None if it names none), with every problem found."""
    reference = cell.data.get("calibration")
    if reference is None:
        return None, []
    file = (cell_file.parent / reference).resolve()
    if not file.is_file():
        return None, [cell.problem(("calibration",), f"calibration file '{reference}' not found (looked for "
                                   f"{display_path(file)}); write one with 'egrap calibrate --cell "
                                   f"{display_path(cell_file)} --out {reference}'")]
    document, problems = read_document(file, CALIBRATION, display_name=display_path(file))
    if problems:
        return None, problems
    data = document.data
    cell_arms = cell.data["arms"]
    if data["cell"] != cell.data["name"]:
        problems.append(document.problem(("cell",), f"this calibration is for cell '{data['cell']}', not "
                                         f"'{cell.data['name']}' (the cell at {cell.file})"))
    for name, arm in data["arms"].items():
        if name not in cell_arms:
            problems.append(document.problem(("arms", name), f"cell '{cell.data['name']}' has no arm '{name}' "
                                             f"(its arms: {', '.join(cell_arms)})", key=True))
            continue
        roll, pitch, _ = arm["base"]["rpy_deg"]
        level = math.cos(math.radians(roll)) * math.cos(math.radians(pitch))  # z of the base frame, up
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, level))))
        if tilt > MAX_TILT_DEG:
            problems.append(document.problem(("arms", name, "base", "rpy_deg"), f"the base of arm '{name}' is "
                                             f"tilted {tilt:.2f} deg from level; the cell models level bases "
                                             f"only (at most {MAX_TILT_DEG:g} deg): level the arm, recalibrate"))
    missing = [name for name in cell_arms if name not in data["arms"]]
    if missing:
        problems.append(cell.problem(("calibration",), f"calibration {document.file} has no base for arm(s) "
                                     f"{', '.join(missing)}; every arm must be calibrated into the one world frame"))
    if problems:
        return None, problems
    bases = {name: CalibratedBase(tuple(arm["base"]["position"]), float(arm["base"]["rpy_deg"][2]))
             for name, arm in data["arms"].items()}
    return Calibration(document.file, data["source"], bases), []


def calibrated_arm(arm: Arm, calibration: Calibration | None) -> Arm:
    """``arm`` with its base from ``calibration`` (and its controller's base yaw, where it has one)."""
    if calibration is None:
        return arm
    base = calibration.bases[arm.name]
    controller = None if arm.controller is None else replace(arm.controller, base_yaw=base.yaw)
    return replace(arm, base=base.position, controller=controller)
