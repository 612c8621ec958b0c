"""A scan in the sim: the eye-in-hand RGB-D camera over the drive from a few poses, every frame
detected, lifted to the world frame and tracked (``track_views``). ``scan_layer`` puts the camera at
each pose at once and gives a layer's confirmed parts, the engine's Scene, which can be written as
a scene file for ``egrap plan``; the loop's scanner (``loop_scanner``) moves the arm there on the
world's clock instead."""
from __future__ import annotations

from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass

import numpy as np

from egrap.perception.lifting import lift
from egrap.perception.sim_views import RGBD
from egrap.perception.tracking import Tracker
from egrap.perception.view_plan import ViewGeometry
from engine.actions.factory import ActionFactory
from engine.errors import UsageError
from engine.order.planner import plan_scene
from engine.pack.model import Pack
from engine.protocols.camera import RgbdFrame
from engine.protocols.perception import Detector, PartEvent, TrackedPart
from engine.scene.model import PartInstance, Scene
from engine.suggest import did_you_mean
from sim.cameras import Frame
from sim.ground_truth import ground_truth_scene
from sim.script import PlanRunner
from sim.testbed import SimWorld

# tool-tip offsets from the holder (m) of the scan poses: two rows ahead of the drive, three across
SCAN_POSES = tuple((x, y, 0.26) for y in (-0.19, -0.15) for x in (-0.03, 0.0, 0.03))
# closer views, three rows nearer the drive and lower: the small L2 screws the far rows miss
CLOSE_POSES = tuple((x, y, 0.22) for y in (-0.17, -0.13, -0.09) for x in (-0.035, 0.0, 0.035))
# closer still, lower and nearer: a second look when a scan finds parts it did not know
CLOSER_POSES = tuple((x, y, 0.19) for y in (-0.12, -0.08) for x in (-0.04, 0.0, 0.04))
DEVICE_REACH = (0.11, 0.08)  # m: half-sides of the region around the holder where parts of the device lie
DEVICE_HEIGHT = 0.045  # m above the holder: higher points are not in the device (a part on a tool)


@dataclass(frozen=True)
class LayerScan:
    layer: str
    parts: list[TrackedPart]
    events: list[PartEvent]
    frames: int


def track_views(frames: Iterable[RgbdFrame], detector: Detector, holder: Sequence[float],
                tracker: Tracker | None = None) -> tuple[Tracker, list[PartEvent], int]:
    """Detect in every RGB-D frame, lift each box to the world frame, keep the points that lie in
    the device (around ``holder``, not above it) and track them across the frames (on ``tracker``,
    to go on with an earlier pass of views)."""
    h = np.asarray(holder, dtype=float)
    tracker, events, count = tracker or Tracker(), list[PartEvent](), 0
    for frame in frames:
        count += 1
        if frame.depth is None:
            raise UsageError(f"camera '{frame.camera}' gives no depth: a scan needs an RGB-D camera")
        found = [p for p in (lift(d, frame.depth, frame.intrinsics, frame.camera_to_world)
                             for d in detector.detect(frame)) if p is not None and in_device(p.position, h)]

        events += tracker.update(found, frame.time, ViewGeometry.of(frame).sees)
    return tracker, events, count


def scan_layer(world: SimWorld, detector: Detector, pack: Pack, layer: str,
               poses: Sequence[tuple[float, float, float]] = SCAN_POSES, camera: str = RGBD) -> LayerScan:
    """Scan the drive as it is now in ``world``; the confirmed parts whose label belongs to ``layer``.
    The camera is put at each pose at once (no sim time: a scan for a scene file, not in a run)."""
    check_layer(pack, layer)
    arm = world.cameras[camera].arm
    for other in world.cell.arms:  # clear the view: the other arms go home first
        if other != arm and not world.at_home(other):
            world.run(other, world.home_action(other))
    h = np.asarray(world.cell.holder)

    def views() -> Iterator[Frame]:
        for offset in poses:
            world.move_tool(arm, tuple((h + np.asarray(offset)).tolist()))
            yield world.render(camera)

    tracker, events, frames = track_views(views(), detector, world.cell.holder)
    parts = [p for p in tracker.parts() if pack.labels[p.label].layer == layer]
    return LayerScan(layer, parts, events, frames)


def check_layer(pack: Pack, layer: str) -> None:
    layers = [entry.name for entry in pack.layers]
    if layer not in layers:
        raise UsageError(f"no layer '{layer}' in pack '{pack.name}'{did_you_mean(layer, layers)} "
                         f"(layers: {', '.join(layers)})")


def in_device(point: np.ndarray, holder: np.ndarray) -> bool:
    """Whether a world point lies where the device's parts can be: over the holder, not above it."""
    return bool(abs(point[0] - holder[0]) <= DEVICE_REACH[0] and abs(point[1] - holder[1]) <= DEVICE_REACH[1]
                and point[2] - holder[2] <= DEVICE_HEIGHT)


def advance_to_layer(world: SimWorld, pack: Pack, layer: str) -> None:
    """Take the simulated drive apart (the reference runner on the model's ground-truth plan) up to
    the first part of ``layer``: how the benchmark and ``egrap scan`` reach a later layer."""
    check_layer(pack, layer)
    scene = ground_truth_scene(world.model, pack, world.cell)
    plan = plan_scene(pack, scene, world.cell.bins)
    runner = PlanRunner(world, ActionFactory(pack, world.cell.bins), scene.instances)
    target_side = pack.layer(layer).side
    for step in plan.steps:
        if step.label is not None and pack.labels[step.label].layer == layer:
            return
        if (step.part is not None and world.location(step.part) != "device") or \
                (step.kind == "reorient" and world.side_up == target_side):
            continue  # done already
        for action in step.actions:
            if not runner.run_action(action):
                raise UsageError(f"the sim could not take the drive to layer {layer}: {step.name} failed")
    raise UsageError(f"no part of layer {layer} in the ground-truth plan of model '{world.model.name}'")


def scan_scene(scan: LayerScan, pack: Pack, start: tuple[float, float, float], source: str) -> Scene:
    """The scan's parts as the engine's Scene (ids ``label#n`` in the order of x, then y)."""
    side = pack.layer(scan.layer).side
    counts: dict[str, int] = {}
    instances = []
    for part in sorted(scan.parts, key=lambda p: (p.label, round(p.position[0], 3), p.position[1])):
        counts[part.label] = counts.get(part.label, 0) + 1
        instances.append(PartInstance.make(f"{part.label}#{counts[part.label]}", part.label, part.position,
                                           part.extent, confidence=part.confidence))
    return Scene(tuple(instances), side, start, source)
