"""Perceived parts matched one to one with the sim's true parts, to score a scan (benchmark, tests)."""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from engine.protocols.perception import TrackedPart
from engine.scene.model import PartInstance

MATCH_RADIUS = 0.01  # m: a perceived part this close to a true part of its label can be that part


@dataclass(frozen=True)
class Matched:
    error: dict[str, float]   # true part id -> distance to the perceived part matched with it, m
    missed: list[str]         # true parts with no perceived part
    spurious: int             # perceived parts matched with no true part


def match_parts(perceived: Sequence[TrackedPart], truth: Sequence[PartInstance],
                radius: float = MATCH_RADIUS) -> Matched:
    """Closest same-label pairs first, each part used once, within ``radius``."""
    pairs = sorted((float(np.linalg.norm(np.subtract(p.position, t.position))), i, j)
                   for i, p in enumerate(perceived) for j, t in enumerate(truth) if p.label == t.label)
    used_p, error = set(), {}
    for distance, i, j in pairs:
        if distance > radius or i in used_p or truth[j].id in error:
            continue
        used_p.add(i)
        error[truth[j].id] = distance
    return Matched(error, [t.id for t in truth if t.id not in error], len(perceived) - len(used_p))
