"""The audit's workspace check: where each arm's tool went, re-derived on its own, kept apart.

Part of the safety audit (``engine.audit.checks``), and like it independent of the scheduler, the
action factory and the workspace boxes the scheduler reserves: it reads the pack's templates,
the scene's parts, the cell's bins, homes and tools, and the intervals, and nothing else.
"""
from __future__ import annotations

import itertools
import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

from engine.actions.roles import HOLD_CLEARANCE, Role  # HOLD_CLEARANCE: where the holding arm approaches from
from engine.cell.model import Cell
from engine.geometry import IDENTITY, Vec3, add, rotate
from engine.pack.model import Pack, Template
from engine.records import Interval
from engine.scene.model import PartInstance
from engine.scene.sides import centroid

# Paths are sampled every SAMPLE metres, and the check asks for SAMPLE more clearance than the margin,
# so sampling cannot hide a contact.
SAMPLE = 0.005  # m between two sampled tool positions along a path
STOP_TOLERANCE = SAMPLE  # m: a reported stop this close to a sampled point of its path lies on it
Point = tuple[float, float, float]


@dataclass(frozen=True)
class Sweep:
    """Where one interval's tool was: sampled tip positions, and the tool's size.

    The tool is a vertical cylinder of its ``radius`` and ``length`` standing on the tip. Each
    interval is taken to sweep its whole path for its whole time: two intervals on different arms
    that overlap in time must keep their tools at least the cell's ``margin`` apart over their
    whole paths (a held part's pieces aside, which work it together: ``_worked_together`` in
    ``engine.audit.checks``).
    """

    points: tuple[Point, ...]
    radius: float
    length: float

    def bounds(self, grow: float) -> tuple[float, float, float, float, float, float]:
        xs, ys, zs = zip(*self.points, strict=True)
        return (min(xs) - grow, min(ys) - grow, min(zs) - grow,
                max(xs) + grow, max(ys) + grow, max(zs) + self.length + grow)


def template_poses(template: Template, part: PartInstance | None, at: Vec3, attempt: int,
                   bins: dict[str, Vec3], here: Vec3) -> list[Vec3]:
    """The poses ``template``'s steps reach, in order, for ``part`` (or at ``at`` for the device):
    shifted by the retry offset of ``attempt``, a ``place`` reaching its bin in ``bins`` (by name),
    starting from ``here``, where the tool is before the first step."""
    orientation = part.orientation if part is not None else IDENTITY
    base = add(part.position if part is not None else at, rotate(orientation, template.retry.offset_for(attempt)))
    poses = []
    for step in template.steps:
        params = step.params
        if step.primitive in ("approach", "retract", "pick") or (step.primitive == "place" and "offset" in params):
            here = add(base, rotate(orientation, tuple(params.get("offset", (0.0, 0.0, 0.0)))))
        elif step.primitive == "seat":
            here = add(base, rotate(orientation, (0.0, 0.0, -float(params["depth"]))))
        elif step.primitive in ("align", "rotate"):
            here = base
        elif step.primitive == "lift":
            here = (here[0], here[1], here[2] + float(params["height"]))
        elif step.primitive == "place" and params.get("bin") in bins:
            here = bins[params["bin"]]
        else:
            continue  # the step does not move the tool
        poses.append(here)
    return poses


def _sampled(path: Sequence[Vec3]) -> Iterator[Point]:
    yield path[0]
    for a, b in itertools.pairwise(path):
        pieces = max(1, math.ceil(math.dist(a, b) / SAMPLE))
        for k in range(1, pieces + 1):
            yield (a[0] + (b[0] - a[0]) * k / pieces, a[1] + (b[1] - a[1]) * k / pieces,
                   a[2] + (b[2] - a[2]) * k / pieces)


class Paths:
    """Every interval's sweep, read off the pack, the scene and the cell."""

    def __init__(self, pack: Pack, cell: Cell, parts: dict[str, PartInstance]):
        self.pack, self.cell, self.parts = pack, cell, parts
        self.bins = dict(cell.bins)

    def poses(self, interval: Interval, kind: str, here: Vec3) -> list[Vec3]:
        """Where the interval's steps take the tool, from ``here``."""
        part = self.parts.get(interval.part or "")
        if kind in ("take_hold", "holding", "let_go"):
            held = self.pack.templates.get(interval.held_template or "")
            if part is None or held is None or held.hold is None:
                return []  # the capability check has flagged it
            grip = add(part.position, rotate(part.orientation, held.hold.offset))
            above = add(grip, (0.0, 0.0, HOLD_CLEARANCE))
            return {"take_hold": [above, grip], "holding": [grip], "let_go": [grip, above]}[kind]
        if kind == "transit":  # the move onto the first pose of the action it names
            template = self.pack.templates.get(interval.held_template or "")
            if template is None:
                return []  # the capability check has flagged it
            return template_poses(template, part, self.cell.holder, interval.attempt, self.bins, here)[:1]
        if kind == "retreat":  # an idle arm's move home
            return [self.cell.arms[interval.arm].home]
        if kind == "tool_change":  # to the cell's rack slot of the tool taken
            slot = self.cell.tool_slots().get(interval.tool or "")
            return [] if slot is None else [slot]
        at = self.cell.holder
        if kind == "reorient" and interval.from_side:
            side = [p for p in self.parts.values() if self.pack.side_of(p.label) == interval.from_side]
            at = centroid(side, self.cell.holder)
        return template_poses(self.pack.templates[interval.template], part if kind != "reorient" else None,
                              at, interval.attempt, self.bins, here)

    def sweeps(self, timeline: Sequence[tuple[Interval, str]]) -> list[Sweep]:
        """One sweep per interval (given with its role kind), in the order given: the tool's path from
        where the arm was (the end of its interval before, or its home; after an interval that
        failed, where the executor reported the tool stopped if that lies on the interval's path,
        else anywhere along that path) to each pose the template's steps reach, in order."""
        sweeps: list[Sweep | None] = [None] * len(timeline)
        by_arm: dict[str, list[int]] = {}
        for k, (interval, _) in enumerate(timeline):
            by_arm.setdefault(interval.arm, []).append(k)
        for arm_name, mine in by_arm.items():
            arm = self.cell.arms[arm_name]
            starts: list[Vec3] = [arm.home]  # where the arm may be when its next interval begins
            for k in sorted(mine, key=lambda k: timeline[k][0].start):
                interval, kind = timeline[k]
                poses = self.poses(interval, kind, starts[-1])
                points = [p for start in starts for p in _sampled([start, *poses[:1]])]
                if len(poses) > 1:
                    points += list(_sampled(poses))
                sweep = sweeps[k] = Sweep(tuple(points), arm.tool.radius, arm.tool.length)
                if not poses:
                    continue
                if ends_where_template_does(interval):
                    starts = [poses[-1]]
                else:
                    stop = reported_stop(interval, sweep)
                    starts = [stop] if stop is not None else [*starts, *poses]
        return sweeps  # type: ignore[return-value]


def ends_where_template_does(interval: Interval) -> bool:
    """Whether the interval left its tool at the last pose of its path: a success, but for a
    transit with a reported stop (a move clear of a hold goes only part way: its stop is taken
    where it lies on the path, like a failure's)."""
    return interval.outcome == "success" and (interval.role is not Role.TRANSIT or interval.stopped_at is None)


def reported_stop(interval: Interval, sweep: Sweep) -> Point | None:
    """Where a failed interval's tool stopped, as the executor reported it, where that lies on the
    interval's own path (within ``STOP_TOLERANCE`` of a sampled point); None where no stop was
    reported or the report is off the path: the tool may then be anywhere along it."""
    stop = interval.stopped_at
    if stop is None:
        return None
    if any(math.dist(stop, p) <= STOP_TOLERANCE for p in sweep.points):
        return stop
    return None


@dataclass(frozen=True)
class Standing:
    """An arm idle from ``start`` to ``end``, its tool where its last interval left it, between
    intervals on the parts ``between`` (None where there is none, or it works no part), of which
    ``holds`` are the parts of those that are hold pieces; ``failed``: its last interval failed
    (the tool stopped on that interval's way, where it was reported or anywhere along it, not
    where its template ends)."""

    arm: str
    start: float
    end: float
    sweep: Sweep
    between: tuple[str | None, str | None] = (None, None)
    holds: frozenset[str] = frozenset()
    failed: bool = False


def standing(cell: Cell, timeline: Sequence[Interval], sweeps: Sequence[Sweep]) -> list[Standing]:
    """Every stretch in which an arm runs nothing, up to the end of the run: at home before its
    first interval, else where its last interval left its tool (after one that failed, its reported
    stop where that lies on the path, else anywhere along the path: it stopped on its way)."""
    end = max((i.end for i in timeline), default=0.0)
    found = []
    for arm_name, arm in cell.arms.items():
        mine = sorted((k for k, i in enumerate(timeline) if i.arm == arm_name), key=lambda k: timeline[k].start)
        at: tuple[Point, ...] = (arm.home,)
        since, last = 0.0, None
        for k in [*mine, -1]:  # -1: after its last interval, to the end of the run
            after = timeline[k] if k >= 0 else None
            until = after.start if after is not None else end
            if until > since:
                pieces = [i for i in (last, after) if i is not None and i.role.is_hold and i.part is not None]
                found.append(Standing(arm_name, since, until, Sweep(at, arm.tool.radius, arm.tool.length),
                                      (last.part if last else None, after.part if after else None),
                                      frozenset(i.part for i in pieces if i.part is not None),
                                      last is not None and last.outcome != "success"))
            if after is None:
                break
            since, last = max(since, after.end), after
            if sweeps[k].points:
                if ends_where_template_does(after):
                    at = (sweeps[k].points[-1],)
                else:
                    stop = reported_stop(after, sweeps[k])
                    at = (stop,) if stop is not None else sweeps[k].points
    return found


def clearance(a: Point, b: Point, first: Sweep, second: Sweep) -> float:
    """How far apart two tools are, each a vertical cylinder standing on its tip: the tool of
    ``first`` (its radius and length) with its tip at ``a``, that of ``second`` at ``b``."""
    across = max(math.hypot(a[0] - b[0], a[1] - b[1]) - first.radius - second.radius, 0.0)
    up = max(b[2] - (a[2] + first.length), a[2] - (b[2] + second.length), 0.0)
    return math.hypot(across, up)


def closest(first: Sweep, second: Sweep, within: float) -> float | None:
    """The least clearance between two sweeps if it is below ``within`` (None when it is not)."""
    across = first.radius + second.radius + within  # farther apart sideways, they are clear
    a, b = first.bounds(0.0), second.bounds(0.0)
    if (any(a[i] > b[i + 3] + across or b[i] > a[i + 3] + across for i in range(2))
            or a[2] > b[5] + within or b[2] > a[5] + within):
        return None
    cell = across
    grid: dict[tuple[int, int], list[Point]] = {}
    for p in first.points:
        grid.setdefault((math.floor(p[0] / cell), math.floor(p[1] / cell)), []).append(p)
    best: float | None = None
    for q in second.points:
        i, j = math.floor(q[0] / cell), math.floor(q[1] / cell)
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                for p in grid.get((i + di, j + dj), ()):
                    gap = clearance(p, q, first, second)
                    if gap < within and (best is None or gap < best):
                        best = gap
    return best
