"""The headline bench: ``egrap bench`` with 90 trials (three HDD families x 30) in the sim, the
paper's kinds of faults at their default rates, run as a user runs it (its own process).

Printed: the wall time against the target (under 20 minutes on the project's 2-core machine), the
machine's load before and after (it is shared: a loaded machine is slower), and the bench's tables
(bench.md; every figure simulated). Checks, from the issue's targets: every run's record passes
the bench's safety audit and no lift went through with a screw still in; completion with recovery
at least 97 %; L1 with fine alignment clears every screw within the run; and the wall time.
``--smoke`` runs three kinematic trials (one per family, no physics) and checks the safety claims.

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

from _shared import ROOT, SMOKE_HELP, finish

TARGET_MIN, COMPLETION_TARGET_PCT = 20.0, 97.0


def checks(data: dict, smoke: bool, wall_min: float) -> list[str]:
    tables = data["tables"]
    failures = [f"{condition}: {s['runs'] - s['passed']} run(s) fail the bench's safety audit ({s['violations']}), "
                f"{s['unsafe_lifts']} unsafe lift(s)"
                for condition, s in tables["safety"].items() if s["passed"] != s["runs"] or s["unsafe_lifts"]]
    if smoke:
        return failures
    overall = tables["completion"]["overall"]["recovery"]
    if overall["rate_pct"] < COMPLETION_TARGET_PCT:
        failures.append(f"completion with recovery {overall['rate_pct']:.1f} % < {COMPLETION_TARGET_PCT} %")
    for family, entry in tables["l1_coarse_vs_fine"].items():
        if entry["fine"]["in_run_pct"] != 100.0:
            failures.append(f"{family}: L1 with fine alignment cleared {entry['fine']['in_run_pct']} % of its screws")
    if wall_min > TARGET_MIN:
        failures.append(f"wall time {wall_min:.1f} min > {TARGET_MIN:.0f} min")
    return failures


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
        print(f"wall time {wall_min:.2f} min for {len(data['trials'])} trials (target < {TARGET_MIN:.0f} min for "
              f"90 sim trials); load average after {load_after[0]:.2f} / {load_after[1]:.2f} / {load_after[2]:.2f}\n")
        print((out / "bench.md").read_text(encoding="utf-8"))
        return finish(checks(data, args.smoke, wall_min))


if __name__ == "__main__":
    sys.exit(main())
