"""The dispatch table from primitive name to handler, and how an action runs: the tool held as the
action needs it, its steps one after another through the table (each with its dwell), and the
let-go and lift-off after a failed step."""
from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from types import MappingProxyType

import numpy as np

from engine.actions.factory import Action, ResolvedStep
from engine.actions.roles import Role
from engine.records import FailureReason
from sim.primitives.adhesive import cut, heat
from sim.primitives.handling import flip, grasp, lift, pick, place, pull, release
from sim.primitives.moves import approach, move_tip, retract, scan, tool_change, wait
from sim.primitives.screws import align, rotate, seat
from sim.rig import down_orientation
from sim.world import HOME_TEMPLATE, Running, Task, Unreachable, World

Handler = Callable[[World, str, Running, ResolvedStep], Task]
"""A primitive acting on the world: (world, arm, the running action, its step) to a task the world
steps (the parameters: ``sim.primitives``' docstring)."""

HANDLERS: Mapping[str, Handler] = MappingProxyType({
    "approach": approach, "align": align, "seat": seat, "rotate": rotate, "retract": retract, "pick": pick,
    "lift": lift, "place": place, "release": release, "flip": flip, "scan": scan, "tool_change": tool_change,
    "heat": heat, "cut": cut, "grasp": grasp, "pull": pull,
})
READS_DWELL = frozenset({"pick", "release", "align"})  # handlers that spend a step's dwell themselves
PART_SEARCH = 0.06    # m: for a perceived part, the part of its label this near the action's target is the one
LIFT_OFF = 0.01  # m a tool left in contact by a failed action rises straight up before the action ends


def orientation_for(world: World, arm: str, action: Action) -> tuple[float, float, float, float]:
    """How ``arm`` holds its tool through ``action``: as it is for a let-go or going home, leaning
    away from the part for a hold, else straight down."""
    if action.role is Role.LET_GO or action.template == HOME_TEMPLATE:
        return world.rigs[arm].tip()[1]
    body = _body_for(world, action)
    if action.role is Role.TAKE_HOLD and body is not None:
        # lean away from the part being worked on and towards the holding arm's own base
        part = np.asarray(world.body_pose(body)[0])
        target = np.asarray(action.target)
        away, home = target - part, np.asarray(world.cell.arms[arm].base) - target
        lean = np.zeros(3)
        for v in (away, home):
            v = np.array([v[0], v[1], 0.0])
            n = float(np.linalg.norm(v))
            lean += v / n if n > 1e-6 else 0.0
        norm = float(np.linalg.norm(lean))
        lean = lean / norm if norm > 1e-6 else np.array([1.0, 0.0, 0.0])
        return down_orientation(lean, math.radians(world.settings.hold_tilt_deg))
    return down_orientation()


def _body_for(world: World, action: Action) -> int | None:
    """The body of the part ``action`` is for: by the model's id, or for a perceived id the part
    of its label nearest the action's target within ``PART_SEARCH``."""
    if action.part in world.body_of:
        return world.body_of[action.part]
    near = sorted((math.dist(world.body_pose(body)[0], action.target), body) for p, body in world.body_of.items()
                  if world.model.parts[p].label == action.label and world.location(p) == "device")
    return near[0][1] if near and near[0][0] <= PART_SEARCH else None


def run_action(world: World, arm: str, run: Running) -> Task:
    """``run``'s steps on ``arm``, each through its handler, then still for its ``dwell`` (where the
    handler does not spend it itself: the nominal time, as on every executor); a failed step ends
    the action, and so does a move the arm cannot make (``unreachable``, the arm where it was)."""
    for step in run.action.steps:
        run.primitive = step.primitive
        run.step_starts.append((step.primitive, run.cursor))
        run.at_work = step.primitive not in ("approach", "scan") and not (
            step.primitive == "place" and step.bin is not None)
        try:
            failure = yield from HANDLERS[step.primitive](world, arm, run, step)
        except Unreachable as miss:
            failure = (FailureReason.UNREACHABLE, str(miss))
        if failure is not None:
            _let_go_after_failure(run)
            if run.at_work:  # a tool left on the device (a bit on a screw head) lifts straight off it
                tip, _ = world.rigs[arm].tip()
                lift_off = tip + np.array([0.0, 0.0, LIFT_OFF])
                try:
                    yield from move_tip(world, arm, run, lift_off, world.settings.guarded_speed)
                except Unreachable:
                    pass  # an arm at the edge of its reach stays on the device; the failure says why
                else:
                    world.resting.discard(arm)  # off the device now: an idle arm like any other
            return failure
        if step.primitive not in READS_DWELL:
            yield from wait(world, run, float(step.params.get("dwell", 0.0)))
    run.at_work = False
    return None


def _let_go_after_failure(run: Running) -> None:
    """A failed action switches the vacuum off and leaves the part where it is."""
    run.grasp = None
    run.engaged = None
