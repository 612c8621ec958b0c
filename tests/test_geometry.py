"""Footprints: containment with a margin, overlap areas, hulls."""
from __future__ import annotations

import math

import pytest

from engine.geometry import Footprint, convex_hull, rotate


def test_box_contains_its_inside_and_measures_the_outside() -> None:
    box = Footprint.box((0.0, 0.0), (2.0, 1.0))
    assert box.distance_outside((0.9, 0.4)) == 0.0
    assert box.distance_outside((1.5, 0.0)) == pytest.approx(0.5)
    assert box.distance_outside((2.0, 1.5)) == pytest.approx(math.hypot(1.0, 1.0))
    assert box.bbox == (-1.0, -0.5, 1.0, 0.5) and box.area == pytest.approx(2.0)


def test_turned_box_and_overlap_area() -> None:
    turned = Footprint.box((0.0, 0.0), (2.0, 1.0), yaw=math.pi / 2)
    assert turned.bbox == pytest.approx((-0.5, -1.0, 0.5, 1.0))
    a, b = Footprint.box((0.0, 0.0), (2.0, 2.0)), Footprint.box((1.0, 1.0), (2.0, 2.0))
    assert a.overlap_area(b) == pytest.approx(1.0)
    assert a.overlap_area(Footprint.box((5.0, 0.0), (1.0, 1.0))) == 0.0


def test_degenerate_footprints() -> None:
    point = Footprint.box((1.0, 2.0), (0.0, 0.0))
    assert point.vertices == ((1.0, 2.0),) and point.area == 0.0
    assert point.distance_outside((1.0, 2.5)) == pytest.approx(0.5)
    line = Footprint.box((0.0, 0.0), (2.0, 0.0))
    assert line.distance_outside((0.0, 0.3)) == pytest.approx(0.3)


def test_hull_of_a_concave_outline_and_rotation() -> None:
    assert convex_hull([(0, 0), (2, 0), (1, 0.5), (2, 2), (0, 2)]) == ((0, 0), (2, 0), (2, 2), (0, 2))
    quarter = (0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4))
    assert rotate(quarter, (1.0, 0.0, 0.0)) == pytest.approx((0.0, 1.0, 0.0))
