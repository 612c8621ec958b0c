"""Handling parts with the suction cup and the gripper: picking (sealing or pressing), grasping,
lifting and pulling against what still holds a part (a pull draws pull tabs out), placing,
releasing into a bin (or, after a hold, back on the seat), and flipping the held drive over."""
from __future__ import annotations

import math
from collections.abc import Generator
from dataclasses import dataclass

import numpy as np

from engine.actions.factory import ResolvedStep
from engine.actions.roles import Role
from engine.records import FailureReason
from sim.build import aabb, device_pose, part_pose, part_shapes
from sim.bullet import pb
from sim.model import ModelPart
from sim.poses import axis_angle, compose, invert, matrix, rotate_about
from sim.primitives.moves import move_tip, speed_for, target_of, wait
from sim.world import Failure, Running, SimError, Task, World


@dataclass(frozen=True)
class Touch:
    """Where a guarded descent met a device part: its body and the contact point (world frame)."""

    body: int
    point: np.ndarray


def place(world: World, arm: str, run: Running, step: ResolvedStep) -> Task:
    """Carry what the tool holds to the bin's drop pose, the held drive back into the holder, or
    anything else to the step's pose. ``step``: ``bin`` (its drop pose is the step's pose), its
    pose (none: no move), ``speed``."""
    if step.bin is not None:
        if step.pose is None:
            raise SimError(f"{run.action.id}: bin '{step.bin}' has no pose")
        yield from move_tip(world, arm, run, np.asarray(step.pose, dtype=float), speed_for(world, arm, step))
        return None
    held = world.held(arm)
    root = world.body_of[world.model.root]
    if root in held and step.pose is not None:
        # the drive goes back into the holder, which locates it; the tool keeps its grip
        seated = device_pose(world.model, world.cell.holder, world.first_side_up)
        root_pose = part_pose(seated, world.model.parts[world.model.root])
        flange = compose(root_pose, invert(world.attachments[root].relative))
        axis = matrix(flange[1])[:, 2]
        tip = np.asarray(flange[0]) + axis * world.rigs[arm].length
        yield from move_tip(world, arm, run, tip, speed_for(world, arm, step), orientation=flange[1])
        run.seated = True
        return None
    if step.pose is not None:
        yield from move_tip(world, arm, run, target_of(run, step), speed_for(world, arm, step))
    return None


def release(world: World, arm: str, run: Running, step: ResolvedStep) -> Task:
    """Let go of what the tool holds: the drive seats in the holder, a part an active hold lifted is
    set back on its seat, anything else drops (into the bin under the tip, if any). ``step``:
    ``dwell`` (s before the cup lets go)."""
    yield from wait(world, run, float(step.params.get("dwell", 0.0)))
    tip, _ = world.rigs[arm].tip()
    root = world.body_of[world.model.root]
    for body in world.held(arm):
        world.detach(body)
        if body == root and run.seated:
            world.attach(body, world.holder, "seat")
            continue
        target = next((b for b in world.bins.values() if b.contains(tip)), None)
        if target is None and run.action.role is Role.LET_GO and body in world.lifted_from:
            world.set_back(body)  # a hold's let-go: the part lifted by the hold goes back on its seat
            continue
        world.drop(body, target)
    run.grasp = None
    world.resting.discard(arm)
    return None


def pick(world: World, arm: str, run: Running, step: ResolvedStep) -> Task:
    """Guarded descent until the cup touches a part; with ``vacuum`` it must seal on a flat region,
    without it the cup only presses (a hold). ``step``: its pose (where the descent starts; none:
    where the tool is), ``vacuum``, ``dwell`` (s after the contact)."""
    verb = "seal on" if "vacuum" in step.params else "press"
    touched = yield from _touch_down(world, arm, run, step, f"the cup found no part to {verb}")
    if not isinstance(touched, Touch):
        return touched
    body, contact = touched.body, touched.point
    part = world.model.parts[world.part_of[body]]
    if "vacuum" in step.params:
        if not _seals(world, part, body, contact):
            return (FailureReason.LOST_SUCTION, f"no seal: the cup is not on a flat region of '{part.id}'")
        run.leaking = world.dice.roll("vacuum_leak", run.action.id)
        run.grasp = body
    world.resting.add(arm)
    yield from wait(world, run, float(step.params.get("dwell", 0.0)))
    return None


def grasp(world: World, arm: str, run: Running, step: ResolvedStep) -> Task:
    """Close the gripper (tweezers) on the part under the tool: a guarded descent as a pick's, to
    the first part it meets, with no seal to find; a lift or pull then works on that part. ``step``:
    its pose (where the descent starts; none: where the tool is)."""
    touched = yield from _touch_down(world, arm, run, step, "the gripper found no part to close on")
    if not isinstance(touched, Touch):
        return touched
    run.grasp = touched.body
    world.resting.add(arm)
    return None


def _touch_down(world: World, arm: str, run: Running, step: ResolvedStep,
                nothing: str) -> Generator[None, None, Touch | Failure]:
    """The guarded descent of a pick or grasp: to the step's pose, then straight down (whatever the
    tool's lean) until the tool touches a device part: that part's body and the contact point, or
    the failure (``nothing``, and what was touched) where no part lies within the search."""
    if step.pose is not None:
        yield from move_tip(world, arm, run, target_of(run, step), world.settings.guarded_speed * 5)
    tip, _ = world.rigs[arm].tip()
    body, contact = first_below(world, tip + np.array([0.0, 0.0, 0.002]), 0.002 + world.settings.pick_search)
    if body not in world.part_of or world.location(world.part_of[body]) != "device":
        what = world.names.get(body, "nothing")
        yield from move_tip(world, arm, run, tip - np.array([0.0, 0.0, world.settings.pick_search]),
                            world.settings.guarded_speed)
        return (FailureReason.LOST_SUCTION, f"{nothing} within {world.settings.pick_search * 1000:.0f} mm "
                                            f"(touched {what})")
    yield from move_tip(world, arm, run, contact, world.settings.guarded_speed)
    return Touch(body, contact)


def first_below(world: World, start: np.ndarray, depth: float) -> tuple[int, np.ndarray]:
    """The device part whose surface a vertical probe from ``start`` meets first within ``depth``,
    with the contact point ((-1, end) if none); from the parts' own shapes, not a ray cast, so the
    probe never sees the tool it starts in."""
    best, best_z = -1, start[2] - depth
    for body in world.device_boxes():
        part_id = world.part_of.get(body)
        if part_id is None:
            continue
        position, orientation = world.body_pose(body)
        rotation = matrix(orientation)
        for shape in part_shapes(world.model.parts[part_id]):
            if not shape.collides:
                continue
            local = rotation.T @ (np.asarray(start) - np.asarray(position)) - np.asarray(shape.offset)
            hx, hy, hz = shape.half
            inside = (local[0] ** 2 + local[1] ** 2 <= hx * hx) if shape.kind == pb.GEOM_CYLINDER \
                else (abs(local[0]) <= hx and abs(local[1]) <= hy)
            if not inside:
                continue
            centre_z = (np.asarray(position) + rotation @ np.asarray(shape.offset))[2]
            top = float(centre_z + hz)
            if best_z < top <= start[2] + 1e-9:
                best, best_z = body, top
    return best, np.array([start[0], start[1], best_z])


def _seals(world: World, part: ModelPart, body: int, contact: np.ndarray) -> bool:
    """Whether the cup at ``contact`` lies wholly on a flat suction region of the face that is up."""
    pose = world.body_pose(body)
    rotation = matrix(pose[1])
    local = rotation.T @ (contact - np.asarray(pose[0]))
    face = "top" if rotation[2, 2] > 0 else "bottom"
    return any(r.face == face and r.holds_cup((float(local[0]), float(local[1])), world.settings.cup_radius)
               for r in part.suction)


def _resisting(world: World, body: int) -> list[str]:
    """Screws still threaded into something that would stay behind if ``body`` were lifted, and the
    adhesive of a glued part among what is lifted that holds it to a host left behind."""
    moving = world.subtree(body)
    found = []
    for b in moving:
        part = world.model.parts[world.part_of[b]] if b in world.part_of else None
        joint = world.glue.get(part.id) if part is not None else None
        if part is not None and joint is not None and joint.holds(world.time) \
                and world.body_of.get(part.host or "") not in moving:
            found.append(f"adhesive under {part.id} ({joint.adhesive.strength_n:g} N)")
        record = world.attachments.get(b)
        if record is None or record.kind != "thread":
            continue
        into = world.model.parts[world.part_of[b]].threads_into
        if into is None or world.body_of.get(into) not in moving:
            found.append(world.part_of[b])
    return sorted(found)


def lift(world: World, arm: str, run: Running, step: ResolvedStep) -> Task:
    """Guarded lift: stops on resistance while a screw or adhesive still holds what is lifted; a leaking seal
    lets the part slip back during the lift. ``step``: its pose (the height it lifts to; none: it
    stays where it sealed), ``speed``, ``max_resistance`` (N, named in the stop)."""
    if run.grasp is None:
        return (FailureReason.LOST_SUCTION, "lift with no part sealed under the cup")
    body = run.grasp
    tip, _ = world.rigs[arm].tip()
    speed = speed_for(world, arm, step)
    holding = _resisting(world, body)
    if holding:
        yield from move_tip(world, arm, run, tip + np.array([0.0, 0.0, 0.0005]), speed)
        limit = step.params.get("max_resistance")
        return (FailureReason.RESISTANCE_STOP, f"resistance above {limit} N lifting '{world.part_of[body]}': "
                                               f"held by {', '.join(holding)}")
    seat = world.detach(body)
    world.attach(body, world.rigs[arm].tool, "grip")
    target = np.array([tip[0], tip[1], step.pose[2] + run.offset[2]]) if step.pose is not None else tip
    if run.leaking:
        slip_at = world.rng.uniform(0.3, 0.9)
        yield from move_tip(world, arm, run, tip + (target - tip) * slip_at, speed)
        world.detach(body)
        before = compose(world.body_pose(seat.parent), seat.relative)
        jitter = world.rng.uniform(-1, 1, 2) * world.settings.slip_jitter
        world.set_body_pose(body, ((before[0][0] + jitter[0], before[0][1] + jitter[1], before[0][2]), before[1]))
        world.attach(body, seat.parent, "seat")
        world.carry(body)
        run.grasp = None
        return (FailureReason.LOST_SUCTION, f"vacuum seal leaked during the lift: '{world.part_of[body]}' slipped "
                                            "back")
    world.lifted_from.setdefault(body, seat)
    if run.action.role is Role.TAKE_HOLD:
        world.hold_lifted.add(body)
    yield from move_tip(world, arm, run, target, speed)
    return None


def pull(world: World, arm: str, run: Running, step: ResolvedStep) -> Task:
    """Draw the tool from where it is along the step's axis by its travel (its pose), with what it
    grasped: pull tabs under a glued part are drawn out (its adhesive lets go, the part stays); a
    part a screw or glue still holds stops the pull (resistance above ``force``); a free part comes
    along on the tool. With nothing grasped (a pin pressed into a hole) it is the move alone.
    ``step``: its pose, ``speed``, ``force`` (N, named in the stop)."""
    tip, _ = world.rigs[arm].tip()
    target = target_of(run, step) if step.pose is not None else tip
    speed = speed_for(world, arm, step, world.settings.guarded_speed)
    body = run.grasp
    if body is not None:
        joint = world.glue.get(world.part_of.get(body, ""))
        if joint is not None and joint.pull_tabs(world.time):
            yield from move_tip(world, arm, run, target, speed)
            return None
        holding = _resisting(world, body)
        if holding:
            direction = target - tip
            step_back = direction * min(1.0, 0.0005 / max(float(np.linalg.norm(direction)), 1e-9))
            yield from move_tip(world, arm, run, tip + step_back, speed)
            return (FailureReason.RESISTANCE_STOP, f"resistance above {step.params.get('force')} N pulling "
                                                   f"'{world.part_of[body]}': held by {', '.join(holding)}")
        if world.attachments[body].parent != world.rigs[arm].tool:
            world.lifted_from.setdefault(body, world.detach(body))
            world.attach(body, world.rigs[arm].tool, "grip")
    yield from move_tip(world, arm, run, target, speed)
    return None


def flip(world: World, arm: str, run: Running, step: ResolvedStep) -> Task:
    """Turn the held drive over about a world axis, in mid-air under the cup; the face that was
    down ends at the cup. ``step``: ``axis`` (``x``, the default, or ``y``), ``angle`` (degrees,
    default 180), ``speed`` (m/s of the drive's far edge, default 0.2: the turn's rate)."""
    held = world.held(arm)
    root = world.body_of[world.model.root]
    if root not in held:
        return (FailureReason.LOST_SUCTION, "flip without the drive held")
    axis = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0)}[str(step.params.get("axis", "x"))]
    angle = math.radians(float(step.params.get("angle", 180.0)))
    tip, _ = world.rigs[arm].tip()
    lo, hi = aabb(world.require_setup(), root)
    pivot = np.array([tip[0], tip[1], (tip[2] + lo[2]) / 2])
    radius = float(np.linalg.norm(np.maximum(np.abs(lo - pivot), np.abs(hi - pivot))))
    rate = min(float(step.params.get("speed", 0.2)) / max(radius, 1e-3),
               math.radians(world.settings.flip_max_deg_per_s))
    duration = angle / rate
    start_pose = world.body_pose(root)
    tool = world.rigs[arm].tool
    record = world.attachments[root]
    start = run.cursor
    while True:
        f = min(1.0, (world.time - start) / duration)
        pose = rotate_about(start_pose, pivot, axis_angle(axis, angle * f))
        record.relative = compose(invert(world.body_pose(tool)), pose)
        world.set_body_pose(root, pose)
        world.carry(root)
        world.moved = True
        if f >= 1.0:
            break
        yield
    run.cursor = start + duration
    if abs(angle - math.pi) < 1e-6:
        world.first_side_up = not world.first_side_up
    return None
