"""World frame (metres) to each arm's base frame (millimetres) and back, and the move checks.

A move is refused, before anything is sent, when its tool point (TCP) lies beyond the arm's reach
from its base, or its tool point or its flange (the tool's length back along the tool, from the
controller's ``tcp_offset``) leaves the cell's safety box anywhere along the move. Moves are
straight lines of the tool point: where the tool keeps its orientation the flange moves in a
parallel line, and the reach sphere and the box are convex, so the two ends stand for the whole
move; where it turns, the flange sweeps an arc, checked every ``TURN_STEP_DEG`` of the turn
(between two checks it strays at most 0.1 mm from their chord for a 0.15 m tool).
"""
from __future__ import annotations

import math

from engine.cell.model import Arm, Cell
from engine.errors import EgrapError
from engine.geometry import Quat, Vec3, quat_from_rpy, quat_mul, rotate

MM = 1000.0
TURN_STEP_DEG = 5.0  # a turning move's flange is checked at least this often (degrees of the turn)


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


def _in_world(arm: Arm, arm_vector: Vec3) -> Vec3:
    """A direction of ``arm``'s base frame in the world frame (no offset)."""
    return rotate(quat_from_rpy(0.0, 0.0, arm.controller.base_yaw if arm.controller else 0.0), arm_vector)


def flange_point(arm: Arm, tcp: Vec3, turn: Quat) -> Vec3:
    """Where ``arm``'s flange is (world, m) with its tool point at ``tcp`` (world, m) turned ``turn``
    (the tool's orientation in the arm's frame): the tool point less the controller's
    ``tcp_offset`` turned with the flange."""
    offset = arm.controller.tcp_offset if arm.controller else (0.0,) * 6
    x, y, z, w = quat_from_rpy(*offset[3:])
    flange_turn = quat_mul(turn, (-x, -y, -z, w))
    back = _in_world(arm, rotate(flange_turn, (offset[0], offset[1], offset[2])))
    return (tcp[0] - back[0], tcp[1] - back[1], tcp[2] - back[2])


def _between(a: Quat, b: Quat, k: float) -> Quat:
    """The orientation ``k`` (0..1) of the way from ``a`` to ``b`` (normalised linear blend, the
    short way round)."""
    sign = -1.0 if sum(a[i] * b[i] for i in range(4)) < 0 else 1.0
    q = tuple((1 - k) * a[i] + k * sign * b[i] for i in range(4))
    n = math.sqrt(sum(v * v for v in q))
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def _turn_deg(a: Quat, b: Quat) -> float:
    return math.degrees(2 * math.acos(min(1.0, abs(sum(a[i] * b[i] for i in range(4))))))


def move_refusal(cell: Cell, arm: Arm, start: tuple[Vec3, Vec3], target: tuple[Vec3, Vec3]) -> str | None:
    """Why the move of ``arm``'s tool from ``start`` to ``target`` (each the tool point, world m,
    and its roll, pitch, yaw in the arm's frame, degrees) may not be sent (None: it may)."""
    why = _reach_refusal(arm, target[0])
    if why is not None:
        return why
    a, b = quat_from_rpy(*start[1]), quat_from_rpy(*target[1])
    steps = max(1, math.ceil(_turn_deg(a, b) / TURN_STEP_DEG))
    for i in range(steps + 1):
        k = i / steps
        tcp = tuple(start[0][j] + k * (target[0][j] - start[0][j]) for j in range(3))
        flange = flange_point(arm, tcp, _between(a, b, k))  # type: ignore[arg-type]
        for what, point in (("tool point", tcp), ("flange", flange)):
            outside = _outside_box(cell, what, point)  # type: ignore[arg-type]
            if outside is not None:
                where = "at the start" if i == 0 else "at the target" if i == steps else f"{k:.0%} of the way"
                return (f"{outside} {where} of the move from ({_m(start[0])}) m to ({_m(target[0])}) m "
                        f"(tool turned {_deg(start[1])} -> {_deg(target[1])} deg)")
    return None


def pose_refusal(cell: Cell, arm: Arm, pose: tuple[Vec3, Vec3]) -> str | None:
    """Why ``arm``'s tool may not be at ``pose`` (tool point in the world, m; its roll, pitch, yaw,
    degrees): its tool point or flange outside the safety box (None: it may)."""
    flange = flange_point(arm, pose[0], quat_from_rpy(*pose[1]))
    return next((why for why in (_outside_box(cell, "tool point", pose[0]), _outside_box(cell, "flange", flange))
                 if why is not None), None)


def _outside_box(cell: Cell, what: str, point: Vec3) -> str | None:
    if cell.box is None:
        return f"cell '{cell.name}' has no safety.box; a real-arm run needs one"
    if cell.box.contains(point):
        return None
    return (f"the {what} at ({_m(point)}) m lies outside the safety box {cell.box.lo}..{cell.box.hi} "
            f"of cell '{cell.name}'")


def _m(point: Vec3) -> str:
    return ", ".join(f"{v:.4f}" for v in point)


def _deg(rpy: Vec3) -> str:
    return "(" + ", ".join(f"{v:.0f}" for v in rpy) + ")"


def _reach_refusal(arm: Arm, target: Vec3) -> str | None:
    """Why the tool point may not be sent to ``target`` (None: it may): not finite, or beyond the
    arm's reach."""
    if not all(math.isfinite(v) for v in target):
        return f"target {target} is not a finite point"
    reach = math.dist(arm.base, target)
    if reach > arm.reach:
        return (f"target ({target[0]:.4f}, {target[1]:.4f}, {target[2]:.4f}) m is {reach:.3f} m from the "
                f"base of arm '{arm.name}', beyond its reach of {arm.reach:g} m")
    return None


def check_move(cell: Cell, arm: Arm, start: tuple[Vec3, Vec3], target: tuple[Vec3, Vec3]) -> None:
    """Refuse (TargetRefused) the move ``move_refusal`` finds fault with."""
    why = move_refusal(cell, arm, start, target)
    if why is not None:
        raise TargetRefused(f"arm '{arm.name}': refused, nothing sent: {why}")
