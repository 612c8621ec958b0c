"""Puts this checkout first on sys.path, so a benchmark script run as ``python benchmarks/bench_x.py``
imports the checkout's own code, installed or not (the scripts import it before anything of eGRAP).

Not a benchmark itself (the leading underscore keeps it out of the smoke runner's glob).
"""
from __future__ import annotations

import sys
from pathlib import Path

CHECKOUT = str(Path(__file__).resolve().parents[1])
if sys.path[:1] != [CHECKOUT]:
    sys.path.insert(0, CHECKOUT)
