"""Rigid poses (position + x, y, z, w quaternion) in numpy: compose, invert, rotate, look-at frames."""
from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

Pose = tuple[tuple[float, float, float], tuple[float, float, float, float]]
Vector = Sequence[float] | np.ndarray  # a point, axis or quaternion: a tuple, a list or a numpy array
FLIP_X = (1.0, 0.0, 0.0, 0.0)  # half a turn about x


def vec3(v: Vector) -> tuple[float, float, float]:
    """A three-element vector as a tuple of floats."""
    return (float(v[0]), float(v[1]), float(v[2]))


def quat(v: Vector) -> tuple[float, float, float, float]:
    """A four-element quaternion (x, y, z, w) as a tuple of floats."""
    return (float(v[0]), float(v[1]), float(v[2]), float(v[3]))


def matrix(q: Vector) -> np.ndarray:
    x, y, z, w = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def quaternion(m: np.ndarray) -> tuple[float, float, float, float]:
    """Unit quaternion (x, y, z, w) of a rotation matrix."""
    t = np.trace(m)
    if t > 0:
        s = math.sqrt(t + 1.0) * 2
        q = ((m[2, 1] - m[1, 2]) / s, (m[0, 2] - m[2, 0]) / s, (m[1, 0] - m[0, 1]) / s, 0.25 * s)
    else:
        i = int(np.argmax(np.diag(m)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = math.sqrt(1.0 + m[i, i] - m[j, j] - m[k, k]) * 2
        v = [0.0, 0.0, 0.0]
        v[i] = 0.25 * s
        v[j] = (m[j, i] + m[i, j]) / s
        v[k] = (m[k, i] + m[i, k]) / s
        q = (v[0], v[1], v[2], (m[k, j] - m[j, k]) / s)
    n = math.sqrt(sum(c * c for c in q))
    return quat([c / n for c in q])


def compose(a: Pose, b: Pose) -> Pose:
    """``a`` then ``b`` expressed in ``a``'s frame."""
    ra = matrix(a[1])
    p = np.asarray(a[0]) + ra @ np.asarray(b[0])
    return (vec3(p), quaternion(ra @ matrix(b[1])))


def invert(a: Pose) -> Pose:
    r = matrix(a[1]).T
    p = -r @ np.asarray(a[0])
    return (vec3(p), quaternion(r))


def transform(a: Pose, point: Vector) -> np.ndarray:
    return np.asarray(a[0]) + matrix(a[1]) @ np.asarray(point, dtype=float)


def axis_angle(axis: Vector, angle: float) -> tuple[float, float, float, float]:
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    s = math.sin(angle / 2)
    return (float(a[0] * s), float(a[1] * s), float(a[2] * s), math.cos(angle / 2))


def rotate_about(pose: Pose, pivot: Vector, q: Vector) -> Pose:
    """``pose`` turned by ``q`` about a line through ``pivot``."""
    r = matrix(q)
    p = np.asarray(pivot) + r @ (np.asarray(pose[0]) - np.asarray(pivot))
    return (vec3(p), quaternion(r @ matrix(pose[1])))


def frame_looking(direction: Vector, forward: Vector) -> np.ndarray:
    """Rotation whose z axis is ``direction`` and whose x axis leans to ``forward``."""
    z = np.asarray(direction, dtype=float)
    z = z / np.linalg.norm(z)
    f = np.asarray(forward, dtype=float)
    x = f - f.dot(z) * z
    if np.linalg.norm(x) < 1e-9:
        x = np.cross(z, [0.0, 1.0, 0.0]) if abs(z[1]) < 0.9 else np.cross(z, [1.0, 0.0, 0.0])
    x = x / np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


def slerp(a: Vector, b: Vector, t: float) -> tuple[float, float, float, float]:
    qa, qb = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    d = float(qa.dot(qb))
    if d < 0:
        qb, d = -qb, -d
    if d > 0.9995:
        q = qa + t * (qb - qa)
    else:
        theta = math.acos(d)
        q = (math.sin((1 - t) * theta) * qa + math.sin(t * theta) * qb) / math.sin(theta)
    return quat(q / np.linalg.norm(q))


def angle_between(a: Vector, b: Vector) -> float:
    d = abs(float(np.dot(a, b)))
    return 2 * math.acos(min(1.0, d))
