"""Workspaces: the boxes an action's tool poses sweep, grown by the tool and the safety margin.

An action's space is the box round its own step poses (``action_boxes``) plus the move onto it
(``transit_boxes``): the straight line from where the arm was to the action's first pose,
covered by short boxes along it, so that a long diagonal move does not claim the whole box
between its ends.
"""
from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

from engine.actions import Action
from engine.cell import Tool
from engine.geometry import Vec3


@dataclass(frozen=True, slots=True)
class Box:
    lo: Vec3
    hi: Vec3

    def overlaps(self, other: Box) -> bool:
        a, b, c, d = self.lo, self.hi, other.lo, other.hi
        return a[0] < d[0] and c[0] < b[0] and a[1] < d[1] and c[1] < b[1] and a[2] < d[2] and c[2] < b[2]


def action_boxes(actions: Sequence[Action], tool: Tool, margin: float,
                 start: Vec3 | None = None) -> tuple[Box, ...]:
    """One box per action: its step poses and the pose the tool comes from (``start`` for the
    first), widened by the tool radius and raised by its length."""
    boxes = []
    for action in actions:
        poses = [s.pose for s in action.steps if s.pose is not None] or [action.target]
        xs, ys, zs = zip(*poses, strict=True)
        boxes.append(_grown((min(xs), min(ys), min(zs)), (max(xs), max(ys), max(zs)), tool, margin))
    return tuple(boxes)


def _grown(lo: Vec3, hi: Vec3, tool: Tool, margin: float) -> Box:
    grow = tool.radius + margin
    return Box((lo[0] - grow, lo[1] - grow, lo[2] - margin), (hi[0] + grow, hi[1] + grow, hi[2] + tool.length + margin))


def transit_boxes(start: Vec3, end: Vec3, tool: Tool, margin: float) -> tuple[Box, ...]:
    """Boxes that cover the tool as it moves in a straight line from ``start`` to ``end``: the
    segment cut into pieces no longer than the tool's reach round its axis (radius + margin), each
    piece's bounding box grown like an action's."""
    length = math.dist(start, end)
    if length == 0:
        return ()
    pieces = max(1, math.ceil(length / max(2 * (tool.radius + margin), 1e-3)))
    points = [tuple(start[i] + (end[i] - start[i]) * k / pieces for i in range(3)) for k in range(pieces + 1)]
    return tuple(_grown(tuple(map(min, a, b)), tuple(map(max, a, b)), tool, margin)  # type: ignore[arg-type]
                 for a, b in itertools.pairwise(points))


def action_space(action: Action, start: Vec3, tool: Tool, margin: float) -> tuple[Box, ...]:
    """Everything ``action`` sweeps when the arm starts it at ``start``: the move onto its first
    pose, then the box round its own poses."""
    first = next((s.pose for s in action.steps if s.pose is not None), None)
    own = action_boxes((action,), tool, margin)
    return own if first is None else transit_boxes(start, first, tool, margin) + own


def any_overlap(a: Iterable[Box], b: Iterable[Box]) -> bool:
    b = list(b)
    return any(x.overlaps(y) for x in a for y in b)
