"""How validation time grows with the size of a pack: wide rules, deep inheritance, many labels.

Builds each pack in a temporary folder and times ``validate_pack_file`` on it (reading, shape and
meaning checks, freezing), best of ``--repeats`` runs, wall-clock seconds on this machine:

1. one rule over a layer of ``--layer-labels`` labels (12 by default), once as ``covers`` (a
   valid pack: the parts of the layer go top-down) and once as ``all`` (every label before every
   other, itself included: a cycle that must be reported);
2. a template ``extends`` chain ``--chain`` deep (1,500);
3. ``--labels`` labels (3,000) in two categories, one rule between the categories.

Target: each validates (or is refused) in about a second. Nothing is asserted.

Run from the repository root::

    .venv/bin/python benchmarks/bench_validation_scale.py
    .venv/bin/python benchmarks/bench_validation_scale.py --smoke
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import _checkout  # noqa: F401  (first: this checkout's own code, installed or not)

from engine.pack.loader import validate_pack_file

TARGET_S = 1.0

_HEAD = """egrap_pack: 1
name: scale
categories: {fastener: Holds., cover: Covers.}
bins: {parts: Everything.}
tie_breaks: [priority, short_move]
"""
_TEMPLATES = """templates:
  take:
    capability: vacuum
    steps:
      - {primitive: pick, vacuum: 40}
      - {primitive: place, bin: parts}
"""


def _labels(names: list[str], layer: str = "l1", actions: str = "take") -> str:
    return "labels:\n" + "".join(
        f"  {name}: {{category: {'fastener' if i % 2 == 0 else 'cover'}, priority: 1, layer: {layer}, "
        f"actions: [{actions}]}}\n" for i, name in enumerate(names))


def layer_rule(n: int, relation: str) -> str:
    """One rule over every label of a layer of ``n`` labels."""
    return (_HEAD + "layers:\n  - {name: l1, side: top}\n" + _labels([f"part_{i}" for i in range(n)])
            + "rules:\n  - {name: layer_rule, kind: precedence, before: {layer: l1}, after: {layer: l1}, "
            f"relation: {{type: {relation}}}}}\n" + _TEMPLATES)


def extends_chain(depth: int) -> str:
    """Templates t_0 ... t_depth, each extending the one before; one label uses the last."""
    chain = "".join(f"  t_{i}:\n    extends: t_{i - 1}\n" for i in range(1, depth + 1))
    return (_HEAD + "layers:\n  - {name: l1, side: top}\n"
            + _labels(["screw", "lid"], actions=f"t_{depth}")
            + "rules:\n  - {name: screws_first, kind: precedence, before: {label: screw}, "
              "after: {label: lid}, relation: {type: all}}\n"
            + _TEMPLATES.replace("  take:", "  t_0:") + chain)


def many_labels(n: int) -> str:
    """``n`` labels, alternately fasteners and covers, one rule: fasteners before covers."""
    return (_HEAD + "layers:\n  - {name: l1, side: top}\n" + _labels([f"part_{i}" for i in range(n)])
            + "rules:\n  - {name: fasteners_first, kind: precedence, before: {category: fastener}, "
              "after: {category: cover}, relation: {type: all}}\n" + _TEMPLATES)


def _time(text: str, repeats: int) -> tuple[float, str]:
    with tempfile.TemporaryDirectory() as folder:
        file = Path(folder) / "pack.yaml"
        file.write_text(text, encoding="utf-8")
        best, outcome = float("inf"), ""
        for _ in range(repeats):
            start = time.perf_counter()
            report = validate_pack_file(file)
            best = min(best, time.perf_counter() - start)
            errors = report.errors
            outcome = "valid" if not errors else f"refused: {errors[0].message[:70]}"
        return best, outcome


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--smoke", action="store_true", help="small sizes, one run each (a few seconds)")
    parser.add_argument("--layer-labels", type=int, default=12, help="labels in the one-rule layer")
    parser.add_argument("--chain", type=int, default=1500, help="depth of the extends chain")
    parser.add_argument("--labels", type=int, default=3000, help="labels in the many-labels pack")
    parser.add_argument("--repeats", type=int, default=3, help="runs per pack (best is shown)")
    args = parser.parse_args(argv)
    if args.smoke:
        args.layer_labels, args.chain, args.labels, args.repeats = 6, 150, 300, 1
    cases: list[tuple[str, Callable[[], str]]] = [
        (f"one covers rule over a layer of {args.layer_labels} labels",
         lambda: layer_rule(args.layer_labels, "covers")),
        (f"one 'all' rule over a layer of {args.layer_labels} labels",
         lambda: layer_rule(args.layer_labels, "all")),
        (f"{args.chain}-deep extends chain", lambda: extends_chain(args.chain)),
        (f"{args.labels:,} labels", lambda: many_labels(args.labels)),
    ]
    print(f"validation time, best of {args.repeats} (wall clock on this machine; target "
          f"about {TARGET_S:g} s each)")
    for name, build in cases:
        seconds, outcome = _time(build(), args.repeats)
        print(f"  {name:48} {seconds:8.3f} s  {outcome}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
