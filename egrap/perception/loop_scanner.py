"""The loop's scanner on the sim from what the eye-in-hand RGB-D camera sees: ``DetectorScanner``.
Its frames come through the camera protocol (``engine/protocols/camera.py``): the sim's camera by
default, or any other (a recorded session replayed, a RealSense), asked for a frame at each scan pose.

A scan is a real piece of work on the world's clock: every running action is let run to its end
(their outcomes wait for the loop as usual), an idle arm other than the camera's that is not home,
holds nothing and rests on nothing is taken home, and the camera's arm moves through the scan poses
(``scan.SCAN_POSES`` then the closer ``scan.CLOSE_POSES``; when they show a part not known yet, a
second look from ``scan.CLOSER_POSES``, on from the first pass's last view), each move an action of
the executor's own with the world's contact checks, each view an exposure of ``SimSettings.scan_s``;
then it goes back where it was. Every frame is detected, lifted and tracked (``scan.track_views``).
A look at part of the device (``scan_area``: what a removal revealed) takes only the views that
cover it, by what each view's last frame saw (``view_plan``).

The scan's confirmed parts become the loop's parts (``KnownParts``): same-label duplicates lying on
each other are merged, a part under a higher part's footprint is left out (it is covered), and each
is matched by label, a spatial gate and its height to the parts earlier scans reported, so a part
keeps its id from one scan to the next (a part reported done and seen again comes back under its id:
the loop re-opens it; a fastener may be seen higher than it was, backed out with its last thread
still in, and is still that fastener); but a part an arm lifted out and dropped (not a fastener) is not reported
again: what is seen where it lay is what lay under it. A new part gets the next ``label#n``. Poses
are in the world frame; footprints as ``lifting`` measures them (never smaller than the label's
``default_extent``).
"""
from __future__ import annotations

import math
from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from egrap.perception.scan import CLOSE_POSES, CLOSER_POSES, SCAN_POSES, track_views
from egrap.perception.sim_views import RGBD
from egrap.perception.tracking import gate
from egrap.perception.view_plan import Pose, ViewGeometry, area_points, plan_views
from engine.actions.factory import Action, ResolvedStep
from engine.errors import EgrapError
from engine.pack.model import Pack, RetryPolicy
from engine.protocols.camera import Camera, RgbdFrame
from engine.protocols.perception import Detector, TrackedPart
from engine.scene.model import PartInstance
from executors.sim import SimExecutor
from executors.sim.camera import SimCamera

SCAN_TEMPLATE = "scan"       # the executor's own camera moves
Orientation = tuple[float, float, float, float]  # a tool's, as an x, y, z, w quaternion
MOVED = 0.0025               # m: a part seen farther than this from its known pose has moved (slip)
MOVED_FRACTION = 0.1         # of a part's smaller extent: a large part's centre wanders more between views
COVER_HEIGHT = 0.001         # m: a part this much higher whose footprint holds a point covers it
FASTENER = "fastener"        # the pack category whose parts can be reported out while still in
MATCH_HEIGHT = 0.002         # m: a part seen again is at the height it was known at, within this
BACKED_OUT = 0.03            # m: a fastener seen up to this much higher where it was is it, backed out part way
SAME_PLANE = 0.003           # m: two detections of one label this close in height can be one part
PIECE_MARGIN = 0.004         # m: a known part's footprint this near inside a larger sighting's was a piece of it


@dataclass
class Known:
    """A part some scan reported: its id, label, mean pose over the scans that saw it where it is."""

    id: str
    label: str
    position: np.ndarray
    extent: np.ndarray
    confidence: float
    scans: int = 1


class KnownParts:
    """Parts across scans: each scan's confirmed parts matched to the known ones, closest same-label
    pairs first, inside the known part's gate (the tracker's) and at its height, or holding the known
    part as a piece of it (``_piece_of``: it takes the whole part's pose); the rest get new ids."""

    def __init__(self, pack: Pack, known: Mapping[str, PartInstance] | None = None):
        self.pack = pack
        self.parts: dict[str, Known] = {}
        self.counts: dict[str, int] = {}
        self.carried_off: set[str] = set()  # known parts an arm lifted out and dropped (never fasteners)
        for part in (known or {}).values():  # a resumed run: the parts its journal saw
            box = part.footprint.bbox
            self.parts[part.id] = Known(part.id, part.label, np.asarray(part.position, float),
                                        np.array([box[2] - box[0], box[3] - box[1]]), part.confidence)
            name, _, number = part.id.rpartition("#")
            if name == part.label and number.isdigit():
                self.counts[part.label] = max(self.counts.get(part.label, 0), int(number))

    def update(self, seen: Sequence[TrackedPart]) -> list[Known]:
        """Match one scan's parts to the known ones; the known parts this scan saw, poses updated."""
        pairs = sorted((float(np.linalg.norm(np.subtract(s.position, k.position))), si, k.id)
                       for si, s in enumerate(seen) for k in self.parts.values() if k.label == s.label)
        matched: dict[int, str] = {}
        ghosts = {si for distance, si, kid in pairs if kid in self.carried_off
                  and distance <= gate(self.parts[kid].extent)}
        for _, si, kid in pairs:  # closest first
            known = self.parts[kid]
            if si in ghosts or kid in self.carried_off:
                continue
            if si in matched or kid in matched.values() or not (self._where_it_lies(known, seen[si].position)
                                                                or self._piece_of(known, seen[si])):
                continue
            matched[si] = kid
        out = []
        for si, part in enumerate(seen):
            if si in ghosts:
                continue
            position, extent = np.asarray(part.position, float), np.asarray(part.extent, float)
            if si in matched:
                k = self.parts[matched[si]]
                if np.linalg.norm(position - k.position) > max(MOVED, MOVED_FRACTION * float(min(k.extent))):
                    # it moved: where it is seen now
                    k.position, k.extent, k.scans = position, extent, 1
                else:  # the mean of the scans that saw it here
                    k.scans += 1
                    k.position = k.position + (position - k.position) / k.scans
                    k.extent = k.extent + (extent - k.extent) / k.scans
                k.confidence = max(k.confidence, part.confidence)
            else:
                self.counts[part.label] = self.counts.get(part.label, 0) + 1
                k = Known(f"{part.label}#{self.counts[part.label]}", part.label, position, extent, part.confidence)
                self.parts[k.id] = k
            out.append(k)
        return out

    def _where_it_lies(self, known: Known, position: Sequence[float]) -> bool:
        """Whether a sighting at ``position`` is where ``known`` lies: inside its gate across, and at
        its height; a fastener also higher (a screw whose last thread held stands backed out where it
        was, and is that screw)."""
        if math.dist(position[:2], known.position[:2]) > gate(known.extent):
            return False
        rise = float(position[2]) - float(known.position[2])
        if self.pack.labels[known.label].category == FASTENER:
            return -MATCH_HEIGHT <= rise <= BACKED_OUT
        return abs(rise) <= MATCH_HEIGHT

    def _piece_of(self, known: Known, seen: TrackedPart) -> bool:
        """Whether ``known`` was a piece of the part ``seen`` shows whole: a part no fastener, at
        ``seen``'s height, whose smaller footprint lies in ``seen``'s grown by ``PIECE_MARGIN`` (the
        edge of a board beside the plate over it, seen before the plate came off)."""
        if self.pack.labels[known.label].category == FASTENER \
                or abs(float(seen.position[2]) - float(known.position[2])) > MATCH_HEIGHT:
            return False
        centre, extent = np.asarray(seen.position[:2], float), np.asarray(seen.extent, float)
        reach = extent / 2 + PIECE_MARGIN
        inside = np.all(np.abs(known.position[:2] - centre) + known.extent / 2 <= reach)
        return bool(inside and np.prod(known.extent) < np.prod(extent))

    def novel(self, seen: Sequence[TrackedPart]) -> bool:
        """Whether any of ``seen`` is no part known yet (nor one carried off)."""
        return any(not any(k.label == s.label and np.linalg.norm(np.subtract(s.position, k.position)) <= gate(k.extent)
                           for k in self.parts.values()) for s in seen)

    def carried(self, part_ids: Iterable[str]) -> None:
        """These parts were lifted out and dropped: a sighting of their label where one lay is what
        lay under it, or a false detection, not the part (a fastener is not so sure: an unscrew can
        report success with the screw still in, and the loop re-opens a screw seen again)."""
        self.carried_off |= {p for p in part_ids if p in self.parts
                             and self.pack.labels[self.parts[p].label].category != FASTENER}

    def instance(self, part: Known) -> PartInstance:
        default = self.pack.labels[part.label].default_extent
        extent = part.extent if default is None else np.maximum(part.extent, default)
        return PartInstance.make(part.id, part.label, part.position.tolist(), extent.tolist(),
                                 confidence=part.confidence)


def merge_overlapping(parts: Sequence[TrackedPart]) -> list[TrackedPart]:
    """Same-label parts whose centre lies in the other's footprint, at about one height, are one
    part seen twice (a large part whose visible pixels split): the one seen more often stays."""
    kept: list[TrackedPart] = []
    for part in sorted(parts, key=lambda p: (-p.hits, -p.confidence)):
        if not any(k.label == part.label and abs(k.position[2] - part.position[2]) <= SAME_PLANE
                   and (_inside(part.position, k) or _inside(k.position, part)) for k in kept):
            kept.append(part)
    return kept


def uncovered(parts: Sequence[TrackedPart]) -> list[TrackedPart]:
    """The parts no other, higher part lies over (its footprint holds their point)."""
    return [p for p in parts if not any(o is not p and o.position[2] > p.position[2] + COVER_HEIGHT
                                        and _inside(p.position, o) for o in parts)]


def _inside(point: Sequence[float], part: TrackedPart) -> bool:
    return bool(abs(point[0] - part.position[0]) < part.extent[0] / 2
                and abs(point[1] - part.position[1]) < part.extent[1] / 2)


class DetectorScanner:
    """A Scanner from ``camera``'s RGB-D frames through ``detector`` (see the module docstring): the
    sim's camera ``RGBD`` unless another is given (a recorded session replayed, a real one); it is
    asked for a frame at each scan pose, once the executor has moved its arm there."""

    def __init__(self, executor: SimExecutor, detector: Detector, pack: Pack, *,
                 poses: Sequence[tuple[float, float, float]] = SCAN_POSES + CLOSE_POSES,
                 second_look: Sequence[tuple[float, float, float]] = CLOSER_POSES, camera: Camera | None = None,
                 known: Mapping[str, PartInstance] | None = None, removed: Iterable[str] = ()):
        self.executor, self.detector, self.pack = executor, detector, pack
        self.camera = camera or SimCamera(executor, RGBD)
        self.poses, self.second_look = tuple(poses), tuple(second_look)
        self.known = KnownParts(pack, known)
        self.known.carried(removed)
        self.frames = 0
        self.scans = 0
        self.geometry: dict[Pose, ViewGeometry] = {}  # each view's, from the last frame taken there
        self.last: list[PartInstance] = []  # what the last whole scan reported
        self.source = f"perceived: {detector.describe()}, RGB-D scans on {self.camera.describe()}"

    def scan(self, side: str) -> list[PartInstance]:
        """Look at the device now (on the world's clock) and report the parts seen on ``side``."""
        return self._look(side, self.poses, self.second_look)

    def scan_area(self, side: str, bbox: tuple[float, float, float, float], height: float) -> list[PartInstance]:
        """Look at the world x/y box ``bbox`` at ``height`` only: from the fewest of the scan's views
        that put each of its points in ``view_plan.SIGHTINGS`` frames (and, when they show a part not
        known yet, the fewest of the second look's that do), by what the frames earlier scans took
        there saw (``view_plan``), in the scan's order; a whole scan while a view has no such frame
        yet, or where no view sees the area. Reports the parts seen, as ``scan`` does."""
        if any(pose not in self.geometry for pose in (*self.poses, *self.second_look)):
            return self.scan(side)
        points = area_points(bbox, height)
        plan = plan_views(points, {p: self.geometry[p] for p in self.poses})
        if not plan:  # no view sees the area: a look at it is a whole scan
            return self.scan(side)
        return self._look(side, plan, plan_views(points, {p: self.geometry[p] for p in self.second_look}))

    def look_again(self, side: str) -> list[PartInstance]:
        """Look for parts missed so far from the scan's viewpoints and the second look's closer ones
        (whether or not anything is new: they cover only part of the device, so never alone), and
        report the parts seen on ``side`` as a scan does."""
        return self._look(side, (*self.poses, *self.second_look), ())

    def _look(self, side: str, poses: Sequence[tuple[float, float, float]],
              second_look: Sequence[tuple[float, float, float]]) -> list[PartInstance]:
        """A scan from ``poses``, and from ``second_look`` when they show a part not known yet."""
        world = self.executor.world
        if world is None:
            raise EgrapError("detector scanner: the sim has no world yet (the device is not loaded)")
        arm = self.camera.arm
        if arm not in world.cell.arms:
            raise EgrapError(f"detector scanner: camera '{self.camera.name}' is on arm '{arm}', which cell "
                             f"'{world.cell.name}' has not (arms: {', '.join(world.cell.arms)})")
        if side != world.side_up:
            return []  # the camera sees the side that is up
        self.executor.settle()
        if self.executor.stopped:
            return self.last  # nothing moves after a stop: no new look, nothing new known
        cleared: dict[str, tuple[Pose, Orientation]] = {}  # arm -> where it stood before the scan, and how
        for other in world.cell.arms:  # clear the view: an idle arm holding nothing goes home
            if other != arm and not world.at_home(other) and other not in world.resting \
                    and not world.children.get(world.rigs[other].tool):
                cleared[other] = (tuple(float(v) for v in world.tool_tip(other)),  # type: ignore[assignment]
                                  world.rigs[other].tip()[1])
                self.executor.run_own(other, world.home_action(other))
        self.known.carried(a.part for a in self.executor.succeeded
                           if a.part is not None and a.label is not None and a.template == self._last(a.label))
        start = world.tool_tip(arm)
        tracker, _, frames = track_views(self._views(arm, poses), self.detector, world.cell.holder)
        found = {p.track: p for p in tracker.parts()}
        if second_look and not self.executor.stopped and self.known.novel(self._confirmed(found.values(), side)):
            # something new in view (a layer just revealed): look again, closer, before it counts; nothing
            # moved meanwhile, so a part the first views confirmed stays even if the closer ones miss it
            tracker, _, more = track_views(self._views(arm, second_look), self.detector, world.cell.holder, tracker)
            found.update((p.track, p) for p in tracker.parts())
            frames += more
        if not self.executor.stopped:  # back where it was (the scheduler plans from there)
            here = world.tool_tip(arm)
            high = max(here[2], start[2])
            self._move(arm, "back", [(here[0], here[1], high), (start[0], start[1], high), start])
        self.frames += frames
        self.scans += 1
        for other, (spot, turned) in cleared.items():  # back where the scheduler left it (it plans from
            if not self.executor.stopped:              # there), its tool held as it was (a hold's lean)
                high = max(spot[2], world.cell.arms[other].home[2])
                self._move(other, "back", [(spot[0], spot[1], high), spot], orientation=turned)
        confirmed = self._confirmed(found.values(), side)
        if self.executor.stopped:  # the scan's own move met something: what it saw is not a whole view
            return self.last
        parts = self.known.update(confirmed)
        self.last = [self.known.instance(p) for p in parts]
        return self.last

    def _confirmed(self, parts: Iterable[TrackedPart], side: str) -> list[TrackedPart]:
        return uncovered(merge_overlapping([p for p in parts if self._side(p.label) == side]))

    def _last(self, label: str) -> str:
        return self.pack.labels[label].actions[-1]

    def _side(self, label: str) -> str:
        return self.pack.layer(self.pack.labels[label].layer).side

    def _views(self, arm: str, poses: Sequence[Pose]) -> Iterator[RgbdFrame]:
        """Move ``arm`` through ``poses`` (up first, then across), a frame at each, whose view's
        geometry is kept for the area scans (``view_plan``)."""
        world = self.executor.world
        assert world is not None
        h = np.asarray(world.cell.holder, dtype=float)
        start = world.tool_tip(arm)
        for n, pose in enumerate(poses):
            target = (float(h[0] + pose[0]), float(h[1] + pose[1]), float(h[2] + pose[2]))
            path = [(start[0], start[1], max(start[2], target[2])), target] if n == 0 else [target]
            if not self._move(arm, f"view {n + 1}", path, expose=True):
                return
            frame = self.camera.capture()
            self.geometry[pose] = ViewGeometry.of(frame)
            yield frame

    def _move(self, arm: str, name: str, path: Sequence[tuple[float, float, float]], expose: bool = False,
              orientation: Orientation | None = None) -> bool:
        """One of the scan's own actions: the tool along ``path`` upright (or held at ``orientation``),
        then (``expose``) a frame's exposure; False when it did not end well (a contact stops the
        executor)."""
        held = {"upright": True} if orientation is None else {"orientation": orientation}
        steps = [ResolvedStep("approach", p, MappingProxyType(held)) for p in path]
        if expose:
            steps.append(ResolvedStep("scan", None, MappingProxyType({"camera": ""})))  # the exposure's time
        world = self.executor.world
        assert world is not None
        capability = "camera" if self.camera.arm == arm else min(world.cell.arms[arm].capabilities)
        action = Action(f"{arm}/scan {self.scans + 1} {name}", SCAN_TEMPLATE, capability, tuple(steps), RetryPolicy(),
                        None, None, None, path[-1])
        return self.executor.run_own(arm, action).success
