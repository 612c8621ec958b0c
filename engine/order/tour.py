"""Short tours over ready parts: nearest neighbour, then 2-opt, from a fixed start (open path)."""
from __future__ import annotations

import math
from collections.abc import Sequence

from engine.spatial import PointGrid

Point = Sequence[float]
TWO_OPT_LIMIT = 300  # above this many stops, nearest neighbour alone (2-opt is quadratic per pass)
GRID_FROM = 64       # from this many stops, nearest neighbour asks a grid instead of every stop
POINTS_PER_CELL = 2.0


def path_length(start: Point, points: Sequence[Point], order: Sequence[int]) -> float:
    total, here = 0.0, start
    for i in order:
        total += math.dist(here, points[i])
        here = points[i]
    return total


def nearest_neighbour(start: Point, points: Sequence[Point]) -> list[int]:
    """Always on to the closest stop left (ties by index)."""
    if len(points) >= GRID_FROM:
        return _nearest_neighbour_on_grid(start, points)
    left = set(range(len(points)))
    order, here = [], start
    while left:
        nxt = min(left, key=lambda i: (math.dist(here, points[i]), i))
        left.remove(nxt)
        order.append(nxt)
        here = points[nxt]
    return order


def _nearest_neighbour_on_grid(start: Point, points: Sequence[Point]) -> list[int]:
    """The same tour as the plain loop, each step a nearest-first query on a grid of the stops."""
    xs, ys = [p[0] for p in points], [p[1] for p in points]
    area = max(max(xs) - min(xs), 1e-6) * max(max(ys) - min(ys), 1e-6)
    grid: PointGrid[int] = PointGrid(math.sqrt(area * POINTS_PER_CELL / len(points)))
    for i, p in enumerate(points):
        grid.insert(i, tuple(p))  # type: ignore[arg-type]
    order, here = [], start
    while len(grid):
        _, nxt = next(grid.nearest_first(here))
        grid.remove(nxt)
        order.append(nxt)
        here = points[nxt]
    return order


def two_opt(start: Point, points: Sequence[Point], order: list[int]) -> list[int]:
    """Reverse segments while that shortens the open path; the start stays fixed."""
    route = list(order)
    n = len(route)

    def at(k: int) -> Point:
        return start if k < 0 else points[route[k]]

    improved = True
    while improved:
        improved = False
        for i in range(n - 1):
            for j in range(i + 1, n):
                before = math.dist(at(i - 1), at(i))
                after = math.dist(at(i - 1), at(j))
                if j + 1 < n:
                    before += math.dist(at(j), at(j + 1))
                    after += math.dist(at(i), at(j + 1))
                if after < before - 1e-12:
                    route[i:j + 1] = reversed(route[i:j + 1])
                    improved = True
    return route


def short_tour(start: Point, points: Sequence[Point]) -> list[int]:
    """Indices of ``points`` in a short visiting order from ``start``."""
    order = nearest_neighbour(start, points)
    return two_opt(start, points, order) if len(points) <= TWO_OPT_LIMIT else order
