"""A uniform-grid spatial index over part footprints, so rules never loop over all pairs."""
from __future__ import annotations

import math
from typing import Iterator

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
                items = cells.get((i, j))
                if items:
                    found |= items
        return found
