"""The views an area scan takes (egrap/perception/view_plan.py): the fewest of the known views that
put every point of the area in SIGHTINGS frames, in the order the scan takes them."""
from __future__ import annotations

import numpy as np

from egrap.perception.view_plan import SIGHTINGS, ViewGeometry, area_points, plan_views

K = np.array([[100.0, 0.0, 50.0], [0.0, 100.0, 50.0], [0.0, 0.0, 1.0]])  # 100 x 100 px, 53 degrees across


def _looking_down(x: float, y: float, height: float) -> ViewGeometry:
    """A camera at (x, y, height) looking straight down (OpenCV axes: z down, x along world x)."""
    pose = np.eye(4)
    pose[:3, :3] = np.diag([1.0, -1.0, -1.0])
    pose[:3, 3] = (x, y, height)
    return ViewGeometry(K, pose, 100, 100)


def test_a_view_sees_what_lies_in_its_frame_in_front_of_it() -> None:
    view = _looking_down(0.0, 0.0, 0.2)  # 0.2 m up: the frame spans 0.2 m, 0.1 m each way
    assert view.sees(np.array([0.0, 0.0, 0.0])) and view.sees(np.array([0.09, -0.09, 0.0]))
    assert not view.sees(np.array([0.12, 0.0, 0.0]))  # beside the frame
    assert not view.sees(np.array([0.0, 0.0, 0.3]))   # behind the camera


def test_the_area_is_sampled_on_a_grid_grown_by_the_margin() -> None:
    points = area_points((0.0, 0.0, 0.02, 0.01), 0.005)
    xs, ys = sorted({round(p[0], 6) for p in points}), sorted({round(p[1], 6) for p in points})
    assert xs[0] == -0.01 and xs[-1] == 0.03 and ys[0] == -0.01 and ys[-1] == 0.02
    assert all(p[2] == 0.005 for p in points) and len(points) == len(xs) * len(ys)


def test_the_fewest_views_that_cover_an_area_are_taken_in_the_scan_s_order() -> None:
    # seven views in a row 5 cm apart over the x axis, each seeing 0.2 m of it, the scan's order from the far end
    row = (0.3, 0.25, 0.2, 0.15, 0.1, 0.05, 0.0)
    known = {(x, 0.0, 0.2): _looking_down(x, 0.0, 0.2) for x in row}
    # the area (grown by its margin: 0.13-0.17 m) lies in full in three views' frames, in part in two more
    plan = plan_views(area_points((0.14, -0.01, 0.16, 0.01), 0.0), known)
    assert SIGHTINGS == 3 and plan == [(0.2, 0.0, 0.2), (0.15, 0.0, 0.2), (0.1, 0.0, 0.2)]
    # at the row's end (0.28-0.32 m) the points past 0.3 m lie in two frames only: those two, and
    # the one more the points short of it see; never a view that adds no sighting (0.15 m's)
    assert plan_views(area_points((0.29, -0.01, 0.31, 0.01), 0.0), known) \
        == [(0.3, 0.0, 0.2), (0.25, 0.0, 0.2), (0.2, 0.0, 0.2)]
    assert plan_views(area_points((0.29, -0.01, 0.31, 0.01), 0.0), {}) == []  # no view known: none
