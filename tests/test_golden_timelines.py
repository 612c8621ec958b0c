"""The scheduler and the loop do what they did when the golden timelines were recorded
(tests/golden_timelines.py says how and when to re-record)."""
from __future__ import annotations

import json

import pytest

from tests.golden_timelines import GOLDEN, Case, cases, record

_GOLDEN = json.loads(GOLDEN.read_text())
_CASES = dict(cases())


def test_every_recorded_case_is_still_run() -> None:
    assert sorted(_CASES) == sorted(_GOLDEN)


@pytest.mark.parametrize("name", sorted(_CASES))
def test_timeline_is_unchanged(name: str) -> None:
    case: Case = _CASES[name]
    got, want = record(case()), _GOLDEN[name]
    first = next((i for i, (g, w) in enumerate(zip(got, want, strict=False)) if g != w), None)
    assert first is None and len(got) == len(want), (
        f"{name}: {len(got)} intervals against {len(want)} recorded; first difference at {first}: "
        f"{got[first] if first is not None else None} != {want[first] if first is not None else None}")
