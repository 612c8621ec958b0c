"""The sim executor: the concurrent protocol on the pybullet world, driven by the one scheduler."""
from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest

from egrap.scheduling import schedule_scene
from engine.actions.roles import Role
from engine.audit.checks import audit_run
from engine.cell.loader import load_cell
from engine.cell.model import Cell
from engine.errors import EgrapError, UsageError
from engine.pack.model import Pack
from engine.protocols.executor import ExecutorStopped
from engine.records import FailureReason
from engine.scene.model import PartInstance, Scene
from engine.scheduling.scheduler import Scheduler
from executors.registry import load_registry
from executors.sim import SimExecutor
from sim.events import SimEvent
from sim.ground_truth import GROUND_TRUTH, ground_truth_scene
from sim.model import load_device_model
from sim.testbed import SimWorld
from sim.world import SimSettings
from tests.conftest import egrap

QUIET = SimSettings(render_frames=False)


@pytest.fixture(scope="module")
def cell() -> Cell:
    return load_cell()


def _destinations(pack: Pack) -> dict[str, str]:
    """Each label's bin, read off the place steps of its templates."""
    return {name: step.params["bin"] for name, label in pack.labels.items() for template in label.actions
            for step in pack.templates[template].steps if step.primitive == "place" and "bin" in step.params}


@pytest.mark.slow
@pytest.mark.parametrize("device", ["samsung", "seagate", "western_digital"])
def test_the_scheduler_takes_each_model_apart_with_both_arms_in_the_sim(hdd_pack: Pack, cell: Cell,
                                                                         device: str) -> None:
    model = load_device_model(device, hdd_pack)
    scene = ground_truth_scene(model, hdd_pack, cell)
    with SimExecutor(device, settings=QUIET) as executor:
        executor.setup(cell)
        run = Scheduler(hdd_pack, cell, executor).run(scene)
        world = executor.world
        assert world is not None and world.collisions == []
        where = world.locations()
    assert run.complete and sorted(run.removed) == sorted(model.parts)
    destination = _destinations(hdd_pack)
    assert {p: where[p] for p in model.parts} == {p.id: f"bin:{destination[p.label]}" for p in model.parts.values()}
    assert not audit_run(hdd_pack, scene, cell, run.intervals).violations
    # both arms at work at the same time (a hold round a held unscrew, at least); the audit above
    # re-derived every tool path and found no two arms in one space
    assert any(a.arm != b.arm and a.start < b.end and b.start < a.end
               for a in run.intervals for b in run.intervals)
    assert {i.role for i in run.intervals} >= {Role.TAKE_HOLD, Role.HOLDING, Role.LET_GO, Role.REORIENT}


def test_a_part_the_model_lacks_is_refused_when_the_device_is_loaded(hdd_pack: Pack, cell: Cell) -> None:
    executor = SimExecutor("seagate", settings=QUIET)
    executor.setup(cell)
    stranger = PartInstance.make("screw_99", "screw", (0.0, 0.0, 0.03), (0.005, 0.005))
    with pytest.raises(EgrapError, match=r"device model 'seagate' has no part screw_99 \(screw\)"):
        executor.load_device(hdd_pack, [stranger])
    executor.shutdown()


def test_a_stop_ends_what_runs_as_stopped_and_nothing_starts_after(hdd_pack: Pack, cell: Cell) -> None:
    model = load_device_model("seagate", hdd_pack)
    scene = ground_truth_scene(model, hdd_pack, cell)
    with SimExecutor("seagate", settings=QUIET) as executor:
        executor.setup(cell)
        executor.load_device(hdd_pack, scene.instances)
        assert executor.world is not None
        home = executor.world.home_action("tooling")
        far = dataclasses.replace(home, id="tooling/far", steps=(dataclasses.replace(home.steps[-1],
                                                                                   pose=(0.2, -0.3, 0.3)),))
        executor.start(cell.arms["tooling"], far, cell.arms["tooling"].home)
        assert executor.wait_next(timeout=0.1) is None and executor.busy_arms() == {"tooling"}
        executor.stop_all("interrupted (Ctrl-C)")
        outcome = executor.wait_next()
        assert outcome is not None and outcome.reason is FailureReason.STOPPED
        assert outcome.started_at == 0.0 and outcome.duration == pytest.approx(executor.clock())
        with pytest.raises(ExecutorStopped, match=r"stopped every arm: interrupted \(Ctrl-C\)"):
            executor.start(cell.arms["tooling"], far, cell.arms["tooling"].home)


def test_two_arms_driven_into_each_other_stop_the_run_as_a_collision(hdd_pack: Pack, cell: Cell) -> None:
    model = load_device_model("seagate", hdd_pack)
    with SimExecutor("seagate", settings=QUIET) as executor:
        executor.setup(cell)
        executor.load_device(hdd_pack, ground_truth_scene(model, hdd_pack, cell).instances)
        assert executor.world is not None
        for arm in ("tooling", "manipulation"):
            home = executor.world.home_action(arm)
            crash = dataclasses.replace(home, id=f"{arm}/crash",
                                        steps=(dataclasses.replace(home.steps[-1], pose=(0.0, 0.0, 0.2)),))
            executor.start(cell.arms[arm], crash, cell.arms[arm].home)
        outcomes = [executor.wait_next(), executor.wait_next()]
        assert sorted(o.arm for o in outcomes if o) == ["manipulation", "tooling"]
        assert all(o is not None and o.reason is FailureReason.COLLISION for o in outcomes)
        assert executor.stopped and executor.stop_reason.startswith("collision: ")
        with pytest.raises(ExecutorStopped):
            executor.start(cell.arms["tooling"], crash, cell.arms["tooling"].home)


@pytest.mark.slow
def test_schedule_scene_runs_the_sim_and_says_the_scene_is_ground_truth(hdd_pack: Pack, cell: Cell) -> None:
    scene = ground_truth_scene(load_device_model("western_digital", hdd_pack), hdd_pack, cell)
    result = schedule_scene(hdd_pack, cell, scene, load_registry(), "sim", {"device": "western_digital"})
    assert result.run.complete and result.run.simulated and result.meta["executor"] == "sim"
    assert str(result.meta["scene"]).startswith(GROUND_TRUTH) and result.meta["audit"].startswith("passed")


@pytest.mark.slow
def test_plan_on_the_sim_without_a_scene_plans_the_models_ground_truth(tmp_path: Path) -> None:
    timeline = tmp_path / "timeline.json"
    result = egrap("plan", "--pack", "hdd_3_5", "--schedule", "--executor", "sim", "--device", "samsung",
                   "--timeline", str(timeline))
    assert result.returncode == 0, result.stderr
    assert "scene: ground truth: device model 'samsung'" in result.stderr
    assert "Schedule (simulated by the 'sim' executor on cell 'paper_testbed')" in result.stdout
    saved = json.loads(timeline.read_text())
    assert saved["meta"]["executor"] == "sim" and saved["meta"]["complete"] is True


@pytest.mark.parametrize(("args", "message"), [
    (("--scene", "l1_lid", "--schedule", "--device", "seagate"), "executor 'kinematic' has no option device"),
    (("--scene", "l1_lid", "--device", "seagate"), "--device only applies to a scheduled run"),
    (("--schedule",), "--scene is needed"),
    (("--schedule", "--executor", "sim", "--device", "hitachi"), "no device model file or model 'hitachi'"),
])
def test_sim_options_are_refused_where_they_do_not_apply(args: tuple[str, ...], message: str) -> None:
    result = egrap("plan", "--pack", "hdd_3_5", *args)
    assert result.returncode in (1, 2) and message in result.stderr, result.stderr


def test_the_executor_refuses_options_it_does_not_have() -> None:
    with pytest.raises(UsageError, match="executor 'sim' has no option speed"):
        SimExecutor.from_options({"speed": 2})
    assert SimExecutor.from_options({"device": "samsung", "seed": 4}).device_name == "samsung"


def test_a_scene_that_is_not_the_models_is_refused_before_any_motion(hdd_pack: Pack, cell: Cell) -> None:
    scene = Scene((PartInstance.make("lid", "lid", (0.0, 0.0, 0.026), (0.147, 0.1016)),
                   PartInstance.make("screw_1", "screw", (0.06, 0.04, 0.027), (0.005, 0.005))), "top")
    with pytest.raises(EgrapError, match="has no part screw_1"):
        schedule_scene(hdd_pack, cell, scene, load_registry(), "sim", {"device": "seagate"})


@pytest.mark.slow
def test_ctrl_c_in_a_sim_run_stops_both_arms_and_exits_130(monkeypatch: pytest.MonkeyPatch,
                                                           tmp_path: Path) -> None:
    stops: list[tuple[str, frozenset[str]]] = []
    real_step, real_stop = SimWorld.step, SimExecutor.stop_all

    def step(world: SimWorld) -> list[SimEvent]:
        if world.time > 30.0:  # half a minute into the teardown, the user presses Ctrl-C
            raise KeyboardInterrupt
        return real_step(world)

    def stop_all(executor: SimExecutor, reason: str) -> None:  # the real stop, noted
        stops.append((reason, executor.busy_arms()))
        real_stop(executor, reason)

    monkeypatch.setattr(SimWorld, "step", step)
    monkeypatch.setattr(SimExecutor, "stop_all", stop_all)
    timeline = tmp_path / "timeline.json"
    result = egrap("plan", "--pack", "hdd_3_5", "--schedule", "--executor", "sim", "--timeline", str(timeline))
    assert result.returncode == 130 and result.stderr.splitlines()[-1] == "interrupted"
    assert stops and stops[0][1], "the arms that were moving were stopped"
    assert not timeline.exists()
