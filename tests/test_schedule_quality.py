"""Schedule quality past greedy: decisions that look ahead, reservations per action, stacked parts."""
from __future__ import annotations

import itertools
import math
import random
from pathlib import Path

import pytest

from egrap.scene_generators.random_hdd import instances
from engine.actions.roles import Role
from engine.actions.workspace import Box, any_overlap, transit_boxes
from engine.audit.checks import audit_run
from engine.cell.loader import load_cell
from engine.cell.model import Cell
from engine.pack.model import Pack
from engine.records import RunResult
from engine.scene.loader import load_scene
from engine.scene.model import PartInstance, Scene
from engine.scheduling.scheduler import STALLED, Scheduler
from executors.kinematic import FaultRates, KinematicExecutor, KinematicSettings

SCENES = Path(__file__).resolve().parents[1] / "device_packs" / "hdd_3_5" / "scenes"


@pytest.fixture(scope="module")
def cell() -> Cell:
    return load_cell()


def _run(pack: Pack, cell: Cell, scene: Scene) -> RunResult:
    executor = KinematicExecutor()
    executor.setup(cell)
    result = Scheduler(pack, cell, executor).run(scene)
    assert result.complete, result.summary()
    audit = audit_run(pack, scene, cell, result.intervals)
    assert audit.passed, [v.format() for v in audit.violations]
    return result


def _first_start(result: RunResult, part: str) -> float:
    return min(i.start for i in result.intervals if i.part == part)


def _removed_at(result: RunResult, part: str) -> float:
    return max(i.end for i in result.intervals if i.part == part)


def _screw(part_id: str, x: float, y: float) -> PartInstance:
    return PartInstance.make(part_id, "screw", (x, y, 0.027), (0.006, 0.006))


def test_a_stray_screw_that_gates_nothing_waits_for_the_lid(hdd_pack: Pack, cell: Cell) -> None:
    teardown = load_scene(SCENES / "full_teardown.yaml", hdd_pack)
    strays = (_screw("stray_1", 0.1, 0.03), _screw("stray_2", -0.1, -0.02))  # beside the drive
    result = _run(hdd_pack, cell, Scene(teardown.instances + strays, "top"))
    lid_screws = [p.id for p in teardown.instances if p.label == "screw"]
    lifted = _first_start(result, "lid")
    assert lifted == pytest.approx(max(_removed_at(result, s) for s in lid_screws))  # right after its own screws
    assert all(_first_start(result, s) >= lifted - 1e-9 for s in ("stray_1", "stray_2"))


def test_the_first_screw_is_the_one_that_saves_most_against_coming_from_the_bin(hdd_pack: Pack,
                                                                              cell: Cell) -> None:
    home, screw_bin = cell.arms["tooling"].home, cell.bins["screws"]
    screws = (_screw("near_home", 0.05, -0.04), _screw("far_from_bin", -0.06, -0.02), _screw("c", 0.0, 0.04))
    nearest = min(screws, key=lambda p: math.dist(home, p.position))
    saves_most = min(screws, key=lambda p: math.dist(home, p.position) - math.dist(screw_bin, p.position))
    assert nearest.id != saves_most.id  # the scene tells the two rules apart
    result = _run(hdd_pack, cell, Scene(screws, "top"))
    first = min((i for i in result.intervals if i.template == "unscrew"), key=lambda i: i.start)
    assert first.part == saves_most.id


def test_the_move_onto_an_action_is_part_of_its_space(cell: Cell) -> None:
    tool, margin = cell.arms["tooling"].tool, cell.margin
    start, end = (0.22, -0.28, 0.05), (-0.03, 0.0, 0.048)
    boxes = transit_boxes(start, end, tool, margin)
    for k in range(11):  # every point of the straight line lies in a box
        point = tuple(a + (b - a) * k / 10 for a, b in zip(start, end, strict=True))
        assert any(all(box.lo[i] <= point[i] <= box.hi[i] for i in range(3)) for box in boxes), point
    off_the_line = (0.22, 0.0, 0.05)  # a corner of the bounding box of the whole move
    assert not any(all(box.lo[i] <= off_the_line[i] <= box.hi[i] for i in range(3)) for box in boxes)
    far = Box((0.0, -0.2, 0.0), (0.01, -0.19, 0.01))
    assert not any_overlap([far], boxes)


def test_a_platter_is_never_taken_from_under_another(hdd_pack: Pack, cell: Cell) -> None:
    internals = load_scene(SCENES / "l2_internals.yaml", hdd_pack)
    lower = PartInstance.make("lower_platter", "platter", (-0.02, 0.01, 0.012), (0.095, 0.095))
    result = _run(hdd_pack, cell, Scene((lower, *internals.instances), "top"))  # the lower one nearer
    assert _first_start(result, "lower_platter") >= _removed_at(result, "platter") - 1e-9


@pytest.mark.parametrize("scene", ["l1_lid", "l2_internals", "l3_bottom", "full_teardown"])
def test_the_shipped_scenes_pass_the_audit_with_per_action_reservations(hdd_pack: Pack, cell: Cell,
                                                                        scene: str) -> None:
    _run(hdd_pack, cell, load_scene(SCENES / f"{scene}.yaml", hdd_pack))  # complete, and audited


def test_the_holder_takes_hold_while_the_operating_arm_finishes_its_job(hdd_pack: Pack, cell: Cell) -> None:
    """The screwdriver drops a stray screw while the vacuum arm takes hold for the actuator screw
    it unscrews next; the unscrew starts once both are done, and the audit passes."""
    from egrap.scene_generators.random_hdd import random_scene

    rng = random.Random(0)
    result = _run(hdd_pack, cell, random_scene(rng, "stray", rng.randint(4, 12)))
    takes = [i for i in result.intervals if i.role is Role.TAKE_HOLD]
    meanwhile = [(take, other) for take in takes for other in result.intervals
                 if other.arm != take.arm and other.part != take.part and other.start < take.end - 1e-9
                 and other.end > take.start + 1e-9]
    assert meanwhile, "the operating arm stood still while the other arm took hold"
    take, other = meanwhile[0]
    held = next(i for i in result.intervals if i.action == take.held)
    assert held.arm == other.arm and held.start >= max(take.end, other.end) - 1e-9


def test_a_screw_that_opens_more_goes_before_a_held_one(hdd_pack: Pack, cell: Cell) -> None:
    """Both arms free, a platter-holder screw (it frees the holder, which frees the platter) and an
    actuator screw that needs the vacuum arm to hold: the holder's screw goes first, though the held
    screw would keep both arms busy at once."""
    parts = (PartInstance.make("holder", "platter_holder", (-0.035, 0.0, 0.021), (0.032, 0.032)),
             PartInstance.make("holder_screw", "platter_holder_screw", (-0.03, 0.005, 0.022), (0.005, 0.005)),
             PartInstance.make("platter", "platter", (-0.035, 0.0, 0.016), (0.095, 0.095)),
             PartInstance.make("actuator", "actuator", (0.04, 0.018, 0.018), (0.06, 0.034)),
             PartInstance.make("actuator_screw", "actuator_screw", (0.05, 0.02, 0.020), (0.005, 0.005)))
    result = _run(hdd_pack, cell, Scene(parts, "top"))
    first = min((i for i in result.intervals if i.arm == "tooling"), key=lambda i: i.start)
    assert first.part == "holder_screw"
    assert _first_start(result, "actuator_screw") >= _removed_at(result, "holder_screw") - 1e-9


def _two_sided(pack: Pack) -> Scene:
    """A lid with one screw on top; a PCB with one screw, and the case, underneath."""
    keep = {"lid", "screw_1", "pcb", "case_bottom_screw_5", "case"}
    teardown = load_scene(SCENES / "full_teardown.yaml", pack)
    return Scene(tuple(p for p in teardown.instances if p.id in keep), "top")


def test_the_models_best_schedule_is_one_the_cell_could_run(hdd_pack: Pack, cell: Cell) -> None:
    """After the flip the vacuum arm stands on the device: in the exact model, as in the cell, the
    screwdriver cannot reach the PCB screw until that arm has gone (here: retreated home). The
    model admits the scheduler's own schedule, and its optimum passes the safety audit."""
    pytest.importorskip("ortools")
    from egrap.cpsat import build_problem, schedule_violations, solve

    scene = _two_sided(hdd_pack)
    result = _run(hdd_pack, cell, scene)
    problem = build_problem("two_sided", hdd_pack, cell, scene, result)
    assert schedule_violations(problem) == []
    solution = solve(problem, time_limit=None, workers=1, seed=0, work_limit=1.0)  # its proof takes almost none
    assert solution.optimal and solution.best is not None
    assert solution.best <= result.makespan + 0.01
    audit = audit_run(hdd_pack, scene, cell, solution.schedule)
    assert audit.passed, [v.format() for v in audit.violations]
    flip = next(i for i in solution.schedule if i.role is Role.REORIENT)
    screw = next(i for i in solution.schedule if i.part == "case_bottom_screw_5")
    gone = min(i.start for i in solution.schedule if i.arm == flip.arm and i.start >= flip.end - 1e-9)
    retreats = [i for i in solution.schedule if i.arm == flip.arm and i.role is Role.RETREAT and i.start >= gone]
    assert retreats and screw.start >= retreats[0].end - 1e-3  # the arm left the device first


def test_the_model_keeps_an_idle_arm_in_the_way(hdd_pack: Pack, cell: Cell) -> None:
    """The scheduler's schedule with its retreats taken out (the vacuum arm stays on the device
    after the flip while the screwdriver works under it) breaks the model: an idle arm takes its
    tool's space."""
    pytest.importorskip("ortools")
    from egrap.cpsat import build_problem, schedule_violations

    scene = _two_sided(hdd_pack)
    result = _run(hdd_pack, cell, scene)
    problem = build_problem("two_sided", hdd_pack, cell, scene, result)
    retreats = dict(problem.retreats)
    assert retreats and schedule_violations(problem) == []
    for after, retreat in retreats.items():
        assert retreat.duration == pytest.approx(problem.retreat_time(problem.units[after]))
    problem.retreats.clear()
    found = schedule_violations(problem)
    assert any("stands idle" in v for v in found), found


# the order of the optimum of stray_091 on the optimality bench (CP-SAT proved it, 133.69 s, before holds were
# staged while the tool works; 133.574 s with them)
OPTIMUM_091 = [("tooling", "lid_screw_1"), ("manipulation", "lid"), ("tooling", "platter_holder_screw_2"),
               ("tooling", "platter_holder_screw_1"), ("manipulation", "platter_holder"),
               ("tooling", "actuator_screw_1"), ("manipulation", "platter"), ("manipulation", "actuator"),
               ("tooling", "stray_screw_1"), ("tooling", "pcb_screw_1"), ("manipulation", "pcb"),
               ("manipulation", "case")]
STRAY_FIRST_091 = [*OPTIMUM_091[:7], OPTIMUM_091[8], OPTIMUM_091[7], *OPTIMUM_091[9:]]


def _follow(pack: Pack, cell: Cell, scene: Scene, order: list[tuple[str, str]]) -> RunResult:
    executor = KinematicExecutor()
    executor.setup(cell)
    result = Scheduler(pack, cell, executor, order={job: rank for rank, job in enumerate(order)}).run(scene)
    assert result.complete, result.summary()
    audit = audit_run(pack, scene, cell, result.intervals)
    assert audit.passed, [v.format() for v in audit.violations]
    return result


def test_a_free_arm_leaves_its_space_to_a_busy_arms_job_planned_first(hdd_pack: Pack, cell: Cell) -> None:
    """The plan has the platter out before the stray screw, whose space it overlaps: once the
    actuator screw is out the screwdriver arm waits (it goes home) while the vacuum arm, which let
    go of the hold as the screw was carried off and waited there, lifts the platter, rather than
    take the stray screw at once."""
    result = _follow(hdd_pack, cell, dict(instances(92, 0, 4, 6))["stray_091"], OPTIMUM_091)
    by = {(i.part, i.template): i for i in result.intervals if i.outcome == "success"}
    let_go = max(i.end for i in result.intervals if i.part == "actuator_screw_1" and i.arm == "manipulation")
    assert let_go < by[("actuator_screw_1", "drop_screw")].end
    assert by[("platter", "remove_component")].start == pytest.approx(by[("actuator_screw_1", "drop_screw")].end)
    assert by[("stray_screw_1", "unscrew")].start >= by[("platter", "drop_component")].end - 1e-9


def test_a_screw_is_loosened_while_a_component_beside_it_is_lifted(hdd_pack: Pack, cell: Cell) -> None:
    """A job of one arm reserves each later action's space when it is due: the actuator's job,
    decided first, reserves its lift alone, so the stray screw beside it is loosened meanwhile,
    and the screw's carry to the bin comes after the actuator's (the optimum's schedule, within
    0.1 %)."""
    result = _follow(hdd_pack, cell, dict(instances(92, 0, 4, 6))["stray_091"], OPTIMUM_091)
    by = {(i.part, i.template): i for i in result.intervals if i.outcome == "success"}
    unscrew, drop = by[("stray_screw_1", "unscrew")], by[("stray_screw_1", "drop_screw")]
    lift, carry = by[("actuator", "remove_component")], by[("actuator", "drop_component")]
    assert lift.start <= unscrew.start < lift.end and carry.end < unscrew.end
    assert drop.start >= carry.end
    assert result.makespan < 133.69 * 1.001


def test_a_job_goes_ahead_of_a_deferred_carry_it_will_not_stand_in(hdd_pack: Pack, cell: Cell) -> None:
    """The stray screw is loosened first, its carry to the bin deferred; the actuator's lift and
    carry, which cross that carry's space, go ahead of it while the screwdriver turns (its arm has
    a way home past the screwdriver), and the screw's carry waits for them. The run ends within
    0.1 % of the proven optimum."""
    result = _follow(hdd_pack, cell, dict(instances(92, 0, 4, 6))["stray_091"], STRAY_FIRST_091)
    by = {(i.part, i.template): i for i in result.intervals if i.outcome == "success"}
    unscrew, drop = by[("stray_screw_1", "unscrew")], by[("stray_screw_1", "drop_screw")]
    lift, carry = by[("actuator", "remove_component")], by[("actuator", "drop_component")]
    assert unscrew.start < lift.start and carry.end < unscrew.end  # both within the unscrew
    assert drop.start >= carry.end
    assert result.makespan < 133.69 * 1.001


@pytest.mark.parametrize("seed", range(4))
def test_deferring_jobs_never_leave_an_arm_waiting_for_ever(uncounted_hdd_pack: Pack, cell: Cell, seed: int) -> None:
    """Scenes of every kind a detector produces (a part of a drive: its pack expects no counts),
    with faults: every run ends with its parts removed or blocked for a fault, none for space no
    arm gave up, and passes the audit."""
    hdd_pack = uncounted_hdd_pack
    faults = FaultRates(failed_engagement=0.15, slip=0.05, lost_suction=0.1)
    for k, (name, scene) in enumerate(instances(14, seed, 8, 24)):
        executor = KinematicExecutor(KinematicSettings(seed=seed * 100 + k, faults=faults))
        executor.setup(cell)
        result = Scheduler(hdd_pack, cell, executor).run(scene)
        assert not [why for why in result.blocked.values() if STALLED in why], name
        assert set(result.removed) | set(result.blocked) | set(result.waiting) >= {p.id for p in scene.instances}
        audit = audit_run(hdd_pack, scene, cell, result.intervals)
        assert audit.passed, (name, [v.format() for v in audit.violations])


def test_the_next_hold_is_taken_while_the_held_screw_before_is_carried_off(hdd_pack: Pack, cell: Cell) -> None:
    """Actuator screws held one after another: the screwdriver carries each off part of the way
    alone, the holder lets go there and takes its next hold while the screw goes on to the bin, and
    the next held unscrew starts from the bin as the drop ends (no move home in between)."""
    scene = load_scene(SCENES / "l2_internals.yaml", hdd_pack)
    result = _run(hdd_pack, cell, scene)
    ops = sorted((i for i in result.intervals if i.template == "unscrew_held"), key=lambda i: i.start)
    assert len(ops) >= 3
    for before, after in itertools.pairwise(ops):
        drop = next(i for i in result.intervals if i.part == before.part and i.template == "drop_screw")
        let_go = next(i for i in result.intervals if i.held == before.action and i.role is Role.LET_GO)
        take = next(i for i in result.intervals if i.held == after.action and i.role is Role.TAKE_HOLD)
        assert let_go.end <= take.start + 1e-9 and take.start < drop.end  # the hold staged meanwhile
        assert after.start == pytest.approx(max(drop.end, take.end))
        assert not any(i.arm == before.arm and i.role is Role.RETREAT and drop.end <= i.start < after.start
                       for i in result.intervals)


def test_the_model_keeps_a_held_screws_move_off_the_part_in_its_job(hdd_pack: Pack, cell: Cell) -> None:
    """The CP-SAT model reads the job rule on its own: a held unscrew, the move off the part and
    the carry to the bin it moved onto are one unit of the screwdriver arm, run back to back."""
    pytest.importorskip("ortools")
    from egrap.cpsat import build_problem, schedule_violations

    scene = load_scene(SCENES / "l2_internals.yaml", hdd_pack)
    result = _run(hdd_pack, cell, scene)
    problem = build_problem("l2_internals", hdd_pack, cell, scene, result)
    assert schedule_violations(problem) == []
    held = [u for u in problem.units.values() if u.pieces[0].interval.template == "unscrew_held"]
    assert held and all([p.interval.role for p in u.pieces] == [Role.OPERATE, Role.TRANSIT, Role.OPERATE]
                        and u.pieces[2].interval.template == "drop_screw" for u in held)
