"""How fast hostile pack files are refused: a 5 MB file, an alias bomb, 10,000-deep nesting.

Each input is written to a temporary pack.yaml and given to ``engine.pack.loader.validate_pack_file``;
the script prints its size, the measured wall time to the refusal and the first message. The target
(each refused within one second) is informational. What is checked (exit status 1 if not): every
input is refused with at least one error and no pack, and none raises.

Run from the repository root::

    .venv/bin/python benchmarks/bench_hostile_inputs.py
    .venv/bin/python benchmarks/bench_hostile_inputs.py --smoke   # the same four inputs: well under a second
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import _checkout  # noqa: F401  (first: this checkout's own code, installed or not)

from egrap.benchmark_checks import SMOKE_HELP, finish
from engine.pack.loader import validate_pack_file

TARGET_MS = 1000.0


def five_megabytes() -> str:
    return "egrap_pack: 1\n" + "# padding\n" * 500_000


def alias_bomb() -> str:
    lines = ["egrap_pack: 1", "a0: &a0 [x, x, x, x, x, x, x, x, x, x]"]
    lines += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 10) + "]" for i in range(1, 10)]
    return "\n".join(lines) + "\n"


def deep_block_nesting() -> str:
    return "egrap_pack: 1\nx:\n  " + "- " * 10_000 + "1\n"


def deep_flow_nesting() -> str:
    return "egrap_pack: 1\nx: " + "[" * 10_000 + "]" * 10_000 + "\n"


CASES: dict[str, Callable[[], str]] = {
    "5 MB file": five_megabytes,
    "alias bomb (10^10 values)": alias_bomb,
    "10,000-deep block nesting": deep_block_nesting,
    "10,000-deep flow nesting": deep_flow_nesting,
}


def refuse(name: str, file: Path) -> str | None:
    """Validate one hostile file and print its row; returns what went wrong, or None if refused."""
    started = time.perf_counter()
    try:
        report = validate_pack_file(file)
    except Exception as exc:  # a crash is what this benchmark exists to catch
        print(f"{name:<28} {file.stat().st_size:>9,}B {'-':>12}  CRASHED: {exc!r}")
        return f"{name}: validate_pack_file raised {type(exc).__name__}: {exc}"
    elapsed = time.perf_counter() - started
    refused = bool(report.errors) and report.pack is None
    message = report.errors[0].format().split(": ", 1)[1] if report.errors else "ACCEPTED (unexpected)"
    print(f"{name:<28} {file.stat().st_size:>9,}B {elapsed * 1000:>9.1f} ms  {message}")
    return None if refused else f"{name}: accepted, not refused"


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--smoke", action="store_true",
                        help=f"{SMOKE_HELP} (the inputs are the same: they are refused in milliseconds)")
    return parser.parse_args(argv)


def main(argv: list[str] | None = None) -> int:
    parse_args(argv)
    print("Refusal times are measured wall-clock times on this machine.")
    print(f"{'input':<28} {'size':>10} {'refused in':>12}  message")
    failures = []
    with tempfile.TemporaryDirectory() as folder:
        for name, make in CASES.items():
            file = Path(folder) / "pack.yaml"
            file.write_text(make())
            failure = refuse(name, file)
            if failure:
                failures.append(failure)
    print(f"target: each refused within {TARGET_MS:.0f} ms (informational)")
    return finish(failures)


if __name__ == "__main__":
    sys.exit(main())
