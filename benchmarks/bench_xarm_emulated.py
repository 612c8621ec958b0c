"""A full HDD teardown through the unmodified xArm SDK against two emulated controllers, against
the same teardown on the kinematic executor.

The cell is ``device_packs/cells/xarm_emulated.yaml`` with its controllers moved to loopback
addresses of this run's own (so it can run beside another emulated cell); the emulators are
served in this process, each arm's tool meeting the device model's ground truth, their clocks
``emulation.time_scale`` times faster than the wall clock. Both runs go through the loop in this
process (``egrap.teardown_run.run_in_folder``), same pack, device, seed and cell.

Printed: each run's wall time, their ratio against the target (at most 3x, from issue 28; a missed
target is printed ``MISSED``, not an error), the ratio of the makespans (the emulated controllers'
clock against the kinematic executor's simulated one: the cell's reduced speed caps every real
move, which the kinematic executor does not model), the emulated run's moves and SDK calls per arm
(each move the SDK waits for costs at least one of its 50 ms polls), the machine's load. Checked (exit 1
if not): both runs complete and pass the audit, and the emulators saw no command they do not know.
``--smoke``: the same run, one seed. Needs root (the SDK's command port is 502) or a lowered
``net.ipv4.ip_unprivileged_port_start``.

Run from the repository root::

    .venv/bin/python benchmarks/bench_xarm_emulated.py               # 3 seeds
    .venv/bin/python benchmarks/bench_xarm_emulated.py --smoke       # 1 seed, under a minute
"""
from __future__ import annotations

import argparse
import os
import tempfile
import time
from collections import Counter
from pathlib import Path

import _checkout  # noqa: F401  (first: this checkout's own code, installed or not)

from egrap.benchmark_checks import SMOKE_HELP, finish
from egrap.teardown_progress import Progress
from egrap.teardown_run import RunRecord, new_config, run_in_folder
from egrap.xarm_emulated import emulated_teardown, relocated_cell

TARGET_RATIO = 3.0
CELL = "xarm_emulated"


def quiet(line: str) -> None:
    """A run's progress lines are not printed here."""


def addresses() -> dict[str, str]:
    """Loopback addresses of this process's own for the cell's two arms."""
    base = f"127.{200 + os.getpid() % 50}.{os.getpid() // 50 % 250}"
    return {"tooling": f"{base}.2", "manipulation": f"{base}.3"}


def problems(name: str, record: RunRecord) -> list[str]:
    """What keeps ``record`` from being a complete, audited teardown."""
    found = [] if record.result.complete else [f"{name}: the teardown did not complete ({record.data['result']})"]
    audit = str(record.data.get("audit", ""))
    return found + ([] if audit.startswith("passed") else [f"{name}: the audit did not pass ({audit})"])


def one_seed(seed: int, cell: Path, scratch: Path) -> tuple[list[str], float, float]:
    """Both runs of ``seed``: printed; returns the failures and the wall-time and makespan ratios."""
    failures: list[str] = []
    walls: dict[str, float] = {}
    makespans: dict[str, float] = {}
    for executor in ("kinematic", "xarm"):
        config = new_config("hdd_3_5", None, seed, str(cell), executor, [])
        folder = scratch / f"{executor}-s{seed}"
        started = time.perf_counter()
        if executor == "xarm":
            record, served = emulated_teardown(config, folder, Progress(0.0, echo=quiet))
        else:
            record = run_in_folder(config, folder, Progress(0.0, echo=quiet), drawings=False, durable=False)
        walls[executor] = time.perf_counter() - started
        makespans[executor] = float(record.data["makespan_s"])
        failures += problems(f"seed {seed}, {executor}", record)
        print(f"seed {seed}, device {config['device']}, {executor:9s}: wall {walls[executor]:6.2f} s, "
              f"{record.data['result']}, audit {record.data.get('audit')}, makespan {record.data['makespan_s']:.1f} s "
              f"({'emulated controllers clock' if executor == 'xarm' else 'simulated'})")
    for name, received in served.received.items():
        calls = Counter(entry.what for entry in received.journal)
        print(f"    {name}: {calls['set_position']} moves, {sum(calls.values())} SDK commands on the wire "
              f"(most: {', '.join(f'{what} {n}' for what, n in calls.most_common(4))})")
        if received.unknown_registers:
            failures.append(f"seed {seed}: {name}'s emulator got registers it does not know: "
                            f"{sorted(received.unknown_registers)}")
    return failures, walls["xarm"] / walls["kinematic"], makespans["xarm"] / makespans["kinematic"]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--smoke", action="store_true", help=SMOKE_HELP)
    parser.add_argument("--seeds", type=int, default=3, help="seeds to run (default 3)")
    args = parser.parse_args()
    seeds = range(1, 2 if args.smoke else args.seeds + 1)
    load = os.getloadavg()
    print(f"hdd_3_5 teardown, xarm (unmodified SDK, emulated controllers) against kinematic; {os.cpu_count()} CPUs, "
          f"load average {load[0]:.2f} / {load[1]:.2f} / {load[2]:.2f}")
    failures: list[str] = []
    ratios: list[float] = []
    makespan_ratios: list[float] = []
    with tempfile.TemporaryDirectory() as scratch:
        cell = relocated_cell(CELL, addresses(), Path(scratch))
        for seed in seeds:
            found, ratio, makespan_ratio = one_seed(seed, cell, Path(scratch))
            failures += found
            ratios.append(ratio)
            makespan_ratios.append(makespan_ratio)
    worst = max(ratios)
    print(f"wall time xarm / kinematic: {', '.join(f'{r:.1f}x' for r in ratios)}; worst {worst:.1f}x "
          f"(target <= {TARGET_RATIO:g}x){'' if worst <= TARGET_RATIO else ' MISSED'}")
    print(f"makespan xarm (emulated controllers' clock) / kinematic (simulated): "
          f"{', '.join(f'{r:.1f}x' for r in makespan_ratios)}")
    return finish(failures)


if __name__ == "__main__":
    raise SystemExit(main())
