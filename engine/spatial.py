"""Uniform-grid spatial indexes: part footprints (so rules never loop over all pairs), and points
listed nearest first (for short moves among many ready parts)."""
from __future__ import annotations

import bisect
import heapq
import math
from collections.abc import Iterator, Sequence
from typing import Generic, TypeVar

K = TypeVar("K", str, int)

BBox = tuple[float, float, float, float]


class GridIndex:
    """Items stored in every grid cell their bounding box covers; huge items kept aside."""

    MAX_CELLS_PER_ITEM = 4096

    def __init__(self, cell_size: float = 0.05):
        self.cell_size = cell_size
        self._cells: dict[tuple[int, int], set[str]] = {}
        self._boxes: dict[str, BBox] = {}
        self._large: set[str] = set()

    def __len__(self) -> int:
        return len(self._boxes)

    def __iter__(self) -> Iterator[str]:
        return iter(self._boxes)

    def _span(self, box: BBox) -> tuple[int, int, int, int]:
        c = self.cell_size
        return (math.floor(box[0] / c), math.floor(box[1] / c), math.floor(box[2] / c), math.floor(box[3] / c))

    def insert(self, item: str, box: BBox) -> None:
        self._boxes[item] = box
        i0, j0, i1, j1 = self._span(box)
        if (i1 - i0 + 1) * (j1 - j0 + 1) > self.MAX_CELLS_PER_ITEM:
            self._large.add(item)
            return
        cells = self._cells
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                cell = cells.get((i, j))
                if cell is None:
                    cells[(i, j)] = {item}
                else:
                    cell.add(item)

    def remove(self, item: str) -> None:
        box = self._boxes.pop(item)
        if item in self._large:
            self._large.discard(item)
            return
        i0, j0, i1, j1 = self._span(box)
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                cell = self._cells[(i, j)]
                cell.discard(item)
                if not cell:
                    del self._cells[(i, j)]

    def overlapping(self, box: BBox) -> set[str]:
        """Items whose bounding box may overlap ``box`` (a superset; callers test exactly)."""
        i0, j0, i1, j1 = self._span(box)
        found = set(self._large)
        cells = self._cells
        if (i1 - i0 + 1) * (j1 - j0 + 1) > len(cells):
            for (i, j), items in cells.items():
                if i0 <= i <= i1 and j0 <= j <= j1:
                    found |= items
            return found
        for i in range(i0, i1 + 1):
            for j in range(j0, j1 + 1):
                cell = cells.get((i, j))
                if cell:
                    found |= cell
        return found


Point = tuple[float, float, float]
_SORT_ALL_BELOW = 48  # so few points are simply sorted by distance
_KEPT_ORDERS = 4      # query points asked again whose whole order a grid keeps


class _Order(Generic[K]):
    """Every point sorted by distance from one query point, kept up to date as points come and go;
    an entry whose point has left (or moved) is skipped, and dropped once it reaches the front."""

    def __init__(self, query: Point, points: dict[K, Point]):
        self.query = query
        self.entries: list[tuple[float, K, Point]] = sorted((math.dist(query, p), k, p) for k, p in points.items())
        self.start = 0

    def add(self, key: K, point: Point) -> None:
        bisect.insort(self.entries, (math.dist(self.query, point), key, point), lo=self.start)

    def live(self, points: dict[K, Point]) -> Iterator[tuple[float, K]]:
        entries = self.entries
        while self.start < len(entries) and points.get(entries[self.start][1]) is not entries[self.start][2]:
            self.start += 1
        if self.start > len(entries) // 2:
            del entries[:self.start]
            self.start = 0
        for i in range(self.start, len(entries)):
            distance, key, point = entries[i]
            if points.get(key) is point:
                yield distance, key


class PointGrid(Generic[K]):
    """Points (3D) under sortable keys, bucketed on x-y, listed nearest first from any query point.

    ``nearest_first`` yields ``(distance, key)`` in ascending order of exactly that pair (3D
    Euclidean distance by ``math.dist``, ties by key), the same order as sorting every point, but
    scanning rings of cells outwards so the first few cost little however many points there are.
    A query point asked for again (an arm back at its bin) gets the whole order, kept sorted as
    points come and go, so the empty ring its earlier picks leave is never scanned.
    """

    def __init__(self, cell_size: float = 0.05):
        if cell_size <= 0:
            raise ValueError(f"cell size must be positive, got {cell_size}")
        self.cell_size = cell_size
        self._points: dict[K, Point] = {}
        self._cells: dict[tuple[int, int], set[K]] = {}
        self._span: list[int] | None = None  # i0, j0, i1, j1: covers every cell ever used since emptied
        self._asked: dict[Point, int] = {}  # recent query points, to notice one asked again
        self._orders: dict[Point, _Order[K]] = {}

    def __len__(self) -> int:
        return len(self._points)

    def __contains__(self, key: object) -> bool:
        return key in self._points

    def __iter__(self) -> Iterator[K]:
        return iter(self._points)

    def point(self, key: K) -> Point:
        return self._points[key]

    def _cell(self, p: Sequence[float]) -> tuple[int, int]:
        return (math.floor(p[0] / self.cell_size), math.floor(p[1] / self.cell_size))

    def insert(self, key: K, point: Point) -> None:
        if key in self._points:
            self.remove(key)
        self._points[key] = point
        for order in self._orders.values():
            order.add(key, point)
        i, j = cell = self._cell(point)
        items = self._cells.get(cell)
        if items is None:
            self._cells[cell] = {key}
        else:
            items.add(key)
        span = self._span
        if span is None:
            self._span = [i, j, i, j]
            return
        if i < span[0]:
            span[0] = i
        elif i > span[2]:
            span[2] = i
        if j < span[1]:
            span[1] = j
        elif j > span[3]:
            span[3] = j

    def remove(self, key: K) -> None:
        cell = self._cell(self._points.pop(key))
        items = self._cells[cell]
        items.discard(key)
        if not items:
            del self._cells[cell]
        if not self._points:
            self._span = None

    def nearest_first(self, query: Sequence[float]) -> Iterator[tuple[float, K]]:
        """Every point as ``(distance from query, key)``, smallest first; the grid must not change
        while the iterator is in use."""
        points = self._points
        if len(points) < _SORT_ALL_BELOW or self._span is None:
            yield from sorted((math.dist(query, p), k) for k, p in points.items())
            return
        at: Point = tuple(query)  # type: ignore[assignment]
        order = self._orders.get(at)
        if order is None and self._asked.get(at):
            if len(self._orders) >= _KEPT_ORDERS:
                del self._orders[next(iter(self._orders))]
            order = self._orders[at] = _Order(at, points)
        if order is not None:
            yield from order.live(points)
            return
        if len(self._asked) >= 8 * _KEPT_ORDERS:
            self._asked.clear()
        self._asked[at] = 1
        c = self.cell_size
        ci, cj = self._cell(query)
        i0, j0, i1, j1 = self._span
        heap: list[tuple[float, K]] = []
        cells = self._cells
        span = self._span
        k = max(0, i0 - ci, ci - i1, j0 - cj, cj - j1)  # nearer rings lie wholly outside the span
        while True:
            for cell in _ring(ci, cj, k, span):
                for key in cells.get(cell, ()):
                    heapq.heappush(heap, (math.dist(query, points[key]), key))
            if ci - k <= i0 and cj - k <= j0 and ci + k >= i1 and cj + k >= j1:
                while heap:
                    yield heapq.heappop(heap)
                return
            # no point outside the scanned square lies closer (in x-y, so in 3D) than its edge
            bound = min(query[0] - (ci - k) * c, (ci + k + 1) * c - query[0],
                        query[1] - (cj - k) * c, (cj + k + 1) * c - query[1]) - 1e-9
            while heap and heap[0][0] < bound:
                yield heapq.heappop(heap)
            k += 1


def _ring(ci: int, cj: int, k: int, span: Sequence[int]) -> Iterator[tuple[int, int]]:
    """The cells at Chebyshev distance ``k`` from cell (ci, cj) that lie inside ``span``."""
    i0, j0, i1, j1 = span
    if k == 0:
        yield (ci, cj)
        return
    lo, hi = max(ci - k, i0), min(ci + k, i1)
    for j in (cj - k, cj + k):
        if j0 <= j <= j1:
            for i in range(lo, hi + 1):
                yield (i, j)
    lo, hi = max(cj - k + 1, j0), min(cj + k - 1, j1)
    for i in (ci - k, ci + k):
        if i0 <= i <= i1:
            for j in range(lo, hi + 1):
                yield (i, j)
