"""Workspaces: the boxes an action's tool poses sweep, grown by the tool and the safety margin.

An action's space is the box round its own step poses (``action_boxes``) plus the move onto it
(``transit_boxes``): the straight line from where the arm was to the action's first pose,
covered by short boxes along it, so that a long diagonal move does not claim the whole box
between its ends. Where a move home meets the box of a tool standing still, ``move_passes``
tests the two tools themselves.
"""
from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Sequence
from typing import NamedTuple

from engine.actions.factory import Action
from engine.cell.model import Tool
from engine.geometry import Vec3


class Box(NamedTuple):
    """An axis-aligned box (a named pair of corners: made and read many times per decision)."""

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
    most MAX_TRANSIT_PIECES of them, each piece's bounding box grown like an action's. ``tool``: the
    arm's tool (its radius and length); ``margin``: the safety margin kept round it."""
    length = math.dist(start, end)
    if length == 0:
        return ()
    pieces = min(MAX_TRANSIT_PIECES, max(1, math.ceil(length / max(2 * (tool.radius + margin), 1e-3))))
    (sx, sy, sz), (dx, dy, dz) = start, (end[0] - start[0], end[1] - start[1], end[2] - start[2])
    cuts = [(sx + dx * t, sy + dy * t, sz + dz * t) for t in (k / pieces for k in range(pieces + 1))]
    grow, length_up = tool.radius + margin, tool.length
    boxes = []
    for (ax, ay, az), (bx, by, bz) in itertools.pairwise(cuts):  # each piece's corners, lowest first
        (lx, hx), (ly, hy), (lz, hz) = ((ax, bx) if ax <= bx else (bx, ax), (ay, by) if ay <= by else (by, ay),
                                        (az, bz) if az <= bz else (bz, az))
        boxes.append(Box((lx - grow, ly - grow, lz - margin), (hx + grow, hy + grow, hz + length_up + margin)))
    return tuple(boxes)


def action_space(action: Action, start: Vec3, tool: Tool, margin: float,
                 own: tuple[Box, ...] | None = None) -> tuple[Box, ...]:
    """Everything ``action`` sweeps when the arm starts it at ``start``: the move onto its first
    pose, then the box round its own poses (``own``, when the caller has it already); ``tool``,
    ``margin``: the arm's tool and the safety margin, which grow the boxes."""
    first = next((s.pose for s in action.steps if s.pose is not None), None)
    own = action_boxes((action,), tool, margin) if own is None else own
    return own if first is None else transit_boxes(start, first, tool, margin) + own


HULL_ABOVE = 2  # a side of more boxes than this is first tested as its hull (fewer pairs to test)


def _hull(boxes: Sequence[Box]) -> tuple[Vec3, Vec3]:
    """The corners of the smallest box round ``boxes``."""
    (x0, y0, z0), (x1, y1, z1) = boxes[0]
    for (a, b, c), (d, e, f) in boxes:
        x0, y0, z0 = (a if a < x0 else x0), (b if b < y0 else y0), (c if c < z0 else z0)
        x1, y1, z1 = (d if d > x1 else x1), (e if e > y1 else y1), (f if f > z1 else z1)
    return (x0, y0, z0), (x1, y1, z1)


def _meeting(box: tuple[Vec3, Vec3], boxes: Iterable[Box], first: bool = False) -> list[Box]:
    """The boxes of ``boxes`` that overlap ``box`` (corners), or only the first of them: open
    intervals that meet on every axis, so boxes that only touch do not (the test written out in
    one loop: it runs for every pair of boxes a decision compares, where a call per pair costs
    more than the test)."""
    (a0, a1, a2), (b0, b1, b2) = box
    found = []
    for other in boxes:
        (c0, c1, c2), (d0, d1, d2) = other
        if a0 < d0 and c0 < b0 and a1 < d1 and c1 < b1 and a2 < d2 and c2 < b2:
            found.append(other)
            if first:
                break
    return found


def box_overlaps(box: Box, boxes: Iterable[Box]) -> bool:
    """Whether one box (where an idle arm stands) overlaps any of ``boxes``."""
    return bool(_meeting(box, boxes, first=True))


def any_overlap(a: Iterable[Box], b: Iterable[Box]) -> bool:
    """Whether a box of ``a`` overlaps a box of ``b``."""
    return first_overlap(a, b) is not None


def first_overlap(a: Iterable[Box], b: Iterable[Box]) -> Box | None:
    """A box of ``b`` that overlaps a box of ``a`` (the first found), or None. With more than
    HULL_ABOVE boxes in ``a``, boxes of ``b`` clear of ``a``'s hull are passed over at once."""
    a = a if isinstance(a, (list, tuple)) else list(a)
    if len(a) > HULL_ABOVE:
        b = _meeting(_hull(a), b)
    elif not isinstance(b, (list, tuple)):
        b = list(b)
    for box in a if b else ():
        met = _meeting(box, b, first=True)
        if met:
            return met[0]
    return None


PASS_STEP = 0.002  # m between two tested tip positions along a move that passes a standing tool


def tool_gap(tip: Vec3, tool: Tool, other_tip: Vec3, other_tool: Tool) -> float:
    """How far apart two tools are, each a vertical cylinder of its radius and length on its tip:
    ``tool`` with its tip at ``tip``, ``other_tool`` with its tip at ``other_tip``."""
    across = max(math.hypot(tip[0] - other_tip[0], tip[1] - other_tip[1]) - tool.radius - other_tool.radius, 0.0)
    up = max(other_tip[2] - (tip[2] + tool.length), tip[2] - (other_tip[2] + other_tool.length), 0.0)
    return math.hypot(across, up)


def move_passes(start: Vec3, end: Vec3, tool: Tool, other_tip: Vec3, other_tool: Tool, margin: float) -> bool:
    """Whether ``tool`` moving straight from ``start`` to ``end`` keeps twice ``margin`` from
    ``other_tool`` standing at ``other_tip`` (each arm's margin, what two boxes grown by it keep apart along an
    axis), on the tools themselves where their boxes meet. Tested every PASS_STEP along the move,
    half a step more asked for: a gap changes no faster than the tip moves, so none is missed."""
    pieces = max(1, math.ceil(math.dist(start, end) / PASS_STEP))
    need = 2 * margin + PASS_STEP / 2
    (sx, sy, sz), (dx, dy, dz) = start, (end[0] - start[0], end[1] - start[1], end[2] - start[2])
    return all(tool_gap((sx + dx * f, sy + dy * f, sz + dz * f), tool, other_tip, other_tool) >= need
               for f in (k / pieces for k in range(pieces + 1)))
