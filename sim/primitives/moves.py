"""Moving the tool: straight-line moves on a trapezoid, waits and step speeds, and the primitives that
only move it (approach, retract), move it and take a frame (scan), or move it to the tool rack and
swap the tool there (tool_change)."""
from __future__ import annotations

from collections.abc import Generator

import numpy as np

from engine.actions.factory import ResolvedStep
from engine.cell.arm_reach import TURN_LEVER
from sim.motion import Trapezoid
from sim.rig import WAYPOINT_SPACING, down_orientation
from sim.world import HOME_TEMPLATE, UNREACHABLE, Running, Task, Unreachable, World

FINER = 4  # a move the IK misses is planned again with this many times the waypoints


def speed_for(world: World, arm: str, step: ResolvedStep | None, default: float | None = None) -> float:
    """The speed of ``arm`` for ``step``: the step's ``speed`` (or ``default``, else the arm's; no
    step: ``default`` or the arm's), capped by the arm's and ``world``'s cell's limits."""
    limit = world.cell.arms[arm].speed
    speed = float(step.params.get("speed", default or limit)) if step is not None else (default or limit)
    speed = min(speed, limit)
    return min(speed, world.cell.max_speed) if world.cell.max_speed else speed


def wait(world: World, run: Running, seconds: float) -> Generator[None, None, None]:
    """Hold the arm still for ``seconds`` of sim time after its work so far."""
    end = run.cursor + max(0.0, seconds)
    while world.time < end:
        yield
    run.cursor = end


def move_tip(world: World, arm: str, run: Running, tip: np.ndarray, speed: float,
             orientation: tuple[float, float, float, float] | None = None) -> Generator[None, None, None]:
    """``arm``'s tool tip along a straight line to ``tip`` (world frame, m) at ``speed`` (m/s) on a
    trapezoidal profile, joints from IK, the tool held at ``orientation`` (None: ``run``'s); from
    ``run``'s cursor, which ends at the move's end. Unreachable (before anything moves) when
    ``world``'s arm cannot give the pose: out of its reach, past a joint limit, or an orientation
    its wrist cannot take (a 5-DoF arm's tool tilted out of the plane of its links)."""
    rig = world.rigs[arm]
    orientation = orientation or run.orientation
    path, distance, error = rig.plan(np.asarray(tip, dtype=float), orientation)
    if error > UNREACHABLE:  # a wrist flip on the way can strand the IK: waypoints closer together
        path, distance, error = rig.plan(np.asarray(tip, dtype=float), orientation, WAYPOINT_SPACING / FINER)
    if error > UNREACHABLE:
        model = rig.model
        raise Unreachable(f"arm '{arm}' ({model.name}, {model.dof} joints) cannot reach {np.round(tip, 4).tolist()} "
                          f"with the tool as {run.action.id} holds it: its joints come {error * 1000:.1f} mm short "
                          f"(a turn counts as the miss of a point {TURN_LEVER * 100:g} cm off the flange)")
    turn_equivalent = 0.1 * (path.joints[-1] - path.joints[0]).__abs__().max()  # wrist turns cost time too
    profile = Trapezoid(max(distance, turn_equivalent), speed, world.cell.arms[arm].acceleration)
    start, duration = run.cursor, profile.duration
    while True:
        t = world.time - start
        s = 1.0 if duration <= 0 else profile.position(min(t, duration)) / profile.distance
        rig.set_joints(path.at(s))
        world.carry(rig.tool)
        world.moved = True
        if t >= duration:
            break
        yield
    run.cursor = start + duration


def target_of(run: Running, step: ResolvedStep) -> np.ndarray:
    """The step's pose shifted by the run's offset (the coarse-pose error and alignment's corrections)."""
    return np.asarray(step.pose, dtype=float) + run.offset


def approach(world: World, arm: str, run: Running, step: ResolvedStep) -> Task:
    """Move to the step's pose, adding the coarse-pose error once per action. ``step``: its pose
    (none: no move), ``upright`` (the tool straight down, no error) or ``orientation`` (the tool
    held so, an x, y, z, w quaternion, no error: the executor's own moves back to where an arm
    stood), ``speed``."""
    if step.pose is None:
        return None
    held = step.params.get("orientation")
    if step.params.get("upright") or held is not None:
        x, y, z, w = down_orientation() if held is None else (float(v) for v in held)
        yield from move_tip(world, arm, run, np.asarray(step.pose), speed_for(world, arm, step), (x, y, z, w))
        return None
    if not run.offset.any() and run.action.template != HOME_TEMPLATE:
        sigma = world.settings.coarse_error
        run.offset = np.array([world.rng.normal(0, sigma), world.rng.normal(0, sigma), 0.0])
    yield from move_tip(world, arm, run, target_of(run, step), speed_for(world, arm, step))
    return None


def retract(world: World, arm: str, run: Running, step: ResolvedStep) -> Task:
    """Move back to the step's pose, keeping what the tool holds. ``step``: its pose (none: no
    move), ``speed``."""
    if step.pose is None:
        return None
    yield from move_tip(world, arm, run, target_of(run, step), speed_for(world, arm, step))
    return None


def scan(world: World, arm: str, run: Running, step: ResolvedStep) -> Task:
    """Move to the step's pose, take a frame with its camera, and dwell the scan's time. ``step``:
    its pose (none: from where the tool is), ``speed``, ``camera`` (default: the first)."""
    if step.pose is not None:
        yield from move_tip(world, arm, run, np.asarray(step.pose, dtype=float), speed_for(world, arm, step))
    camera = str(step.params.get("camera", next(iter(world.cameras), "")))
    if camera in world.cameras:
        world.take(camera)
    yield from wait(world, run, world.settings.scan_s)
    return None


DEFAULT_CHANGE_S = 5.0  # s at the rack in a cell whose rack gives no change_time (as on the kinematic executor)


def tool_change(world: World, arm: str, run: Running, step: ResolvedStep) -> Task:
    """Carry the tool upright to the rack slot of the tool it mounts, then spend the rack's change
    time there (the swap itself is not modelled: the arm's tool body stays; its time is). ``step``:
    its pose (the slot; none: the swap where the tool is), ``tool``, ``speed``."""
    if step.pose is not None:
        yield from move_tip(world, arm, run, np.asarray(step.pose, dtype=float), speed_for(world, arm, step),
                            down_orientation())
    rack = world.cell.tool_rack
    yield from wait(world, run, rack.change_time if rack is not None else DEFAULT_CHANGE_S)
    return None
