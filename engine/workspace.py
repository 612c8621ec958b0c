"""Workspaces: the boxes an action's tool poses sweep, grown by the tool and the safety margin.

An action's space is the box round its own step poses (``action_boxes``) plus the move onto it
(``transit_boxes``): the straight line from where the arm was to the action's first pose,
covered by short boxes along it, so that a long diagonal move does not claim the whole box
between its ends.
"""
from __future__ import annotations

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


def action_boxes(actions: Sequence[Action], tool: Tool, margin: float) -> tuple[Box, ...]:
    """One box per action: its step poses, widened by the tool radius and raised by its length."""
    boxes = []
    for action in actions:
        poses = [s.pose for s in action.steps if s.pose is not None] or [action.target]
        lo, hi = poses[0], poses[0]
        for x, y, z in poses[1:]:
            lo = (min(lo[0], x), min(lo[1], y), min(lo[2], z))
            hi = (max(hi[0], x), max(hi[1], y), max(hi[2], z))
        boxes.append(_grown(lo, hi, tool, margin))
    return tuple(boxes)


def standing_box(pose: Vec3, tool: Tool, margin: float) -> Box:
    """The space of an idle arm's tool standing at ``pose``."""
    return _grown(pose, pose, tool, margin)


def _grown(lo: Vec3, hi: Vec3, tool: Tool, margin: float) -> Box:
    grow = tool.radius + margin
    return Box((lo[0] - grow, lo[1] - grow, lo[2] - margin), (hi[0] + grow, hi[1] + grow, hi[2] + tool.length + margin))


MAX_TRANSIT_PIECES = 4  # a long move is cut into at most this many (longer) pieces: still covered


def transit_boxes(start: Vec3, end: Vec3, tool: Tool, margin: float) -> tuple[Box, ...]:
    """Boxes that cover the tool as it moves in a straight line from ``start`` to ``end``: the
    segment cut into pieces no longer than the tool's reach round its axis (radius + margin), at
    most MAX_TRANSIT_PIECES of them, each piece's bounding box grown like an action's."""
    length = math.dist(start, end)
    if length == 0:
        return ()
    pieces = min(MAX_TRANSIT_PIECES, max(1, math.ceil(length / max(2 * (tool.radius + margin), 1e-3))))
    (sx, sy, sz), (dx, dy, dz) = start, (end[0] - start[0], end[1] - start[1], end[2] - start[2])
    boxes = []
    for k in range(pieces):
        t0, t1 = k / pieces, (k + 1) / pieces
        a = (sx + dx * t0, sy + dy * t0, sz + dz * t0)
        b = (sx + dx * t1, sy + dy * t1, sz + dz * t1)
        boxes.append(_grown((min(a[0], b[0]), min(a[1], b[1]), min(a[2], b[2])),
                            (max(a[0], b[0]), max(a[1], b[1]), max(a[2], b[2])), tool, margin))
    return tuple(boxes)


def action_space(action: Action, start: Vec3, tool: Tool, margin: float,
                 own: tuple[Box, ...] | None = None) -> tuple[Box, ...]:
    """Everything ``action`` sweeps when the arm starts it at ``start``: the move onto its first
    pose, then the box round its own poses (``own``, when the caller has it already)."""
    first = next((s.pose for s in action.steps if s.pose is not None), None)
    own = action_boxes((action,), tool, margin) if own is None else own
    return own if first is None else transit_boxes(start, first, tool, margin) + own


def _hull(boxes: Sequence[Box]) -> Box:
    lo, hi = boxes[0].lo, boxes[0].hi
    for box in boxes[1:]:
        lo = (min(lo[0], box.lo[0]), min(lo[1], box.lo[1]), min(lo[2], box.lo[2]))
        hi = (max(hi[0], box.hi[0]), max(hi[1], box.hi[1]), max(hi[2], box.hi[2]))
    return Box(lo, hi)


def box_overlaps(box: Box, boxes: Iterable[Box]) -> bool:
    """Whether one box (where an idle arm stands) overlaps any of ``boxes``: ``any_overlap`` for a
    single box, without the hull."""
    return any(box.overlaps(other) for other in boxes)


def any_overlap(a: Iterable[Box], b: Iterable[Box]) -> bool:
    """Whether a box of ``a`` overlaps a box of ``b``; boxes of ``b`` clear of ``a``'s hull are
    passed over at once."""
    a = list(a)
    if not a:
        return False
    hull = _hull(a)
    near = [y for y in b if hull.overlaps(y)]
    return any(x.overlaps(y) for x in a for y in near)
