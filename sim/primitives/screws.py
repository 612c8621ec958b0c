"""Driving screws out: fine alignment on the micro-camera, seating the bit in the recess, and
rotating the screw out of its thread."""
from __future__ import annotations

import numpy as np

from engine.actions.factory import ResolvedStep
from engine.records import FailureReason
from sim.build import aabb
from sim.cameras import MAX_DEFOCUS_RADIUS, Frame, Window
from sim.model import ScrewVariant
from sim.poses import compose, invert, matrix, vec3
from sim.primitives.moves import move_tip, speed_for, target_of, wait
from sim.rig import past_the_bit
from sim.world import Running, SimError, Task, World

SCREW_SEARCH = 0.005  # m: for a perceived screw, the threaded screw this near the bit's axis is the one it meets
RECESS_CHECK_SIDE = 120  # px: the centre square of a micro-camera frame whose light shows the recess


def _screw_body(world: World, arm: str, run: Running) -> int | None:
    """The screw the action is for: the model's part of that id, or, for an id the model does
    not know (a perceived part), the threaded screw whose axis is nearest the bit within
    ``SCREW_SEARCH`` (what the bit would meet)."""
    part = run.action.part
    if part is None:
        return None
    if part in world.model.parts:
        return world.body_of[part] if part in world.body_of and world.model.parts[part].is_screw else None
    tip = np.asarray(world.rigs[arm].tip()[0])
    near = sorted((float(np.hypot(*(tip[:2] - np.asarray(world.body_pose(body)[0][:2])))), body)
                  for p, body in world.body_of.items() if world.model.parts[p].is_screw and world.screw_held(p))
    return near[0][1] if near and near[0][0] <= SCREW_SEARCH else None


def _variant(world: World, screw: str) -> ScrewVariant:
    """The screw variant of part ``screw``; SimError for a part that is not a screw."""
    variant = world.model.parts[screw].variant
    if variant is None:
        raise SimError(f"part '{screw}' is not a screw: it has no screw variant")
    return variant


def align(world: World, arm: str, run: Running, step: ResolvedStep) -> Task:
    """Fine alignment: per iteration a micro-camera frame; when the recess is found, correct by the
    measured offset until it is within tolerance. A measured offset above the tolerance but within
    ``trust_within`` is corrected and the alignment ends there, with no frame to check it (from that
    near the locator's reading is good to within the capture tolerance); a larger one is corrected
    and measured again. The offset is the ``recess_locator``'s reading of the frame when the world
    has one, else the truth plus ``measure_noise`` (an emulation). A frame in which the locator
    finds no head is followed by one taken ``PEEK`` past the bit (``sim.rig.past_the_bit``: the
    bit may hide the head); the tool goes back where no head is found from there, and a head found
    from there is corrected for as any other. Each frame counts
    in ``run.frames``. Coarse-only settings skip it (no frame, no time). ``step``: ``tolerance`` (m,
    default 0.3 mm), ``trust_within`` (m, default 0: every correction is measured again), ``camera``,
    ``dwell`` (s added to each iteration), ``max_iterations`` (default 3)."""
    if world.settings.coarse_only:
        return None
    tolerance = float(step.params.get("tolerance", 0.0003))
    trusted = float(step.params.get("trust_within", 0.0))
    camera = str(step.params.get("camera", ""))
    dwell = float(step.params.get("dwell", 0.0))
    dim = world.dice.roll("dim_light", run.action.id)
    screw = _screw_body(world, arm, run)
    window = _align_window(world, camera)
    peek: np.ndarray | None = None  # the look past the bit, while no head has been found from it
    for _ in range(int(step.params.get("max_iterations", 3))):
        frame = world.take(camera, light=0.1 if dim else 1.0, window=window) if camera in world.cameras else None
        run.frames += 1
        yield from wait(world, run, dwell + world.settings.align_iteration_s)
        if screw is None or (frame is not None and not _recess_visible(world, frame)):
            continue
        measured = _measure_offset(world, arm, screw, frame, run.action.target[2])
        if measured is None and frame is not None and peek is None:
            peek = past_the_bit(frame.camera_to_world, world.rigs[arm].tip()[0])
            yield from _shift(world, arm, run, peek)  # the bit may hide the head: look past it
            continue
        if measured is None:
            break  # the locator finds no head from here: the seat goes at the pose it has
        peek = None  # a head found: the correction below counts from where the tool is now
        size = float(np.hypot(*measured))
        if size <= tolerance:
            break
        yield from _shift(world, arm, run, np.array([-measured[0], -measured[1], 0.0]))
        if size <= trusted:
            break  # near enough that the correction needs no frame to check it
    if peek is not None:
        yield from _shift(world, arm, run, -peek)  # nothing found past the bit: back where the look began
    return None


def _shift(world: World, arm: str, run: Running, shift: np.ndarray) -> Task:
    """Move the tool tip by ``shift`` (m, in the plane) at the alignment's speed, the run's offset with it."""
    tip, _ = world.rigs[arm].tip()
    run.offset = run.offset + shift
    yield from move_tip(world, arm, run, tip + shift, world.settings.align_speed)
    return None


def _align_window(world: World, camera: str) -> Window | None:
    """What of the alignment frame to render: the centre square the recess locator reads, or,
    without one, the square whose light the world checks (None: the whole frame, or no camera)."""
    if camera not in world.cameras:
        return None
    least = RECESS_CHECK_SIDE + 2 * MAX_DEFOCUS_RADIUS  # the light check's square and its blur
    side = least if world.recess_locator is None else world.recess_locator.window_side
    return None if side is None else Window.centred(world.cameras[camera], max(side, least))


def _measure_offset(world: World, arm: str, screw: int, frame: Frame | None, head_z: float) -> np.ndarray | None:
    """The tip's lateral offset from the screw axis as fine alignment measures it: from the frame
    by the recess locator (None: the head was not found, or no frame), else the truth plus noise."""
    if world.recess_locator is None:
        return _lateral_error(world, arm, screw) + world.rng.normal(0, world.settings.measure_noise, 2)
    if frame is None:
        return None
    found = world.recess_locator(frame, np.asarray(world.rigs[arm].tip()[0]), head_z)
    return None if found is None else np.asarray(found, dtype=float)[:2]


def _recess_visible(world: World, frame: Frame) -> bool:
    """Light enough and not flared at the centre of the frame for the recess to show."""
    h, w = frame.rgb.shape[:2]
    half = RECESS_CHECK_SIDE // 2
    centre = frame.rgb[h // 2 - half:h // 2 + half, w // 2 - half:w // 2 + half].astype(np.float32).mean(axis=2)
    return float(centre.mean()) >= world.settings.min_light and float((centre >= 250).mean()) < 0.3


def _lateral_error(world: World, arm: str, screw: int) -> np.ndarray:
    """The bit tip's true lateral offset from the screw's axis."""
    tip, _ = world.rigs[arm].tip()
    return tip[:2] - np.asarray(world.body_pose(screw)[0][:2])


def _head_top(world: World, screw: int) -> float:
    """The height of the screw head's top."""
    return float(aabb(world.require_setup(), screw)[1][2])


def seat(world: World, arm: str, run: Running, step: ResolvedStep) -> Task:
    """Guarded axial move: the bit drops into the recess only within the capture tolerance.
    ``step``: its pose (how low the bit goes where no head stops it), ``depth`` (m into the recess,
    default 1.5 mm), ``speed`` (default the guarded speed)."""
    depth = float(step.params.get("depth", 0.0015))
    speed = speed_for(world, arm, step, world.settings.guarded_speed)
    tip, _ = world.rigs[arm].tip()
    target = target_of(run, step)
    screw = _screw_body(world, arm, run)
    part = None if screw is None else world.part_of[screw]
    if part is None or screw is None or not world.screw_held(part):
        yield from move_tip(world, arm, run, np.array([tip[0], tip[1], target[2]]), speed)
        return (FailureReason.FAILED_ENGAGEMENT, "no screw head under the bit: the seat found no contact")
    variant = _variant(world, part)
    off = float(np.hypot(*_lateral_error(world, arm, screw)))
    top = _head_top(world, screw)
    if off > variant.head_diameter / 2 + 0.002:
        yield from move_tip(world, arm, run, np.array([tip[0], tip[1], target[2]]), speed)
        return (FailureReason.FAILED_ENGAGEMENT, f"no screw head under the bit ({off * 1000:.2f} mm off "
                                                 "its axis): the seat found no contact")
    if off > variant.capture_tolerance:
        yield from move_tip(world, arm, run, np.array([tip[0], tip[1], top]), speed)
        return (FailureReason.FAILED_ENGAGEMENT,
                f"cam-out: bit {off * 1000:.2f} mm off the screw axis, capture tolerance "
                f"{variant.capture_tolerance * 1000:.2f} mm")
    yield from move_tip(world, arm, run, np.array([tip[0], tip[1], top - depth]), speed)
    run.engaged = part
    return None


def rotate(world: World, arm: str, run: Running, step: ResolvedStep) -> Task:
    """Back the screw out: time from its thread length, pitch and the driver's rpm; the bit follows
    the rising head; at the end the freed screw rides the bit. ``step``: ``direction`` (``loosen``,
    the default, is the only way the ``screw_not_out`` fault strikes)."""
    if run.engaged is None:
        return (FailureReason.FAILED_ENGAGEMENT, "rotate without the bit seated in a recess")
    part = world.model.parts[run.engaged]
    variant = _variant(world, run.engaged)
    screw = world.body_of[run.engaged]
    rpm = world.cell.arms[arm].tool.rpm or 200.0
    loosen = step.params.get("direction", "loosen") == "loosen"
    stuck = world.dice.roll("screw_not_out", run.engaged) if loosen else False
    rise = variant.shank_length - (variant.thread_pitch if stuck else 0.0)
    yield from wait(world, run, world.settings.button_press_s)
    duration = (rise / variant.thread_pitch) * 60.0 / rpm
    outward = matrix(world.body_pose(screw)[1])[:, 2] * part.outward
    record = world.attachments[screw]
    seat_relative = record.relative
    tip, _ = world.rigs[arm].tip()
    start = run.cursor
    rig = world.rigs[arm]
    path, _, _ = rig.plan(tip + outward * rise, run.orientation)
    while True:
        f = min(1.0, (world.time - start) / duration)
        lifted = compose(world.body_pose(record.parent), seat_relative)
        lifted = (vec3(np.asarray(lifted[0]) + outward * rise * f), lifted[1])
        record.relative = compose(invert(world.body_pose(record.parent)), lifted)
        world.set_body_pose(screw, lifted)
        world.device_changed()
        rig.set_joints(path.at(f))
        world.moved = True
        if f >= 1.0:
            break
        yield
    run.cursor = start + duration
    yield from wait(world, run, world.settings.button_press_s)
    run.engaged = None
    if not stuck:
        world.detach(screw)
        world.attach(screw, rig.tool, "bit")
    return None
