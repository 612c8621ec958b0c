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
        """Whether the two boxes share inner space (boxes that only touch do not)."""
        return box_overlaps(self, (other,))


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


HULL_ABOVE = 2  # a side of more boxes than this is first tested as its hull (fewer pairs to test)


def _hull(boxes: Sequence[Box]) -> Box:
    (x0, y0, z0), (x1, y1, z1) = boxes[0].lo, boxes[0].hi
    for box in boxes:
        (a, b, c), (d, e, f) = box.lo, box.hi
        x0, y0, z0 = (a if a < x0 else x0), (b if b < y0 else y0), (c if c < z0 else z0)
        x1, y1, z1 = (d if d > x1 else x1), (e if e > y1 else y1), (f if f > z1 else z1)
    return Box((x0, y0, z0), (x1, y1, z1))


def _meeting(box: Box, boxes: Iterable[Box], first: bool = False) -> list[Box]:
    """The boxes of ``boxes`` that overlap ``box``, or only the first of them (``Box.overlaps``
    written out: it runs for every pair, where a call per pair would cost more than the test)."""
    (a0, a1, a2), (b0, b1, b2) = box.lo, box.hi
    found = []
    for other in boxes:
        (c0, c1, c2), (d0, d1, d2) = other.lo, other.hi
        if a0 < d0 and c0 < b0 and a1 < d1 and c1 < b1 and a2 < d2 and c2 < b2:
            found.append(other)
            if first:
                break
    return found


def box_overlaps(box: Box, boxes: Iterable[Box]) -> bool:
    """Whether one box (where an idle arm stands) overlaps any of ``boxes``."""
    return bool(_meeting(box, boxes, first=True))


def any_overlap(a: Iterable[Box], b: Iterable[Box]) -> bool:
    """Whether a box of ``a`` overlaps a box of ``b``. With more than HULL_ABOVE boxes in ``a``,
    boxes of ``b`` clear of ``a``'s hull are passed over at once."""
    a = a if isinstance(a, (list, tuple)) else list(a)
    if len(a) > HULL_ABOVE:
        b = _meeting(_hull(a), b)
    elif not isinstance(b, (list, tuple)):
        b = list(b)
    return bool(b) and any(_meeting(box, b, first=True) for box in a)
