"""Working a glued joint: heating a part (the heater held on it for the step's time) and cutting
along its joint (a blade drawn over the step's length), each told to the part's ``GlueJoint``."""
from __future__ import annotations

import numpy as np

from engine.actions.factory import ResolvedStep
from engine.records import FailureReason
from sim.adhesive import GlueJoint
from sim.primitives.handling import first_below
from sim.primitives.moves import move_tip, speed_for, target_of, wait
from sim.world import Running, Task, World

REACH = 0.01  # m under the tool within which the heater or blade works on a part's surface
STALL = 0.0005  # m a blade goes into hard adhesive before it stalls


def _joint_under(world: World, arm: str) -> tuple[str | None, GlueJoint | None]:
    """The device part whose surface lies within ``REACH`` under ``arm``'s tool, and its glue (if glued)."""
    tip, _ = world.rigs[arm].tip()
    body, _ = first_below(world, tip + np.array([0.0, 0.0, 0.001]), 0.001 + REACH)
    part = world.part_of.get(body)
    return part, world.glue.get(part) if part is not None else None


def heat(world: World, arm: str, run: Running, step: ResolvedStep) -> Task:
    """Hold the heater at the step's pose (none: where the tool is) for ``seconds``; the part under
    it is brought to ``temperature`` (°C), which softens its adhesive if hot and long enough."""
    if step.pose is not None:
        yield from move_tip(world, arm, run, target_of(run, step), speed_for(world, arm, step))
    seconds = float(step.params["seconds"])
    yield from wait(world, run, seconds)
    _, joint = _joint_under(world, arm)
    if joint is not None:
        joint.heat(float(step.params["temperature"]), seconds, run.cursor)
    return None


def cut(world: World, arm: str, run: Running, step: ResolvedStep) -> Task:
    """Draw the blade from where it is to the step's pose (``length`` along ``axis``) at the guarded
    speed; glue that is not soft stalls it (resistance above ``force``), glue that is lets go."""
    part, joint = _joint_under(world, arm)
    tip, _ = world.rigs[arm].tip()
    target = target_of(run, step) if step.pose is not None else tip
    speed = speed_for(world, arm, step, world.settings.guarded_speed)
    if joint is not None and joint.holds(world.time) and not joint.soft_at(world.time):
        direction = target - tip
        norm = float(np.linalg.norm(direction))
        yield from move_tip(world, arm, run, tip + direction * min(1.0, STALL / max(norm, 1e-9)), speed)
        return (FailureReason.RESISTANCE_STOP, f"resistance above {step.params.get('force')} N cutting under "
                                               f"'{part}': the adhesive is hard ({joint.why_hard(world.time)})")
    started = world.time
    yield from move_tip(world, arm, run, target, speed)
    if joint is not None:
        joint.cut(started, run.cursor)
    return None
