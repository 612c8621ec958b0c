"""``name=rate`` fault options (``--fault failed_engagement=0.1``), shared by every simulated back-end."""
from __future__ import annotations

from collections.abc import Iterable, Sequence

from engine.errors import UsageError
from engine.suggest import did_you_mean


def parse_rates(items: Iterable[str], names: Sequence[str]) -> dict[str, float]:
    """``["name=0.1", ...]`` -> ``{name: 0.1}``; a usage error names the valid faults, or the fault
    given twice."""
    rates: dict[str, float] = {}
    for item in items:
        name, _, value = item.partition("=")
        if name not in names:
            raise UsageError(f"unknown fault '{name}'{did_you_mean(name, names)} (faults: {', '.join(names)})")
        if name in rates:
            raise UsageError(f"fault '{name}' is given twice ({name}={rates[name]:g} and {item}); give each "
                             f"fault once")
        try:
            rates[name] = float(value)
        except ValueError:
            raise UsageError(f"fault rate for '{name}' must be a number between 0 and 1, got '{value}'") from None
        if not 0 <= rates[name] <= 1:
            raise UsageError(f"fault rate for '{name}' must be between 0 and 1, got {rates[name]}")
    return rates
