"""Whether an arm's joints can put its tool tip at a point with the tool straight down: a damped
least-squares search over the joints of its model (``engine.cell.arm_models``), within their limits,
in plain Python (``egrap validate`` loads no numpy).

Every bundled model's first joint turns a full turn about the base's vertical axis and a tool
pointing down may take any roll, so whether a point is reached depends only on how far out from the
base axis and how high above the base it lies: the search is made in the arm's own vertical plane.
"""
from __future__ import annotations

import functools
import math
from collections.abc import Sequence

from engine.cell.arm_models import ArmModel, arm_model, joint_frames
from engine.cell.model import Arm
from engine.geometry import Vec3

TURN_LEVER = 0.1       # m: a turn short of the wanted tool orientation counts as the miss of a point this far off
REACHED = 1e-3         # m of miss (position plus turn) within which a point counts as reached
_ITERATIONS = 80
_DAMPING = 1e-4
_SEEDS = ((0.0, 0.0, 0.0), (-0.6, -1.2, 0.0), (0.6, -2.2, 0.0), (-1.2, -0.4, 0.0))  # joints 2, 3, 4 to start from


def _cross(a: Sequence[float], b: Sequence[float]) -> tuple[float, float, float]:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _solve(matrix: list[list[float]], rhs: list[float]) -> list[float]:
    """``matrix`` x = ``rhs`` by Gaussian elimination with partial pivoting (a small, damped system)."""
    n = len(rhs)
    rows = [[*row, value] for row, value in zip(matrix, rhs, strict=True)]
    for col in range(n):
        pivot = max(range(col, n), key=lambda r: abs(rows[r][col]))
        rows[col], rows[pivot] = rows[pivot], rows[col]
        for r in range(col + 1, n):
            factor = rows[r][col] / rows[col][col]
            for c in range(col, n + 1):
                rows[r][c] -= factor * rows[col][c]
    x = [0.0] * n
    for r in range(n - 1, -1, -1):
        x[r] = (rows[r][n] - sum(rows[r][c] * x[c] for c in range(r + 1, n))) / rows[r][r]
    return x


def _miss_and_step(model: ArmModel, q: list[float], flange: Vec3) -> tuple[float, list[float]]:
    """The miss at ``q`` and the damped least-squares step towards ``flange`` with the tool down."""
    frames = joint_frames(model, q)
    end = frames[-1]
    p = (end[0][3], end[1][3], end[2][3])
    z = (end[0][2], end[1][2], end[2][2])
    error = [p[0] - flange[0], p[1] - flange[1], p[2] - flange[2],
             TURN_LEVER * z[0], TURN_LEVER * z[1], TURN_LEVER * (z[2] + 1.0)]
    miss = math.sqrt(sum(e * e for e in error[:3])) + TURN_LEVER * math.acos(max(-1.0, min(1.0, -z[2])))
    columns = []
    for frame, joint in zip(frames, model.joints, strict=True):
        a = joint.axis
        axis = tuple(sum(frame[i][k] * a[k] for k in range(3)) for i in range(3))
        origin = (frame[0][3], frame[1][3], frame[2][3])
        moved = _cross(axis, (p[0] - origin[0], p[1] - origin[1], p[2] - origin[2]))
        turned = _cross(axis, z)
        columns.append([*moved, *(TURN_LEVER * t for t in turned)])
    n = len(columns)
    normal = [[sum(columns[i][k] * columns[j][k] for k in range(6)) + (_DAMPING if i == j else 0.0)
               for j in range(n)] for i in range(n)]
    gradient = [-sum(columns[i][k] * error[k] for k in range(6)) for i in range(n)]
    return miss, _solve(normal, gradient)


def tool_down_miss(model: ArmModel, flange: Vec3) -> float:
    """How far (m, a turn of the tool axis counted at TURN_LEVER) the best joints found come from
    putting ``model``'s flange at ``flange`` (base frame, in the plane x >= 0, y = 0) with the tool
    axis straight down; 0 within REACHED/10."""
    best = math.inf
    for seed in _SEEDS:
        q = [0.0] * model.dof
        q[1:4] = seed[:model.dof - 1][:3]
        for _ in range(_ITERATIONS):
            miss, step = _miss_and_step(model, q, flange)
            best = min(best, miss)
            if miss < REACHED / 10:
                return 0.0
            q = [min(max(v + d, j.lower), j.upper) for v, d, j in zip(q, step, model.joints, strict=True)]
        best = min(best, _miss_and_step(model, q, flange)[0])
        if best < REACHED:
            return best
    return best


@functools.cache
def _cached_miss(model_name: str, out: float, up: float) -> float:
    return tool_down_miss(arm_model(model_name), (out, 0.0, up))


def reach_miss(arm: Arm, tip: Vec3) -> float:
    """How far ``arm`` falls short (m) of putting its tool tip at ``tip`` (world frame) with the tool
    straight down (0: it reaches it); the arm's base is level at its cell position."""
    out = math.hypot(tip[0] - arm.base[0], tip[1] - arm.base[1])
    up = tip[2] + arm.tool.length - arm.base[2]
    return _cached_miss(arm.model.lower(), round(out, 4), round(up, 4))
