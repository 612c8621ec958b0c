"""How fast hostile pack files are refused: a 5 MB file, an alias bomb, 10,000-deep nesting.

Run: .venv/bin/python benchmarks/bench_hostile_inputs.py
Target: each refused with a clear message within one second.
"""
from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Callable

from engine.pack_loader import validate_pack_file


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


def main() -> None:
    print(f"{'input':<28} {'size':>10} {'refused in':>12}  message")
    with tempfile.TemporaryDirectory() as folder:
        for name, make in CASES.items():
            file = Path(folder) / "pack.yaml"
            file.write_text(make())
            started = time.perf_counter()
            report = validate_pack_file(file)
            elapsed = time.perf_counter() - started
            message = report.errors[0].format().split(": ", 1)[1] if report.errors else "ACCEPTED (unexpected)"
            print(f"{name:<28} {file.stat().st_size:>9,}B {elapsed * 1000:>9.1f} ms  {message}")
    print("target: each refused within 1000 ms")


if __name__ == "__main__":
    main()
