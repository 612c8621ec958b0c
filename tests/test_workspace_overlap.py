"""The workspace tests the scheduler runs for every candidate job: overlaps answer as testing every
pair of boxes axis by axis does, however many boxes, whatever their layout; a move's boxes cover
it whichever way it goes; a move home tested against a standing tool misses no close pass."""
from __future__ import annotations

import math

from hypothesis import given, settings
from hypothesis import strategies as st

from engine.actions.workspace import (
    HULL_ABOVE,
    MAX_TRANSIT_PIECES,
    Box,
    any_overlap,
    box_overlaps,
    first_overlap,
    move_passes,
    transit_boxes,
)
from engine.cell.model import Tool
from engine.geometry import Vec3

# coordinates on a coarse grid, so that boxes often touch (face to face: no overlap) or coincide
_coordinate = st.integers(-6, 6).map(lambda k: k * 0.01)


@st.composite
def _boxes(draw: st.DrawFn) -> Box:
    x, y, z = (draw(_coordinate) for _ in range(3))
    dx, dy, dz = (draw(st.integers(1, 4)) * 0.01 for _ in range(3))
    return Box((x, y, z), (x + dx, y + dy, z + dz))


def _meet(x: Box, y: Box) -> bool:
    """Open intervals that share a stretch on every axis."""
    return all(max(x.lo[k], y.lo[k]) < min(x.hi[k], y.hi[k]) for k in range(3))


def _every_pair(a: list[Box], b: list[Box]) -> bool:
    return any(_meet(x, y) for x in a for y in b)


@settings(max_examples=400, deadline=None)
@given(st.lists(_boxes(), max_size=8), st.lists(_boxes(), max_size=12))
def test_any_overlap_answers_as_every_pair_does(a: list[Box], b: list[Box]) -> None:
    expected = _every_pair(a, b)
    assert any_overlap(a, b) is expected
    assert any_overlap(iter(a), iter(b)) is expected  # one pass over each, as from a generator
    assert any_overlap(tuple(b), tuple(a)) is expected
    met = first_overlap(a, b)  # the box of b that was met: one of b's own, overlapping a box of a
    assert (met is not None) is expected
    assert met is None or (any(met is y for y in b) and any(_meet(x, met) for x in a))


@settings(max_examples=300, deadline=None)
@given(_boxes(), st.lists(_boxes(), max_size=12))
def test_box_overlaps_answers_as_every_pair_does(box: Box, boxes: list[Box]) -> None:
    assert box_overlaps(box, boxes) is _every_pair([box], boxes)
    assert box_overlaps(box, iter(boxes)) is _every_pair([box], boxes)
    assert [box.overlaps(other) for other in boxes] == [_meet(box, other) for other in boxes]


def test_boxes_far_apart_but_inside_the_hull_do_not_overlap() -> None:
    """A box between the corners of the other side's hull, touching none of its boxes."""
    corners = [Box((0.0, 0.0, 0.0), (0.01, 0.01, 0.01)), Box((0.1, 0.1, 0.0), (0.11, 0.11, 0.01)),
               Box((0.0, 0.1, 0.0), (0.01, 0.11, 0.01))]
    assert len(corners) > HULL_ABOVE  # the hull is in play
    middle = Box((0.04, 0.04, 0.0), (0.06, 0.06, 0.01))
    touching = Box((0.01, 0.0, 0.0), (0.02, 0.01, 0.01))  # face to face with the first corner
    assert not any_overlap(corners, [middle, touching])
    assert any_overlap(corners, [middle, Box((0.105, 0.105, 0.005), (0.2, 0.2, 0.2))])


_points = st.tuples(*(st.floats(-0.5, 0.5, allow_nan=False) for _ in range(3)))


@settings(max_examples=300, deadline=None)
@given(_points, _points)
def test_a_move_in_any_direction_is_covered_piece_by_piece(start: Vec3, end: Vec3) -> None:
    """Each piece is a proper box round its stretch of the line (lowest corner first, whichever
    way the move goes), the pieces follow one another, and every point of the line is inside."""
    tool, margin = Tool("bit", radius=0.004, length=0.05), 0.01
    boxes = transit_boxes(start, end, tool, margin)
    if math.dist(start, end) == 0:
        assert boxes == ()
        return
    assert 1 <= len(boxes) <= MAX_TRANSIT_PIECES
    grow = tool.radius + margin
    for box in boxes:
        assert all(box.lo[k] < box.hi[k] for k in range(3))
        assert box.hi[0] - box.lo[0] >= 2 * grow - 1e-12 and box.hi[2] - box.lo[2] >= tool.length + 2 * margin - 1e-12
    for k in range(21):
        point = tuple(a + (b - a) * k / 20 for a, b in zip(start, end, strict=True))
        assert any(all(box.lo[i] - 1e-12 <= point[i] <= box.hi[i] + 1e-12 for i in range(3)) for box in boxes)
    first, last = boxes[0], boxes[-1]
    assert all(first.lo[i] + grow - 1e-12 <= start[i] <= first.hi[i] - grow + 1e-12 for i in range(2))
    assert all(last.lo[i] + grow - 1e-12 <= end[i] <= last.hi[i] - grow + 1e-12 for i in range(2))


def _fine_gap(start: Vec3, end: Vec3, tool: Tool, other: Vec3, other_tool: Tool) -> float:
    """The least gap between the moving tool and the standing one, every 0.1 mm of the move (each a
    vertical cylinder on its tip: apart sideways, or one above the other)."""
    pieces = max(1, math.ceil(math.dist(start, end) / 1e-4))
    least = math.inf
    for k in range(pieces + 1):
        x, y, z = (a + (b - a) * k / pieces for a, b in zip(start, end, strict=True))
        side = math.hypot(x - other[0], y - other[1]) - tool.radius - other_tool.radius
        up = max(other[2] - z - tool.length, z - other[2] - other_tool.length)
        least = min(least, math.hypot(max(side, 0.0), max(up, 0.0)))
    return least


_near = st.tuples(*(st.floats(-0.15, 0.15) for _ in range(3)))


@settings(max_examples=200, deadline=None)
@given(_near, _near, _near)
def test_a_move_passes_a_standing_tool_only_where_it_keeps_both_margins(start: Vec3, end: Vec3, other: Vec3) -> None:
    """A move said to pass keeps twice the margin at every point (none slips between two tested
    points); one that keeps a step more than that is said to pass."""
    tool, other_tool, margin = Tool("bit", radius=0.025, length=0.14), Tool("cup", radius=0.03, length=0.1), 0.02
    gap = _fine_gap(start, end, tool, other, other_tool)
    passes = move_passes(start, end, tool, other, other_tool, margin)
    assert not passes or gap >= 2 * margin - 1e-4
    assert passes or gap < 2 * margin + 0.002 + 1e-4
