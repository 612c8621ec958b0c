"""Complete means the device is empty: the verdict comes from the world's truth where the executor
has one (the kinematic executor's device, the sim's bodies), whatever the scans saw, and from the
pack's expected counts where it has none."""
from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from egrap import teardown_run
from engine.cell.loader import load_cell
from engine.cell.model import Cell
from engine.loop.teardown import run_teardown
from engine.loop.verdict import NO_TRUTH, judge
from engine.pack.loader import load_pack
from engine.pack.model import Count, ExpectedCount, Pack
from engine.protocols.scanner import Scanner
from engine.scene.model import PartInstance
from executors.kinematic import KinematicExecutor
from executors.kinematic.scanner import KinematicOracleScanner, TruthScanner
from executors.sim import SimExecutor
from sim.ground_truth import ground_truth_scene
from sim.model import load_device_model
from sim.scanner import OracleScanner
from tests.conftest import REPO, egrap, uncounted_hdd
from tests.plugin_samples import SecondPerActionExecutor


class BlindTo:
    """A perception that never reports parts of one label (the scanner's boundary: a class the
    detector never finds), otherwise the scanner it wraps."""

    def __init__(self, inner: Scanner, label: str):
        self.inner, self.label, self.source = inner, label, inner.source

    def scan(self, side: str) -> list[PartInstance]:
        return [p for p in self.inner.scan(side) if p.label != self.label]


@pytest.fixture(scope="module")
def hdd(uncounted_hdd_pack: Pack) -> tuple[Pack, Cell]:
    """The HDD pack with no expected counts (a run then believes what it saw) and the default cell."""
    return uncounted_hdd_pack, load_cell()


def _kinematic(pack: Pack, cell: Cell) -> KinematicExecutor:
    executor = KinematicExecutor()
    executor.setup(cell)
    executor.load_device(pack, ground_truth_scene(load_device_model("seagate", pack), pack, cell).instances)
    return executor


def test_a_part_the_scans_never_see_leaves_the_run_incomplete_by_the_worlds_count(hdd: tuple[Pack, Cell]) -> None:
    pack, cell = hdd
    executor = _kinematic(pack, cell)
    result = run_teardown(pack, cell, executor, BlindTo(KinematicOracleScanner(executor), "platter"))
    assert result.run.complete and result.audit.passed  # what the run believed: every part it saw is out
    assert not result.complete
    truth = result.verdict.truth
    assert truth is not None and truth.parts == 30
    assert [(p.part, p.where) for p in truth.left] == [("platter", "in the device")]
    assert result.verdict.failures == ("left: platter (platter) in the device",)
    assert "simulator's ground truth" in result.verdict.source and "not perception" in result.verdict.source
    assert result.stopped is not None and "platter" in result.stopped


def test_the_normal_kinematic_run_is_complete_by_the_worlds_count(hdd: tuple[Pack, Cell]) -> None:
    pack, cell = hdd
    executor = _kinematic(pack, cell)
    result = run_teardown(pack, cell, executor, KinematicOracleScanner(executor))
    assert result.complete and result.verdict.passed and result.stopped is None
    assert result.verdict.truth is not None and result.verdict.truth.left == ()


def _blind_to_the_platter(monkeypatch: pytest.MonkeyPatch) -> None:
    build = teardown_run.build_executor

    def blind(*args: Any, **kwargs: Any) -> tuple[Any, Scanner]:
        backend, scanner = build(*args, **kwargs)
        return backend, BlindTo(scanner, "platter")

    monkeypatch.setattr(teardown_run, "build_executor", blind)


def _teardown(folder: Path) -> tuple[int, dict[str, Any], str]:
    pack = uncounted_hdd(folder.parent / "hdd_uncounted")  # the run believes what it saw; the world judges
    done = egrap("teardown", "--pack", str(pack), "--executor", "kinematic", "--device", "seagate", "--seed", "1",
                 "--run-dir", str(folder), "--no-live")
    return done.returncode, json.loads((folder / "report.json").read_text()), (folder / "teardown.log").read_text()


def test_the_command_exits_1_and_the_report_names_the_part_the_world_still_holds(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    _blind_to_the_platter(monkeypatch)
    code, report, log = _teardown(tmp_path / "run")
    assert code == 1
    assert report["result"] == "incomplete" and report["audit"].startswith("passed")
    verdict = report["verdict"]
    assert verdict["passed"] is False and verdict["device_parts"] == 30
    assert verdict["parts_left"] == [{"part": "platter", "label": "platter", "where": "in the device"}]
    assert verdict["source"].startswith("the simulator's ground truth")
    assert "parts left      1 of 30 (the simulator's ground truth)" in log
    assert "- left: platter (platter) in the device" in log


def test_the_normal_command_exits_0_with_nothing_left(tmp_path: Path) -> None:
    code, report, log = _teardown(tmp_path / "run")
    assert code == 0 and report["result"] == "complete"
    assert report["verdict"]["passed"] and report["verdict"]["parts_left"] == []
    assert "parts left      0 of 30 (the simulator's ground truth)" in log


def test_without_a_truth_the_pack_s_expected_counts_judge() -> None:
    pack = load_pack(REPO / "device_packs" / "laptop_14")
    screws = [PartInstance.make(f"s{n}", "bottom_cover_screw", (0.01 * n, 0.0, 0.0), (0.005, 0.005))
              for n in range(7)]
    verdict = judge(object(), pack, screws)  # an executor with no truth (a real cell)
    assert verdict.source == NO_TRUTH and verdict.truth is None
    assert "expected 8 bottom_cover_screw, saw 7" in verdict.failures
    assert not verdict.passed


def test_a_run_on_an_executor_with_no_truth_is_judged_by_the_pack_s_expected_counts(hdd: tuple[Pack, Cell]) -> None:
    pack, cell = hdd
    eight = ExpectedCount(Count(8, 8))
    expecting = replace(pack, labels={**pack.labels, "screw": replace(pack.labels["screw"], expected_count=eight)})
    truth = ground_truth_scene(load_device_model("samsung", pack), pack, cell).instances
    with SecondPerActionExecutor() as executor:  # a plugin: a cell with no truth to ask
        executor.setup(cell)
        executor.load_device(expecting, truth)
        scanner = TruthScanner(expecting, truth)  # told of each removal, as the teardown command tells it
        result = run_teardown(expecting, cell, executor, scanner, listener=scanner)
    assert not result.run.complete and not result.complete  # the lid, held by the screw never seen, stays
    assert "lid" in result.run.blocked and "lid" not in result.removed
    assert result.verdict.source == NO_TRUTH and result.verdict.truth is None
    assert result.verdict.failures == ("expected 8 screw, saw 7",)


@pytest.mark.slow
def test_a_sim_part_never_seen_is_left_in_the_sims_world(hdd: tuple[Pack, Cell]) -> None:
    pack, cell = hdd
    with SimExecutor("seagate", seed=2) as executor:
        executor.setup(cell)
        executor.load_device(pack, ())
        scanner = BlindTo(OracleScanner(lambda: executor.world, pack), "actuator")
        result = run_teardown(pack, cell, executor, scanner)
    assert not result.complete
    assert result.verdict.truth is not None
    left = {p.part: p.where for p in result.verdict.truth.left}
    assert "actuator" in left, result.verdict.failures
    assert result.verdict.source.startswith("the simulator's ground truth: the sim world's bodies")
