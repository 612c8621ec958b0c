"""The estimate of a teardown's time left, from the pack's nominal times.

A part's nominal time is the work its label's templates ask for on the cell's arms, on the
kinematic executor's model: each step's dwell and its primitive's own work (a rotation's duration
or turns, a fine alignment's iterations, a grasp, a pry, a flip) and the moves a step's offset or
height gives at the step's speed; the travel between the device, the rack and the bins is left
out, since it depends on the order. The parts still to do are those of a full device not yet
removed, and the turns of the device still to come; a full device has, of each label, as many
parts as the pack's device model the run takes apart (a simulated run), else the label's
``expected_count`` (its default count's most), else one, or as many as were seen where that is
more. The work left is scaled by the pace of the run so far (the time it took over the nominal
time of what it did), so an
estimate made after the first parts counts the travel, the retries and the scans in the same
proportion; before the first, it is the nominal time itself.
"""
from __future__ import annotations

import math
from collections import Counter
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

from engine.actions.factory import ResolvedStep
from engine.actions.travel import move_time
from engine.cell.model import Arm, Cell
from engine.pack.model import Pack, Step, Template
from engine.scene.sides import sides_in_order
from executors.kinematic import KinematicExecutor


def template_seconds(template: Template, arm: Arm, model: KinematicExecutor) -> float:
    """The nominal seconds of ``template`` on ``arm`` (see the module docstring), travel left out."""
    return sum(model.step_time(arm, ResolvedStep(step.primitive, None, step.params), (0.0, 0.0, 0.0), travel=False)
               + _offset_move(step, arm) for step in template.steps)


def _offset_move(step: Step, arm: Arm) -> float:
    """The move a step's own offset (or lift height) makes, at its speed (the arm's where none)."""
    distance = math.dist(step.offset, (0.0, 0.0, 0.0)) if step.offset else float(step.params.get("height", 0.0))
    speed = min(float(step.params.get("speed", arm.speed)), arm.speed)
    return move_time(distance, speed, arm.acceleration)


@dataclass(frozen=True)
class NominalTimes:
    """The pack's nominal seconds per part of each label and per turn of the device, on a cell."""

    per_label: Mapping[str, float]
    per_turn: float
    full: Mapping[str, int]  # the parts of each label a full device has (at least)
    sides: tuple[str, ...]  # in the order a teardown turns them up

    @classmethod
    def of(cls, pack: Pack, cell: Cell, device: Iterable[str] | None = None) -> NominalTimes:
        """The nominal times of ``pack`` on ``cell``; ``device``: the labels of the parts of the
        device model the run takes apart, where it has one."""
        model = KinematicExecutor()
        model.setup(cell)

        def seconds(name: str) -> float:
            template = pack.templates[name]
            arm = next((a for a in cell.arms.values() if template.capability in a.capabilities), None)
            return 0.0 if arm is None else template_seconds(template, arm, model)

        turns = [seconds(r.template) for r in pack.reorientations]
        return cls({label.name: sum(seconds(a) for a in label.actions) for label in pack.labels.values()},
                   sum(turns) / len(turns) if turns else 0.0,
                   Counter(device) if device is not None else
                   {label.name: count.high if (count := label.expects()) is not None else 1
                    for label in pack.labels.values()},
                   tuple(sides_in_order(pack)))

    def _turns(self, side: str) -> int:
        """The turns made by the time ``side`` is up."""
        return self.sides.index(side) if side in self.sides else 0

    def left(self, seen: Mapping[str, str], removed: Iterable[str], side: str) -> float:
        """The nominal seconds still to do with ``side`` up: ``seen`` maps the ids of the parts seen
        to their labels, ``removed`` the ids of those out."""
        done = Counter(seen[part] for part in removed if part in seen)
        count = Counter(seen.values())
        parts = sum(max(0, max(count[label], self.full.get(label, 0)) - done[label]) * self.per_label.get(label, 0.0)
                    for label in set(count) | set(self.full))
        return parts + (len(self.sides) - 1 - self._turns(side)) * self.per_turn

    def estimate(self, elapsed: float, seen: Mapping[str, str], removed: Iterable[str], side: str) -> float:
        """Seconds left on the run's clock: the nominal work left times the pace so far (``elapsed``
        seconds for the nominal time of the parts removed and the turns made)."""
        removed = list(removed)
        done = sum(self.per_label.get(seen[part], 0.0) for part in removed if part in seen) \
            + self._turns(side) * self.per_turn
        pace = elapsed / done if done > 0 and elapsed > 0 else 1.0
        return self.left(seen, removed, side) * pace
