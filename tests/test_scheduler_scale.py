"""At a few thousand parts the schedule still takes the whole device apart (benchmarks/bench_scale.py
gives the figures up to 10,000)."""
from __future__ import annotations

from bench_scale import measure


def test_a_synthetic_drive_of_4000_parts_is_scheduled_to_the_end() -> None:
    # 4,000 parts: where an arm whose nearest jobs all lay behind the other, idle arm once waited for
    # ever with nothing running (1,807 of 4,000 removed)
    figures = measure(4000)
    assert figures.complete and figures.removed == figures.parts == 4000, figures.problems
    assert figures.problems == ()
