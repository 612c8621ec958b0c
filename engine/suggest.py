"""'Did you mean ...?' suggestions for misspelt names, and what a valid name looks like."""
from __future__ import annotations

import difflib
import re
from collections.abc import Iterable

NAME_PATTERN = "^[a-z][a-z0-9_]*$"
NAME_MAX_LENGTH = 64
_NAME = re.compile(NAME_PATTERN)


def is_name(text: str) -> bool:
    """Whether ``text`` is a valid pack name (label, category, layer, template, ...)."""
    return len(text) <= NAME_MAX_LENGTH and _NAME.match(text) is not None


def valid_spelling(text: str) -> str | None:
    """The nearest valid name to an invalid one (``'Lid-Screw'`` -> ``'lid_screw'``), if there is one."""
    spelt = re.sub(r"[^a-z0-9_]+", "_", text.strip().lower()).strip("_")
    spelt = re.sub(r"^[0-9_]+", "", spelt)
    return spelt if spelt and is_name(spelt) else None


def closest(name: str, candidates: Iterable[str]) -> str | None:
    """The candidate closest to ``name``, if any is close enough to be a likely typo."""
    matches = difflib.get_close_matches(str(name), sorted(set(candidates)), n=1, cutoff=0.6)
    return matches[0] if matches else None


def did_you_mean(name: str, candidates: Iterable[str]) -> str:
    """``"; did you mean 'lid'?"`` or ``""``."""
    match = closest(name, candidates)
    return f"; did you mean '{match}'?" if match else ""
