"""World frame (metres) to each arm's base frame (millimetres) and back, and the target checks.

A target is refused, before anything is sent, when it lies beyond the arm's reach from its base
or outside the cell's safety box. Moves are straight lines between checked targets; the reach
sphere and the box are convex, so a segment between two accepted targets stays accepted.
"""
from __future__ import annotations

import math

from engine.cell.model import Arm, Cell
from engine.errors import EgrapError
from engine.geometry import Vec3

MM = 1000.0


class TargetRefused(EgrapError):
    """A target the cell's limits forbid; nothing was sent for it."""


def to_arm_mm(arm: Arm, world: Vec3) -> Vec3:
    """``world`` (m) in ``arm``'s base frame (mm)."""
    yaw = math.radians(arm.controller.base_yaw if arm.controller else 0.0)
    dx, dy, dz = (world[i] - arm.base[i] for i in range(3))
    c, s = math.cos(yaw), math.sin(yaw)
    return (MM * (c * dx + s * dy), MM * (-s * dx + c * dy), MM * dz)


def to_world(arm: Arm, arm_mm: Vec3) -> Vec3:
    """A point of ``arm``'s base frame (mm) in the world frame (m)."""
    yaw = math.radians(arm.controller.base_yaw if arm.controller else 0.0)
    x, y, z = (v / MM for v in arm_mm)
    c, s = math.cos(yaw), math.sin(yaw)
    return (arm.base[0] + c * x - s * y, arm.base[1] + s * x + c * y, arm.base[2] + z)


def refusal(cell: Cell, arm: Arm, target: Vec3) -> str | None:
    """Why ``target`` may not be sent to ``arm`` (None: it may)."""
    if not all(math.isfinite(v) for v in target):
        return f"target {target} is not a finite point"
    reach = math.dist(arm.base, target)
    if reach > arm.reach:
        return (f"target ({target[0]:.4f}, {target[1]:.4f}, {target[2]:.4f}) m is {reach:.3f} m from the "
                f"base of arm '{arm.name}', beyond its reach of {arm.reach:g} m")
    if cell.box is None:
        return f"cell '{cell.name}' has no safety.box; a real-arm run needs one"
    if not cell.box.contains(target):
        return (f"target ({target[0]:.4f}, {target[1]:.4f}, {target[2]:.4f}) m lies outside the safety "
                f"box {cell.box.lo}..{cell.box.hi} of cell '{cell.name}'")
    return None


def check_target(cell: Cell, arm: Arm, target: Vec3) -> None:
    why = refusal(cell, arm, target)
    if why is not None:
        raise TargetRefused(f"arm '{arm.name}': refused, nothing sent: {why}")
