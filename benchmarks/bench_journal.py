"""What the run journal costs a teardown: the kinematic HDD teardown's loop with no journal, with
the journal as ``egrap teardown`` keeps it for an executor that rebuilds its device from the journal
(each line handed to the OS, the file synced at the end) and as it keeps it on a real cell (each
line fsync'd), in pairs run in turn so that a drifting machine moves both alike.

Printed: each variant's median loop time, the overhead of each journal over the loop in ms and as
a share of the whole ``egrap teardown --executor kinematic`` command's wall time (the issue's
target: under 2 %; a missed target is printed ``MISSED``). Checked (exit 1 if not): every run is
complete and its journal reads back to the removals the run made, in order. The times are
measured on this machine; the teardown is simulated (kinematic executor, oracle scanner).

Run from the repository root::

    .venv/bin/python benchmarks/bench_journal.py              # 15 pairs, about a minute
    .venv/bin/python benchmarks/bench_journal.py --smoke      # 2 pairs, seconds
"""
from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _checkout  # noqa: F401  (first: this checkout's own code, installed or not)

from egrap.benchmark_checks import ROOT, SMOKE_HELP, finish
from egrap.teardown_run import build_executor, new_config
from engine.cell.loader import load_cell
from engine.defaults import DEFAULT_CELL
from engine.loop.journal import JOURNAL_NAME, JOURNAL_VERSION, Journal, read_journal
from engine.loop.teardown import run_teardown
from engine.pack.loader import load_pack
from engine.scene.sides import sides_in_order

PACK, DEVICE, SEED = "hdd_3_5", "samsung", 5
TARGET_PCT = 2.0
VARIANTS = ("no journal", "journal, synced at the end", "journal, every line fsync'd")


def loop_seconds(variant: str, scratch: Path, failures: list[str]) -> float:
    """One kinematic teardown's loop with the journal ``variant`` keeps; a run that is incomplete
    or whose journal does not read back to its removals is a failure."""
    config = new_config(PACK, DEVICE, SEED, DEFAULT_CELL, "kinematic", [], scanner="oracle")
    pack, cell = load_pack(PACK), load_cell(DEFAULT_CELL)
    backend, scanner = build_executor(config, pack, cell)
    path = scratch / JOURNAL_NAME
    path.unlink(missing_ok=True)
    journal = None if variant == VARIANTS[0] else Journal(path, durable=variant == VARIANTS[2]).open()
    if journal is not None:
        journal.write("run", version=JOURNAL_VERSION, config=config, side=sides_in_order(pack)[0])
    started = time.perf_counter()
    try:
        result = run_teardown(pack, cell, backend, scanner, listener=journal)
        if journal is not None:
            journal.close()
        elapsed = time.perf_counter() - started
    finally:
        backend.shutdown()
    if not result.complete:
        failures.append(f"{variant}: the teardown is incomplete: {result.stopped}")
    if journal is not None and read_journal(path).removed != list(result.removed):
        failures.append(f"{variant}: the journal does not read back to the run's removals")
    return elapsed


def command_seconds() -> float:
    """The wall time of the whole command a user runs (its start-up and outputs included)."""
    with tempfile.TemporaryDirectory() as scratch:
        started = time.perf_counter()
        subprocess.run([sys.executable, "-m", "egrap", "teardown", "--pack", PACK, "--device", DEVICE, "--seed",
                        str(SEED), "--executor", "kinematic", "--no-live", "--run-dir", str(Path(scratch) / "run")],
                       cwd=ROOT, check=True, capture_output=True)
        return time.perf_counter() - started


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--smoke", action="store_true", help=SMOKE_HELP)
    parser.add_argument("--pairs", type=int, default=15, help="runs of each variant, in turn (default 15)")
    args = parser.parse_args()
    pairs = 2 if args.smoke else args.pairs
    failures: list[str] = []
    times: dict[str, list[float]] = {v: [] for v in VARIANTS}
    with tempfile.TemporaryDirectory() as scratch:
        loop_seconds(VARIANTS[0], Path(scratch), failures)  # warm-up: imports, first compiles
        for n in range(pairs):
            for variant in VARIANTS if n % 2 == 0 else reversed(VARIANTS):
                times[variant].append(loop_seconds(variant, Path(scratch), failures))
    whole = command_seconds()
    bare = statistics.median(times[VARIANTS[0]])
    print(f"kinematic teardown of {PACK} {DEVICE} seed {SEED} (simulated), {pairs} runs of each variant in turn; "
          f"times measured on this machine")
    print(f"  the whole egrap teardown command: {whole:.2f} s wall")
    for variant in VARIANTS:
        median = statistics.median(times[variant])
        line = f"  {variant:<30} loop {1000 * median:7.1f} ms (median)"
        if variant != VARIANTS[0]:
            extra = median - bare
            share = 100 * extra / whole
            met = "met" if share < TARGET_PCT else "MISSED"
            line += f", {1000 * extra:+.1f} ms: {share:.2f} % of the command (target < {TARGET_PCT:g} %: {met})"
        print(line)
    return finish(failures)


if __name__ == "__main__":
    sys.exit(main())
