"""engine.audit.quality's lower bound is a bound: no valid order of the same actions beats it."""
from __future__ import annotations

import random
import shutil
from pathlib import Path
from typing import Any

import pytest

from egrap.scene_generators.random_hdd import KINDS, random_scene
from engine.audit.quality import measure_quality, min_assignment
from engine.cell.loader import load_cell
from engine.cell.model import Cell
from engine.pack.loader import load_pack
from engine.pack.model import Pack
from engine.records import RunResult
from engine.scene.loader import load_scene
from engine.scene.model import PartInstance, Scene
from engine.scheduling.doubles import FarthestFirst
from engine.scheduling.scheduler import Scheduler
from executors.kinematic import FaultRates, KinematicExecutor, KinematicSettings
from tests.conftest import REPO

# CP-SAT's deterministic time per solve, one worker: the same search, so the same proofs, on any machine and
# load. The five optima it proves take at most 0.33 units (0.3-9 s wall on a shared 2-core machine).
WORK = 1.0


@pytest.fixture(scope="module")
def cell() -> Cell:
    return load_cell()


def _run(pack: Pack, cell: Cell, scene: Scene, **settings: Any) -> RunResult:
    executor = KinematicExecutor(KinematicSettings(**settings))
    executor.setup(cell)
    return Scheduler(pack, cell, executor).run(scene)


@pytest.mark.parametrize("seed", range(len(KINDS)))
def test_the_bound_never_exceeds_the_runs_own_makespan(hdd_pack: Pack, cell: Cell, seed: int) -> None:
    rng = random.Random(seed)
    scene = random_scene(rng, KINDS[seed], rng.randint(4, 12))
    faults = FaultRates(failed_engagement=0.15, lost_suction=0.1)
    for settings in ({}, {"seed": seed, "faults": faults}):
        result = _run(hdd_pack, cell, scene, **settings)
        quality = measure_quality(result.intervals, result.edges, cell, result.moves)
        assert 0 < quality.lower_bound <= quality.makespan + 1e-9


def test_the_bound_of_a_poor_run_lies_below_a_better_schedule(hdd_pack: Pack, cell: Cell) -> None:
    """The bound of the run's own durations calls a needlessly long order optimal (1.000); the
    bound from travel no order can beat lies below the better schedule."""
    screws = tuple(PartInstance.make(f"s{k}", "screw", (x, y, 0.027), (0.006, 0.006))
                   for k, (x, y) in enumerate([(0.05, -0.04), (-0.06, -0.02), (0.0, 0.04), (0.06, 0.04)]))
    scene = Scene(screws, "top")
    executor = KinematicExecutor()
    executor.setup(cell)
    poor = Scheduler(hdd_pack, cell, executor, decisions=FarthestFirst).run(scene)
    better = _run(hdd_pack, cell, scene)
    assert better.makespan < poor.makespan - 0.1
    own_durations = measure_quality(poor.intervals, poor.edges, cell)
    assert own_durations.ratio == pytest.approx(1.0)  # "optimal", though a shorter schedule exists
    any_order = measure_quality(poor.intervals, poor.edges, cell, poor.moves)
    assert any_order.lower_bound <= better.makespan + 1e-9 and any_order.ratio > 1.0


@pytest.mark.slow
def test_the_bound_lies_below_every_schedule_cp_sat_finds(hdd_pack: Pack, cell: Cell) -> None:
    pytest.importorskip("ortools")
    from egrap.cpsat import build_problem, schedule_violations, solve

    rng = random.Random(1)
    proven = 0
    for kind in KINDS:
        scene = random_scene(rng, kind, rng.randint(1, 3))
        result = _run(hdd_pack, cell, scene)
        bound = measure_quality(result.intervals, result.edges, cell, result.moves).lower_bound
        problem = build_problem(kind, hdd_pack, cell, scene, result)
        assert schedule_violations(problem) == []  # the model admits the scheduler's own schedule
        solution = solve(problem, time_limit=None, workers=1, seed=0, work_limit=WORK)
        assert solution.best is not None
        assert bound <= solution.best + 0.01  # times are rounded to 1 ms in the model
        assert solution.best <= result.makespan + 0.01
        proven += solution.optimal
    assert proven >= len(KINDS) // 2  # 5 of 7 are proven optimal (the other two take over 12 units)


def test_the_assignment_gives_each_row_its_own_column() -> None:
    inf = float("inf")
    assert min_assignment([[4, 1, 3], [2, 0, 5], [3, 2, 2]]) == 5  # 1 + 2 + 2
    assert min_assignment([[inf, 1], [1, inf]]) == 2
    assert min_assignment([[0]]) == 0


def test_the_bound_counts_the_stretch_an_arm_cannot_fill(tmp_path: Path) -> None:
    """On the laptop, every internal screw waits for the base cover and the battery plug, which only
    the manipulation arm can take: the tooling arm's screws before and after that stretch cannot
    overlap it. The bound counts it (and the tool changes before the work they are for), so it lies
    above the longest arm's load plus the least tail alone (173.9 s on this run), and below the run.
    The laptop as it was when its heat-sink screws were dropped one by one (now captive, they leave
    with the heat sink and the tooling arm's load no longer straddles the stretch)."""
    shutil.copytree(REPO / "device_packs" / "laptop_14", tmp_path / "laptop_14")
    pack_file = tmp_path / "laptop_14" / "pack.yaml"
    dropped = pack_file.read_text().replace("    actions: [unscrew_ph0]\n", "    actions: [unscrew_ph0, drop_screw]\n")
    assert dropped != pack_file.read_text()
    pack_file.write_text(dropped)
    pack, laptop_cell = load_pack(pack_file), load_cell(REPO / "device_packs" / "cells" / "laptop_cell.yaml")
    scene = load_scene(REPO / "device_packs" / "laptop_14" / "scenes" / "full_teardown.yaml", pack)
    result = _run(pack, laptop_cell, scene)
    quality = measure_quality(result.intervals, result.edges, laptop_cell, result.moves)
    assert 185.0 < quality.lower_bound <= quality.makespan


def test_one_after_another_takes_the_best_set_of_heads_lengths_and_tails() -> None:
    from egrap.cpsat.bounds import one_after_another

    def nothing(names: object) -> int:
        return 0

    # all three: 0 + 15 + 0; the two late ones: 10 + 10 + 10 (Carlier's set beats the whole)
    jobs = [(0, 5, 0, "a"), (10, 5, 10, "b"), (10, 5, 12, "c")]
    assert one_after_another(jobs, nothing) == 30
    # the whole set of a threshold also pays what its arrivals cost beyond the cheapest
    assert one_after_another([(0, 5, 0, "a"), (0, 5, 0, "b")], lambda names: 3 if len(names) == 2 else 0) == 13


def test_the_models_implied_bounds_hold_for_the_run_and_say_more_than_an_arms_load(hdd_pack: Pack,
                                                                                   cell: Cell) -> None:
    """The redundant bounds the CP-SAT model is given: every piece of the scheduler's own run starts
    no sooner than its head and leaves at least its tail; the makespan bound lies below the run and
    above each arm's least load; the arrivals the run's units paid are no less than the assignment's."""
    pytest.importorskip("ortools")
    from egrap.cpsat import SCALE, build_problem, implied_bounds
    from egrap.cpsat.arcs import retreat_ticks, travel_ticks
    from egrap.cpsat.bounds import Arrivals, least_lengths

    rng = random.Random(4)
    scene = random_scene(rng, "mixed", 10)
    result = _run(hdd_pack, cell, scene)
    problem = build_problem("mixed", hdd_pack, cell, scene, result)
    bounds = implied_bounds(problem)
    end = round(result.makespan * SCALE)
    for name, piece in problem.pieces.items():
        assert bounds.head[name] <= round(piece.start * SCALE)
        assert round((piece.start + piece.duration) * SCALE) + bounds.tail[name] <= end
    travel = travel_ticks(problem)
    least = least_lengths(problem, travel)
    loads = [sum(least[n] for n, p in problem.pieces.items() if p.arm == arm) for arm in cell.arms]
    assert max(loads) < bounds.makespan <= end
    arrivals = Arrivals(problem, travel, retreat_ticks(problem))
    for arm in cell.arms:
        mine = [u for u in problem.units.values() if u.arm == arm]
        paid = sum(round((u.pieces[0].duration - u.pieces[0].own) * SCALE) for u in mine)
        retreated = sum(round(r.duration * SCALE) for u, r in problem.retreats.items() if problem.units[u].arm == arm)
        cheapest = sum(arrivals.cheapest[u.name] for u in mine)
        names = frozenset(u.name for u in mine)
        assert cheapest + arrivals.surplus(names) <= paid + len(mine)  # 1 ms rounding each
        assert cheapest + arrivals.surplus(names, retreats=True) <= paid + retreated + 2 * len(mine)


def test_a_run_that_starts_a_piece_before_its_head_breaks_the_model(hdd_pack: Pack, cell: Cell) -> None:
    pytest.importorskip("ortools")
    from egrap.cpsat import SCALE, build_problem, implied_bounds, schedule_violations

    rng = random.Random(4)
    scene = random_scene(rng, "mixed", 10)
    result = _run(hdd_pack, cell, scene)
    problem = build_problem("mixed", hdd_pack, cell, scene, result)
    bounds = implied_bounds(problem)
    name = max(problem.pieces, key=lambda n: bounds.head[n])
    problem.pieces[name].start = bounds.head[name] / SCALE - 1.0
    assert any("before its implied earliest start" in v for v in schedule_violations(problem))
