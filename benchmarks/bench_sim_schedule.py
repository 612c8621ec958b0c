"""Full three-layer teardown of each device model through the scheduler and the sim executor:
both arms on the concurrent protocol, on the pybullet world's one clock, headless.

Per model: wall time, simulated makespan, sim time / wall time, frames rendered (the
micro-camera's during fine alignment), wall seconds in rendering, stepping and IK, the
simulated layer times next to the paper's Table 3 (measured on the real cell), and the share of
the makespan where both arms work. Checks (exit 1 when one fails): every part removed, the
independent safety audit passes, no collision in the world. Target: at most 20 s wall per model
on the project's 2-core machine (printed, not asserted).

Run from the repository root::

    .venv/bin/python benchmarks/bench_sim_schedule.py           # the three models
    .venv/bin/python benchmarks/bench_sim_schedule.py --smoke   # seagate's lid layer only
"""
from __future__ import annotations

import argparse
import platform
import time
from dataclasses import replace

import _checkout  # noqa: F401  (first: this checkout's own code, installed or not)

from egrap.bench.paper import LAYER_TIMES
from egrap.benchmark_checks import SMOKE_HELP, finish
from engine.actions.roles import Role
from engine.audit.checks import audit_run
from engine.cell.loader import load_cell
from engine.cell.model import Cell
from engine.pack.loader import load_pack
from engine.pack.model import Pack
from engine.records import RunResult
from engine.scene.model import Scene
from engine.scheduling.scheduler import Scheduler
from executors.sim import SimExecutor
from sim.ground_truth import ground_truth_scene
from sim.model import load_device_model

TARGET_WALL_S = 20.0


def layer_times(pack: Pack, scene: Scene, run: RunResult) -> list[float]:
    """Simulated seconds per layer: a layer ends with the last interval on one of its parts (the
    flip counts to the last layer of the side it leaves)."""
    label_of = {p.id: p.label for p in scene.instances}
    ends: dict[str, float] = {}
    for interval in run.intervals:
        if interval.part is not None:
            layer = pack.labels[label_of[interval.part]].layer
        else:
            layer = next((lay.name for lay in reversed(pack.layers) if lay.side == interval.from_side), "")
        ends[layer] = max(ends.get(layer, 0.0), interval.end)
    times, previous = [], 0.0
    for layer in (lay.name for lay in pack.layers if lay.name in ends):
        times.append(ends[layer] - previous)
        previous = ends[layer]
    return times


def both_arms_share(run: RunResult) -> float:
    """The share of the makespan in which both arms are busy (holding counts as busy)."""
    by_arm: dict[str, list[tuple[float, float]]] = {}
    for i in run.intervals:
        by_arm.setdefault(i.arm, []).append((i.start, i.end))
    spans = list(by_arm.values())
    if len(spans) < 2 or run.makespan <= 0:
        return 0.0
    both = sum(max(0.0, min(a1, b1) - max(a0, b0)) for a0, a1 in spans[0] for b0, b1 in spans[1])
    return both / run.makespan


def working_together(run: RunResult, start: float, end: float) -> float:
    """Seconds between ``start`` and ``end`` in which both arms work: an interval that is neither a
    hold piece (taking hold, holding, letting go) nor a move home out of the other arm's way."""
    by_arm: dict[str, list[tuple[float, float]]] = {}
    for i in run.intervals:
        if not i.role.is_hold and i.role is not Role.RETREAT and i.end > start and i.start < end:
            by_arm.setdefault(i.arm, []).append((max(i.start, start), min(i.end, end)))
    spans = list(by_arm.values())
    if len(spans) < 2:
        return 0.0
    return sum(max(0.0, min(a1, b1) - max(a0, b0)) for a0, a1 in spans[0] for b0, b1 in spans[1])


def run_model(pack: Pack, cell: Cell, name: str, smoke: bool) -> tuple[dict[str, object], list[str]]:
    model = load_device_model(name, pack)
    scene = ground_truth_scene(model, pack, cell)
    if smoke:  # the lid layer only
        first = pack.layers[0].name
        scene = replace(scene, instances=tuple(p for p in scene.instances if pack.labels[p.label].layer == first))
    started = time.perf_counter()
    with SimExecutor(name) as executor:
        executor.setup(cell)
        run = Scheduler(pack, cell, executor).run(scene)
        world = executor.world
        assert world is not None
        timers, collisions = world.timers, list(world.collisions)
    wall = time.perf_counter() - started
    problems = [] if run.complete else [f"{name}: {run.summary()}"]
    problems += [f"{name}: audit: {v.format()}" for v in audit_run(pack, scene, cell, run.intervals).violations]
    problems += [f"{name}: collision: {c.describe()}" for c in collisions]
    layers = layer_times(pack, scene, run)
    l2_from = layers[0] if len(layers) > 1 else 0.0
    l2_share = working_together(run, l2_from, l2_from + layers[1]) / layers[1] if len(layers) > 1 else 0.0
    figures = {"model": name, "wall": wall, "makespan": run.makespan, "frames": timers.frames,
               "render": timers.render, "step": timers.step, "ik": timers.ik, "layers": layers,
               "both": both_arms_share(run), "l2_working": l2_share,
               "holds": sum(i.role is Role.HOLDING for i in run.intervals)}
    return figures, problems


def print_model(r: dict[str, object], smoke: bool) -> None:
    wall, makespan = float(r["wall"]), float(r["makespan"])  # type: ignore[arg-type]
    print(f"\n{r['model']}: wall {wall:.1f} s (measured; target <= {TARGET_WALL_S:.0f} s "
          f"{'met' if wall <= TARGET_WALL_S else 'MISSED'}), makespan {makespan:.1f} s (simulated), "
          f"sim/wall {makespan / wall:.0f}x, {r['frames']} frames")
    print(f"  wall in rendering {r['render']:.2f} s, stepping {r['step']:.2f} s, IK {r['ik']:.2f} s; "
          f"both arms busy {100 * float(r['both']):.0f}% of the makespan")  # type: ignore[arg-type]
    if smoke:
        return
    paper = LAYER_TIMES[str(r["model"])]
    print("  layer   sim (min, simulated)   paper Table 3 (min, measured)")
    for layer, s, p in zip(("L1", "L2", "L3"), r["layers"], paper, strict=True):  # type: ignore[call-overload]
        print(f"  {layer}      {s / 60:5.1f}                  {p:5.1f}")
    print(f"  both arms working (not holding, not going home) {100 * float(r['l2_working']):.1f}% of L2 "  # type: ignore[arg-type]
          f"(target >= 15%)")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--smoke", action="store_true", help=SMOKE_HELP)
    args = parser.parse_args(argv)
    pack, cell = load_pack("hdd_3_5"), load_cell()
    print(f"eGRAP scheduled teardown in the sim: pack {pack.name}, cell '{cell.name}', Python "
          f"{platform.python_version()}; makespans and layer times simulated, wall times measured")
    failures: list[str] = []
    for name in ("seagate",) if args.smoke else tuple(LAYER_TIMES):
        figures, problems = run_model(pack, cell, name, args.smoke)
        print_model(figures, args.smoke)
        failures += problems
    return finish(failures)


if __name__ == "__main__":
    raise SystemExit(main())
