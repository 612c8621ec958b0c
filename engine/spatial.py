"""A uniform-grid spatial index over part footprints, so rules never loop over all pairs."""
from __future__ import annotations

import math
from typing import Iterator

BBox = tuple[float, float, float, float]


class GridIndex:
    """Items stored in every grid cell their bounding box covers; huge items kept aside."""

    MAX_CELLS_PER_ITEM = 4096

    def __init__(self, cell_size: float = 0.02):
        self.cell_size = cell_size
        self._cells: dict[tuple[int, int], set[str]] = {}
        self._boxes: dict[str, BBox] = {}
        self._large: set[str] = set()

    def __len__(self) -> int:
        return len(self._boxes)

    def __iter__(self) -> Iterator[str]:
        return iter(self._boxes)

    def _span(self, box: BBox) -> tuple[range, range]:
        c = self.cell_size
        return (range(math.floor(box[0] / c), math.floor(box[2] / c) + 1),
                range(math.floor(box[1] / c), math.floor(box[3] / c) + 1))

    def insert(self, item: str, box: BBox) -> None:
        self._boxes[item] = box
        xs, ys = self._span(box)
        if len(xs) * len(ys) > self.MAX_CELLS_PER_ITEM:
            self._large.add(item)
            return
        for i in xs:
            for j in ys:
                self._cells.setdefault((i, j), set()).add(item)

    def remove(self, item: str) -> None:
        box = self._boxes.pop(item)
        if item in self._large:
            self._large.discard(item)
            return
        xs, ys = self._span(box)
        for i in xs:
            for j in ys:
                cell = self._cells[(i, j)]
                cell.discard(item)
                if not cell:
                    del self._cells[(i, j)]

    def overlapping(self, box: BBox) -> set[str]:
        """Items whose bounding box may overlap ``box`` (a superset; callers test exactly)."""
        xs, ys = self._span(box)
        found = set(self._large)
        if len(xs) * len(ys) > len(self._cells):
            for (i, j), items in self._cells.items():
                if i in xs and j in ys:
                    found |= items
            return found
        for i in xs:
            for j in ys:
                items = self._cells.get((i, j))
                if items:
                    found |= items
        return found

    def near(self, x: float, y: float, radius: float) -> set[str]:
        """Items whose bounding box may lie within ``radius`` of (x, y)."""
        return self.overlapping((x - radius, y - radius, x + radius, y + radius))
