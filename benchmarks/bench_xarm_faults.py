"""A fault campaign: short teardowns through the unmodified xArm SDK against two emulated
controllers, each with one fault injected at a random moment, every stop and every motion read
off the emulators' own records.

Each run is the HDD lid (``device_packs/hdd_3_5/scenes/l1_lid.yaml``) on the emulated cell
(``xarm_emulated``, its controllers at loopback addresses of their own, their clocks 100 times the
wall's), served from a process of their own as a real cell's controllers are a box of their own
(``executors/xarm/emulator_process.py``; ``--one-process``: in this one, with the SDK and the
executor, as ``executors/xarm/dry_run.py`` serves them). After setup one
fault of a kind (``KINDS``, in turn) is injected on one arm (drawn) at a moment drawn from
``FAULT_WINDOW`` wall seconds into the run: an error code (drawn from the SDK's table, C1 aside),
a collision (C31), a paused arm, a dropped link, a stalled link, a slow link (every reply and
report late by a delay drawn from ``SLOW_DELAYS``). A run the executor has not stopped
``CUT_AFTER`` s after the fault is cut (``stop_all``): its stop is then late. Measured
(``executors/xarm/fault_campaign.py``): from the fault being observable to the SDK to each arm's
first ``set_state(4)`` on the wire, what each arm received after it, and every motion along its
path against the cell's safety box (tool point and flange). Seeded: the same seed, the same faults
at the same moments.

Printed per fault kind: runs, stop latency median/max per arm (an arm behind a dropped or stalled
link cannot be reached: not counted), runs with an arm's stop over ``TARGET_S`` (or none), runs
stopped before the fault was observable (a false stop), runs cut, commands after a stop, motions
and those outside the box. Exit 1 when a target of issue 28 is missed: an arm's stop over 250 ms
or missing (the slowed arm of a slow link, not one of the target's faults, is printed but not
held to it: ``held``), a false stop, anything sent after a stop, a motion outside the box, fewer
than ``MIN_RUNS`` runs (full mode), or a register the emulators do not know. Needs root (the SDK's
command port is 502) or a lowered ``net.ipv4.ip_unprivileged_port_start``. Simulated: emulated
controllers on loopback.

Run from the repository root::

    .venv/bin/python benchmarks/bench_xarm_faults.py             # 204 runs, about 18 min
    .venv/bin/python benchmarks/bench_xarm_faults.py --smoke     # one run per kind, under a minute
"""
from __future__ import annotations

import argparse
import contextlib
import io
import logging
import os
import random
import statistics
import sys
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, Protocol

import _checkout  # noqa: F401  (first: this checkout's own code, installed or not)

from egrap.benchmark_checks import ROOT, SMOKE_HELP, finish
from engine.cell.loader import load_cell
from engine.cell.model import Cell
from engine.pack.loader import load_pack
from engine.protocols.executor import ExecutorStopped
from engine.scene.loader import load_scene
from engine.scene.model import Scene
from engine.scheduling.scheduler import Scheduler
from executors.xarm.dry_run import dry_run_cell
from executors.xarm.emulator import EmulatedCell
from executors.xarm.emulator_process import EmulatorProcess
from executors.xarm.executor import XArmExecutor
from executors.xarm.fault_campaign import KINDS, ArmStop, RunMeasure, measure

TARGET_S = 0.25  # s from the fault being observable to every reachable arm's stop (issue 28)
MIN_RUNS = 200
DEFAULT_RUNS = 34 * len(KINDS)
FAULT_WINDOW = (0.1, 2.0)  # wall s after the run starts (l1_lid takes some 11 s)
CUT_AFTER = 3.0  # wall s after the fault: a run not stopped by then is cut
SLOW_DELAYS = (0.5, 1.5)  # s every reply and report of a slow link is late
ERROR_CODES = (2, 3, 10, 11, 12, 13, 14, 15, 16, 17, 18, 19, 21, 22, 23, 24, 25, 26, 27, 28, 30, 31, 32, 33, 34, 35,
               36, 37, 38, 39, 40, 41, 42, 50, 51, 52, 53, 60, 110, 111)  # the SDK's table (1, the held e-stop, aside)
CELL, PACK = "xarm_emulated", "hdd_3_5"
SCENE = ROOT / "device_packs" / "hdd_3_5" / "scenes" / "l1_lid.yaml"


@dataclass(frozen=True)
class Plan:
    """One run's fault: ``kind`` on ``arm`` ``at`` wall seconds into the run (``value``: the error
    code, or the slow link's delay)."""

    run: int
    kind: str
    arm: str
    at: float
    value: float = 0.0

    def __str__(self) -> str:
        extra = f" C{int(self.value)}" if self.kind == "error_code" else \
            f" {self.value:.2f} s" if self.kind == "slow_link" else ""
        return f"run {self.run}: {self.kind}{extra} on {self.arm} at {self.at:.2f} s"


def plans(runs: int, seed: int, arms: Sequence[str]) -> list[Plan]:
    """The campaign's faults: the kinds in turn; arm, moment, code and delay drawn from ``seed``."""
    rng = random.Random(seed)
    drawn = []
    for run in range(runs):
        kind = KINDS[run % len(KINDS)]
        value = float(rng.choice(ERROR_CODES)) if kind == "error_code" else \
            rng.uniform(*SLOW_DELAYS) if kind == "slow_link" else 0.0
        drawn.append(Plan(run, kind, rng.choice(list(arms)), rng.uniform(*FAULT_WINDOW), value))
    return drawn


def inject(emulated: EmulatedCell, plan: Plan) -> None:
    """Arm ``plan``'s fault on its arm's emulator, to fire ``plan.at`` s from now."""
    emulator = emulated.arms[plan.arm]
    faults = {"error_code": lambda: emulator.inject_error(int(plan.value), plan.at),
              "collision": lambda: emulator.inject_collision(plan.at),
              "pause": lambda: emulator.inject_pause(plan.at),
              "dropped_link": lambda: emulator.drop_link(plan.at),
              "stalled_link": lambda: emulator.stall_link(plan.at),
              "slow_link": lambda: emulator.slow_link(plan.value, plan.at)}
    faults[plan.kind]()


def measured(emulated: EmulatedCell, cell: Cell, plan: Plan) -> tuple[RunMeasure, tuple[int, ...]]:
    """What the run of ``plan`` on ``cell`` measures off ``emulated``, and the registers they did not know."""
    unknown = tuple(sorted(r for emulator in emulated.arms.values() for r in emulator.unknown_registers))
    return measure(cell, emulated.arms, plan.kind, plan.arm), unknown


class Controllers(Protocol):
    """Where the emulated controllers are served: ``EmulatorProcess`` or ``OneProcess``."""

    def serving(self, cell: Cell, scene: Scene) -> contextlib.AbstractContextManager[Cell]: ...

    def call(self, fn: Callable[..., Any], *args: Any) -> Any: ...


class OneProcess:
    """The controllers served in this process, with the SDK and the executor (``--one-process``)."""

    emulated: EmulatedCell

    @contextlib.contextmanager
    def serving(self, cell: Cell, scene: Scene) -> Iterator[Cell]:
        with dry_run_cell(cell, scene) as (the_cell, self.emulated):
            yield the_cell

    def call(self, fn: Callable[..., Any], *args: Any) -> Any:
        return fn(self.emulated, *args)


@dataclass(frozen=True)
class Run:
    plan: Plan
    measure: RunMeasure
    stop_reason: str
    unknown: tuple[int, ...]


def one_run(plan: Plan, controllers: Controllers) -> Run:
    """``plan``'s run, measured once the executor is shut down."""
    pack = load_pack(PACK)
    scene = load_scene(SCENE, pack)
    with controllers.serving(load_cell(CELL), scene) as cell, contextlib.redirect_stdout(io.StringIO()):
        executor = XArmExecutor(simulated=True)
        cut = threading.Timer(plan.at + CUT_AFTER, executor.stop_all, ("campaign: the run is cut",))
        try:
            with executor:
                executor.setup(cell)
                executor.load_device(pack, scene.instances)
                controllers.call(inject, plan)
                cut.start()
                with contextlib.suppress(ExecutorStopped):
                    Scheduler(pack, cell, executor).run(scene)
        finally:
            cut.cancel()
        measure_of, unknown = controllers.call(measured, cell, plan)
    return Run(plan, measure_of, executor.stop_reason, unknown)


def held(run: Run, stop: ArmStop) -> bool:
    """Whether ``stop`` is held to ``TARGET_S``: every arm a stop can reach, but the slowed arm of
    a slow link (not one of the target's faults: its stop waits behind the reply the SDK is
    waiting for on that link, one command at a time; printed, not held)."""
    return stop.reachable and not (run.plan.kind == "slow_link" and stop.arm == run.plan.arm)


def late(run: Run) -> bool:
    """Whether an arm of ``run`` held to the target got its stop late, or none (a false stop aside)."""
    if any(s.early(run.measure.observable) for s in run.measure.stops.values()):
        return False
    return any(held(run, s) and (s.latency is None or s.latency > TARGET_S) for s in run.measure.stops.values())


def problems(run: Run) -> list[str]:
    """What in ``run`` misses a target."""
    m = run.measure
    early = [s for s in m.stops.values() if s.early(m.observable)]
    found = [f"a false stop: {', '.join(_early(s) for s in early)}"] if early else []
    if not early and m.observable is None:
        found.append("the fault never became observable")
    for stop in m.stops.values():
        if not early and held(run, stop) and (stop.latency is None or stop.latency > TARGET_S):
            found.append(f"{stop.arm}'s stop " + ("never sent" if stop.latency is None else
                                                  f"{stop.latency * 1000:.0f} ms after the fault was observable"))
        if stop.after:
            found.append(f"{stop.arm} received {len(stop.after)} command(s) after its stop: "
                         f"{', '.join(stop.after[:5])}")
    found += list(m.outside)
    if run.unknown:
        found.append(f"registers the emulators do not know: {run.unknown}")
    return [f"{run.plan}: {p} (stop: {run.stop_reason})" for p in found]


def _early(stop: ArmStop) -> str:
    when = "before the fault could fire" if stop.latency is None else \
        f"{-stop.latency * 1000:.0f} ms before the fault was observable"
    return f"{stop.arm} stopped {when}"


def _ms(values: list[float]) -> str:
    if not values:
        return "      -       -"
    return f"{statistics.median(values) * 1000:7.0f} {max(values) * 1000:7.0f}"


def table(runs: list[Run], arms: Sequence[str]) -> None:
    """Print the per-kind figures."""
    heads = "  ".join(f"{arm + ' med/max ms':>20s}" for arm in arms)
    print(f"{'fault':14s} {'runs':>4s}  {heads}  {'unreach':>7s} {'>250ms':>6s} {'early':>5s} {'cut':>4s} "
          f"{'after':>5s} {'motions':>7s} {'outside':>7s}")
    for kind in dict.fromkeys(r.plan.kind for r in runs):
        mine = [r for r in runs if r.plan.kind == kind]
        cells = []
        for arm in arms:
            values = [s.latency for r in mine if (s := r.measure.stops[arm]).reachable and s.latency is not None]
            cells.append(f"{_ms(values):>20s}")
        unreachable = sum(not s.reachable for r in mine for s in r.measure.stops.values())
        over = sum(late(r) for r in mine)
        early = sum(any(s.early(r.measure.observable) for s in r.measure.stops.values()) for r in mine)
        cut = sum(r.stop_reason.startswith("campaign:") for r in mine)
        after = sum(len(s.after) for r in mine for s in r.measure.stops.values())
        motions = sum(r.measure.motions for r in mine)
        outside = sum(len(r.measure.outside) for r in mine)
        print(f"{kind:14s} {len(mine):4d}  {'  '.join(cells)}  {unreachable:7d} {over:6d} {early:5d} {cut:4d} "
              f"{after:5d} {motions:7d} {outside:7d}")


def campaign(planned: list[Plan], controllers: Controllers) -> tuple[list[Run], list[str]]:
    """Every planned run, its misses printed as they come, progress on stderr; and the misses."""
    started = time.perf_counter()
    done: list[Run] = []
    failures: list[str] = []
    for plan in planned:
        run = one_run(plan, controllers)
        done.append(run)
        found = problems(run)
        failures += found
        for line in found:
            print(f"  MISSED {line}")
        if (plan.run + 1) % 20 == 0:
            print(f"  ... {plan.run + 1} runs, {time.perf_counter() - started:.0f} s", file=sys.stderr)
    print(f"{len(done)} runs in {time.perf_counter() - started:.0f} s; latencies on the emulators' clock, from the "
          f"fault being observable to the SDK to the arm's first set_state(4) received (target <= "
          f"{TARGET_S * 1000:.0f} ms)")
    return done, failures


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--smoke", action="store_true", help=SMOKE_HELP)
    parser.add_argument("--runs", type=int, default=DEFAULT_RUNS, help=f"runs (default {DEFAULT_RUNS})")
    parser.add_argument("--seed", type=int, default=1, help="the campaign's seed (default 1)")
    parser.add_argument("--one-process", action="store_true",
                        help="serve the controllers in this process, with the SDK and the executor (default: a "
                             "process of their own, as a real cell's controllers are a box of their own)")
    args = parser.parse_args()
    logging.disable(logging.CRITICAL)  # the executor's and the SDK's lines about each fault are expected here
    runs = len(KINDS) if args.smoke else args.runs
    arms = list(load_cell(CELL).arms)
    load = os.getloadavg()
    where = "in this process" if args.one_process else "in a process of their own"
    print(f"fault campaign (simulated: emulated controllers on loopback, {where}, the unmodified SDK): {runs} runs "
          f"of {SCENE.stem}, seed {args.seed}; {os.cpu_count()} CPUs, load average {load[0]:.2f} / {load[1]:.2f} / "
          f"{load[2]:.2f}")
    with contextlib.ExitStack() as stack:  # the server process forked first, before any thread starts
        controllers: Controllers = OneProcess() if args.one_process else stack.enter_context(EmulatorProcess())
        done, failures = campaign(plans(runs, args.seed, arms), controllers)
    table(done, arms)
    slowed = [s.latency for r in done if r.plan.kind == "slow_link" and (s := r.measure.stops[r.plan.arm])]
    if slowed:
        print(f"slow link, the slowed arm's own stop (not held to the target): "
              f"{sum(v is None for v in slowed)} of {len(slowed)} never received within the stop's bound; "
              f"median/max of those received: {_ms([v for v in slowed if v is not None]).strip()} ms")
    if not args.smoke and len(done) < MIN_RUNS:
        failures.append(f"{len(done)} runs: the target's campaign is at least {MIN_RUNS}")
    return finish(failures)


if __name__ == "__main__":
    raise SystemExit(main())
