"""Workspaces: the boxes an action's tool poses sweep, grown by the tool and the safety margin.

Each box also covers where the tool comes from (the previous action's last pose, or the arm's
pose when the job starts): the straight transit between two poses lies inside their box."""
from __future__ import annotations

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
        return all(self.lo[i] < other.hi[i] and other.lo[i] < self.hi[i] for i in range(3))


def action_boxes(actions: Sequence[Action], tool: Tool, margin: float,
                 start: Vec3 | None = None) -> tuple[Box, ...]:
    """One box per action: its step poses and the pose the tool comes from (``start`` for the
    first), widened by the tool radius and raised by its length."""
    boxes = []
    grow = tool.radius + margin
    came_from = start
    for action in actions:
        poses = [s.pose for s in action.steps if s.pose is not None] or [action.target]
        swept = poses if came_from is None else [came_from, *poses]
        came_from = poses[-1]
        xs, ys, zs = zip(*swept, strict=True)
        boxes.append(Box((min(xs) - grow, min(ys) - grow, min(zs) - margin),
                         (max(xs) + grow, max(ys) + grow, max(zs) + tool.length + margin)))
    return tuple(boxes)


def any_overlap(a: Iterable[Box], b: Iterable[Box]) -> bool:
    b = list(b)
    return any(x.overlaps(y) for x in a for y in b)
