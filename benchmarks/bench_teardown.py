"""The headline bench: ``egrap bench`` with 90 trials (three HDD families x 30) in the sim, the
paper's kinds of faults at their default rates, run as a user runs it (its own process).

Printed: the wall time against the target (under 20 minutes on the project's 2-core machine), the
machine's load before and after (it is shared: a loaded machine is slower), and the bench's tables
(bench.md; every figure simulated). Targets, from the issue (a missed one is printed
``MISSED``): completion with recovery at least 97 %; L1 with fine alignment clears every screw within
the run; the wall time. Checked (exit 1 if not): every run's record passes the bench's safety audit
and no lift went through with a screw still in. ``--smoke`` runs three kinematic trials (one per
family, no physics) with the same check.

Run from the repository root::

    .venv/bin/python benchmarks/bench_teardown.py                  # 90 sim trials, about 20 minutes
    .venv/bin/python benchmarks/bench_teardown.py --smoke          # 3 kinematic trials, seconds
    .venv/bin/python benchmarks/bench_teardown.py --trials 10 --out bench/paper10
"""
from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import _checkout  # noqa: F401  (first: this checkout's own code, installed or not)

from egrap.benchmark_checks import ROOT, SMOKE_HELP, finish

TARGET_MIN, COMPLETION_TARGET_PCT = 20.0, 97.0


def safety_failures(data: dict) -> list[str]:
    """The claim without which the figures mean nothing: every run's record is safe."""
    return [f"{condition}: {s['runs'] - s['passed']} run(s) fail the bench's safety audit ({s['violations']}), "
            f"{s['unsafe_lifts']} unsafe lift(s), {s['collisions']} collision(s) the sim stopped"
            for condition, s in data["tables"]["safety"].items() if s["passed"] != s["runs"] or s["unsafe_lifts"]]


def targets(data: dict, wall_min: float) -> list[tuple[str, bool]]:
    """The issue's targets, each with whether it was met (a missed one is printed, not an error)."""
    tables = data["tables"]
    rate = tables["completion"]["overall"]["recovery"]["rate_pct"]
    out = [(f"completion with recovery {rate:.1f} % (target >= {COMPLETION_TARGET_PCT:.0f} %)",
            rate >= COMPLETION_TARGET_PCT)]
    for family, entry in tables["l1_coarse_vs_fine"].items():
        cleared = entry["fine"]["in_run_pct"]
        out.append((f"{family}: L1 with fine alignment clears {cleared} % of its screws within the run "
                    "(target 100 %)", cleared == 100.0))
    out.append((f"wall time {wall_min:.1f} min (target < {TARGET_MIN:.0f} min for 90 sim trials)",
                wall_min < TARGET_MIN))
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--smoke", action="store_true", help=SMOKE_HELP)
    parser.add_argument("--trials", type=int, default=30, help="trials per family (default 30)")
    parser.add_argument("--workers", type=int, default=0, help="worker processes (default: the CPU count)")
    parser.add_argument("--out", type=Path, help="keep the bench folder here (default: a temporary one)")
    args = parser.parse_args()
    trials = 1 if args.smoke else args.trials
    extra = ["--executor", "kinematic"] if args.smoke else []
    with tempfile.TemporaryDirectory() as scratch:
        out = args.out or Path(scratch) / "bench"
        command = [sys.executable, "-m", "egrap", "bench", "--trials", str(trials), "--out", str(out), *extra,
                   *(["--workers", str(args.workers)] if args.workers else [])]
        load_before = os.getloadavg()
        print(f"egrap bench: {trials} trial(s) x 3 families ({'kinematic, smoke' if args.smoke else 'sim'}), "
              f"{os.cpu_count()} CPUs, load average before {load_before[0]:.2f} / {load_before[1]:.2f} / "
              f"{load_before[2]:.2f}; all figures simulated")
        started = time.perf_counter()
        env = {**os.environ, "PYTHONPATH": os.pathsep.join(filter(None, [str(ROOT), os.environ.get("PYTHONPATH")]))}
        result = subprocess.run(command, cwd=ROOT, env=env, check=False, capture_output=True, text=True)
        wall_min = (time.perf_counter() - started) / 60
        load_after = os.getloadavg()
        if result.returncode != 0:
            print(result.stdout + result.stderr[-3000:], file=sys.stderr)
            return finish([f"egrap bench exited {result.returncode}"])
        data = json.loads((out / "bench.json").read_text(encoding="utf-8"))
        cpus = os.cpu_count() or 1
        print(f"wall time {wall_min:.2f} min for {len(data['trials'])} trials (target < {TARGET_MIN:.0f} min for "
              f"90 sim trials); load average after {load_after[0]:.2f} / {load_after[1]:.2f} / {load_after[2]:.2f}")
        print(f"the jobs' own CPU time {data['cpu_s'] / 60:.2f} min: {data['cpu_s'] / 60 / cpus:.2f} min of wall "
              f"time on {cpus} idle CPUs, {data['cpu_s'] / 60 / cpus * 90 / len(data['trials']):.2f} min for 90 "
              "trials at that rate (measured)\n")
        print((out / "bench.md").read_text(encoding="utf-8"))
        if not args.smoke:
            for what, met in targets(data, wall_min):
                print(f"{'met' if met else 'MISSED'}: {what}")
        return finish(safety_failures(data))


if __name__ == "__main__":
    sys.exit(main())
