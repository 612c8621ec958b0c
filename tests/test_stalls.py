"""Never a silent stall (issue 26 item 8): a cell that leaves work no arm can start says why, part
by part, when a schedule stops; ``egrap validate --cell`` finds it first, located in the cell file."""
from __future__ import annotations

from pathlib import Path

import pytest

from engine.cell.loader import load_cell
from engine.pack.loader import load_pack
from engine.records import RunResult
from engine.scene.loader import load_scene
from engine.scheduling.scheduler import Scheduler
from engine.scheduling.stalls import NEVER_STARTED, STARTED, StallReasons
from executors.kinematic import KinematicExecutor
from tests.conftest import REPO, egrap

CELLS = REPO / "device_packs" / "cells"
THIRD_ARM = """  third:
    model: xArm5
    role: A second screwdriver.
    dof: 5
    capabilities: [{capabilities}]
    base: [0.45, 0.0, 0.0]
    reach: 0.70
    speed: 0.25
    acceleration: 1.0
    home: [0.25, 0.0, 0.20]
    tool: {{name: soleilwear_driver, radius: 0.025, length: 0.14}}
cameras:
  rgbd_camera"""


def _edited(tmp_path: Path, cell: str, old: str, new: str) -> Path:
    """The bundled ``cell`` with ``old`` replaced by ``new``, written under ``tmp_path``."""
    text = (CELLS / f"{cell}.yaml").read_text()
    assert old in text
    file = tmp_path / f"{cell}_edited.yaml"
    file.write_text(text.replace(old, new, 1))
    return file


def _line_of(file: Path, needle: str) -> int:
    return next(n for n, line in enumerate(file.read_text().splitlines(), 1) if needle in line)


# (name, bundled cell, text replaced, its replacement, the part and what its reason says, where
#  validate --cell locates it: the path and a line holding it)
Case = tuple[str, str, str, str, tuple[str, str, str], tuple[str, str]]
CASES: list[Case] = [
    ("a 0.5 m margin", "paper_testbed", "margin: 0.02", "margin: 0.5",
     ("screw_1", f"{NEVER_STARTED}: unscrew on tooling needs the space where manipulation stands idle at "
      "its home (0.00, 0.30, 0.25)", "safety margin 0.5 m"), ("safety.margin", "margin: 0.5")),
    ("a third arm", "paper_testbed", "cameras:\n  rgbd_camera", THIRD_ARM.format(capabilities="screwdriver, camera"),
     ("actuator", "drop_component on manipulation needs the space where third stands idle at its home "
      "(0.25, 0.00, 0.20)",
      "margin 0.02 m"), ("bins.components.position", "components:")),
    ("a bin beside the other arm's home", "paper_testbed", "screws: {position: [0.22, -0.28, 0.05]}",
     "screws: {position: [0.0, 0.22, 0.2]}",
     ("screw_1", f"{NEVER_STARTED}: drop_screw on tooling needs the space where manipulation stands idle at "
      "its home (0.00, 0.30, 0.25)", "margin 0.02 m"), ("bins.screws.position", "screws:")),
    ("a retract pose beside a held part", "paper_testbed", "home: [0.0, 0.30, 0.25]", "home: [0.06, 0.0, 0.12]",
     ("screw_1", f"{NEVER_STARTED}: drop_screw on tooling needs the space where manipulation stands idle at "
      "its home (0.06, 0.00, 0.12)", "margin 0.02 m"), ("arms.manipulation.home", "home: [0.06, 0.0, 0.12]")),
    ("a bin behind the other arm's home, after a part's first action", "laptop_cell",
     "covers: {position: [-0.34, 0.28, 0.05]}", "covers: {position: [0.0, -0.27, 0.05]}",
     ("bottom_cover", f"{STARTED} (1 of 3 actions done): drop_cover on manipulation needs the space where "
      "tooling stands idle at its home (0.00, -0.25, 0.20)", "margin 0.02 m"), ("bins.covers.position", "covers:")),
]
PACKS = {"paper_testbed": ("hdd_3_5", "full_teardown"), "laptop_cell": ("laptop_14", "l1_base_cover")}


def _schedule(cell_file: Path, pack_name: str, scene_name: str) -> RunResult:
    pack, cell = load_pack(pack_name), load_cell(cell_file)
    scene = load_scene(REPO / "device_packs" / pack_name / "scenes" / f"{scene_name}.yaml", pack)
    executor = KinematicExecutor()
    executor.setup(cell)
    return Scheduler(pack, cell, executor).run(scene)


@pytest.mark.parametrize("case", CASES, ids=[case[0] for case in CASES])
def test_a_stalled_schedule_says_why_each_ready_part_waits(tmp_path: Path, case: Case) -> None:
    """The schedule stops with work left; the ready part names the action, the arm in the way, where
    it stands and the margin; no ready part is left with a bare "never started"."""
    _, cell, old, new, (part, reason, margin), _ = case
    result = _schedule(_edited(tmp_path, cell, old, new), *PACKS[cell])
    assert not result.complete
    assert reason in result.waiting[part], result.waiting[part]
    assert margin in result.waiting[part]
    assert NEVER_STARTED not in {why for why in result.waiting.values()}
    started = {p for _, p in result.started}
    for waiting, why in result.waiting.items():
        if why.startswith(NEVER_STARTED):
            assert waiting not in started, (waiting, why)


@pytest.mark.parametrize("case", CASES, ids=[case[0] for case in CASES])
def test_validate_cell_finds_the_stall_in_the_cell_file(tmp_path: Path, case: Case) -> None:
    """``egrap validate PACK --cell FILE`` refuses the cell (exit 1), located at the margin, the home
    or the bin to change, on its line."""
    _, cell, old, new, _, (path, needle) = case
    file = _edited(tmp_path, cell, old, new)
    result = egrap("validate", PACKS[cell][0], "--cell", str(file))
    assert result.returncode == 1, result.stdout
    located = [line for line in result.stdout.splitlines() if line.startswith(f"{file}:")]
    assert any(line.startswith(f"{file}:{_line_of(file, needle)}:") and f": {path}: " in line
               and "would wait for ever" in line for line in located), located


def test_validate_cell_finds_a_bin_out_of_reach(tmp_path: Path) -> None:
    """A bin that no arm with the capability of the template placing there reaches, located at it."""
    file = _edited(tmp_path, "paper_testbed", "screws: {position: [0.22, -0.28, 0.05]}",
                   "screws: {position: [0.0, 0.40, 0.05]}")
    result = egrap("validate", "hdd_3_5", "--cell", str(file))
    assert result.returncode == 1
    assert (f"{file}:{_line_of(file, 'screws:')}:22: bins.screws.position: bin 'screws' at (0.00, 0.40, 0.05) is "
            "out of reach of every arm with 'screwdriver', and template 'drop_screw' places there (tooling reaches "
            "0.7 m, the bin lies 0.85 m from its base)") in result.stdout


def test_validate_cell_warns_of_an_arm_no_template_uses(tmp_path: Path) -> None:
    """A third arm whose capabilities the pack's templates never ask for: a located warning, exit 0."""
    file = _edited(tmp_path, "paper_testbed", "cameras:\n  rgbd_camera", THIRD_ARM.format(capabilities="lever")
                   .replace("home: [0.25, 0.0, 0.20]", "home: [0.45, 0.0, 0.30]"))
    result = egrap("validate", "hdd_3_5", "--cell", str(file))
    assert result.returncode == 0, result.stdout
    assert (f"{file}:{_line_of(file, 'third:') + 1}:5: arms.third: warning: arm 'third' has no capability a template "
            "of pack 'hdd_3_5' uses (lever; the pack's: screwdriver, vacuum)") in result.stdout


@pytest.mark.parametrize(("pack", "cell"), [("hdd_3_5", "paper_testbed"), ("laptop_14", "laptop_cell"),
                                            ("hdd_3_5", "laptop_cell"), ("hdd_3_5", "xarm_example")])
def test_the_shipped_cells_leave_no_action_blocked(pack: str, cell: str) -> None:
    """Every shipped pack and cell that fit: nothing found in the cell file."""
    result = egrap("validate", pack, "--cell", cell)
    assert result.returncode == 0, result.stdout
    assert f"device_packs/cells/{cell}.yaml: valid (cell '{cell}'" in result.stdout



def test_validate_cell_finds_work_no_arm_reaches(tmp_path: Path) -> None:
    """An arm too short for the device: located at its reach; the schedule says the same part by part."""
    file = _edited(tmp_path, "paper_testbed", "reach: 0.70", "reach: 0.30")
    result = egrap("validate", "hdd_3_5", "--cell", str(file))
    assert result.returncode == 1
    assert (f"{file}:{_line_of(file, 'reach: 0.30')}:12: arms.tooling.reach: no arm with 'screwdriver' reaches the "
            "device holder (0.00, 0.00, 0.00), screw_1 of scene full_teardown") in result.stdout
    run = _schedule(file, "hdd_3_5", "full_teardown")
    assert run.waiting["screw_1"] == "out of reach of every arm with 'screwdriver'"


def test_a_job_left_waiting_names_whose_space_it_waits_for(tmp_path: Path) -> None:
    """``StallReasons.taken_space`` on a stopped run's state: the screw's carry to a bin beside the
    other arm's home meets where that arm stands, and says so."""
    file = _edited(tmp_path, "paper_testbed", "screws: {position: [0.22, -0.28, 0.05]}",
                   "screws: {position: [0.0, 0.22, 0.2]}")
    pack, cell = load_pack("hdd_3_5"), load_cell(file)
    scene = load_scene(REPO / "device_packs" / "hdd_3_5" / "scenes" / "full_teardown.yaml", pack)
    executor = KinematicExecutor()
    executor.setup(cell)
    scheduler = Scheduler(pack, cell, executor)
    assert not scheduler.run(scene).complete
    reasons = StallReasons(scheduler.state, scheduler.reservations, scheduler.decisions)
    carry = scheduler.decisions.next_job("screw_1")[-1]
    assert carry.template == "drop_screw"
    assert reasons.taken_space("tooling", carry).startswith(
        "manipulation stands idle at its home (0.00, 0.30, 0.25)")
    assert reasons.taken_space("tooling", scheduler.decisions.next_job("screw_1")[0]) == "space no arm holds now"
