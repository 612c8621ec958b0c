"""Planar geometry for footprints and rigid-body offsets (pure Python, no numpy on hot paths)."""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

Vec3 = tuple[float, float, float]
Point = tuple[float, float]
Quat = tuple[float, float, float, float]
IDENTITY: Quat = (0.0, 0.0, 0.0, 1.0)


def rotate(q: Quat, v: Vec3) -> Vec3:
    """Rotate ``v`` by the unit quaternion ``q`` (x, y, z, w)."""
    x, y, z, w = q
    vx, vy, vz = v
    # t = 2 * cross(q.xyz, v); v' = v + w * t + cross(q.xyz, t)
    tx, ty, tz = 2 * (y * vz - z * vy), 2 * (z * vx - x * vz), 2 * (x * vy - y * vx)
    return (vx + w * tx + (y * tz - z * ty), vy + w * ty + (z * tx - x * tz), vz + w * tz + (x * ty - y * tx))


def yaw_of(q: Quat) -> float:
    x, y, z, w = q
    return math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))


def add(a: Vec3, b: Vec3) -> Vec3:
    return (a[0] + b[0], a[1] + b[1], a[2] + b[2])


def distance(a: Sequence[float], b: Sequence[float]) -> float:
    return math.dist(a, b)


def convex_hull(points: Sequence[Point]) -> tuple[Point, ...]:
    """Counter-clockwise hull (Andrew's monotone chain); a convex input comes back as itself."""
    pts = sorted(set(points))
    if len(pts) <= 2:
        return tuple(pts)

    def cross(o: Point, a: Point, b: Point) -> float:
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list[Point] = []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 0:
            lower.pop()
        lower.append(p)
    upper: list[Point] = []
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 0:
            upper.pop()
        upper.append(p)
    return tuple(lower[:-1] + upper[:-1])


@dataclass(frozen=True, slots=True)
class Footprint:
    """A convex outline in the world xy plane (counter-clockwise vertices)."""

    vertices: tuple[Point, ...]
    bbox: tuple[float, float, float, float] = field(init=False, compare=False)

    def __post_init__(self) -> None:
        xs = [p[0] for p in self.vertices]
        ys = [p[1] for p in self.vertices]
        object.__setattr__(self, "bbox", (min(xs), min(ys), max(xs), max(ys)))

    @staticmethod
    def box(center: Point, extent: Point, yaw: float = 0.0) -> Footprint:
        hx, hy = extent[0] / 2, extent[1] / 2
        if hx == hy == 0:
            return Footprint(((center[0], center[1]),))
        c, s = math.cos(yaw), math.sin(yaw)
        corners = [(-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy)]  # counter-clockwise already
        if hx == 0 or hy == 0:
            return Footprint(convex_hull([(center[0] + c * x - s * y, center[1] + s * x + c * y)
                                          for x, y in corners]))
        return Footprint(tuple((center[0] + c * x - s * y, center[1] + s * x + c * y) for x, y in corners))

    @staticmethod
    def polygon(points: Sequence[Point]) -> Footprint:
        return Footprint(convex_hull([(float(x), float(y)) for x, y in points]))

    @property
    def area(self) -> float:
        v = self.vertices
        return abs(sum(v[i][0] * v[i - 1][1] - v[i - 1][0] * v[i][1] for i in range(len(v)))) / 2

    def distance_outside(self, p: Point) -> float:
        """0 inside (or on the edge), else the distance from ``p`` to the outline."""
        v = self.vertices
        if len(v) == 1:
            return math.dist(p, v[0])
        if len(v) >= 3:
            px, py = p
            for i in range(len(v)):
                (ax, ay), (bx, by) = v[i - 1], v[i]
                if (bx - ax) * (py - ay) - (by - ay) * (px - ax) < 0:
                    break  # outside this edge
            else:
                return 0.0
        return min(_segment_distance(p, v[i - 1], v[i]) for i in range(len(v)))

    def overlap_area(self, other: Footprint) -> float:
        """Area of the intersection of two convex footprints."""
        clipped = list(self.vertices)
        clip = other.vertices
        if len(clip) < 3 or len(clipped) < 3:
            return 0.0
        for i in range(len(clip)):
            a, b = clip[i - 1], clip[i]
            src, clipped = clipped, []
            for j in range(len(src)):
                cur, prev = src[j], src[j - 1]
                cur_in, prev_in = _cross(a, b, cur) >= 0, _cross(a, b, prev) >= 0
                if cur_in:
                    if not prev_in:
                        clipped.append(_intersection(prev, cur, a, b))
                    clipped.append(cur)
                elif prev_in:
                    clipped.append(_intersection(prev, cur, a, b))
            if not clipped:
                return 0.0
        return Footprint(tuple(clipped)).area if len(clipped) >= 3 else 0.0


def _cross(o: Point, a: Point, b: Point) -> float:
    return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])


def _segment_distance(p: Point, a: Point, b: Point) -> float:
    dx, dy = b[0] - a[0], b[1] - a[1]
    length2 = dx * dx + dy * dy
    t = 0.0 if length2 == 0 else max(0.0, min(1.0, ((p[0] - a[0]) * dx + (p[1] - a[1]) * dy) / length2))
    return math.dist(p, (a[0] + t * dx, a[1] + t * dy))


def _intersection(p: Point, q: Point, a: Point, b: Point) -> Point:
    """Where segment p-q crosses the line a-b."""
    d1, d2 = _cross(a, b, p), _cross(a, b, q)
    t = d1 / (d1 - d2)
    return (p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1]))


# -- orientations ------------------------------------------------------------------------------
TOOL_AXIS: Vec3 = (0.0, 0.0, -1.0)  # the way a tool in its default pose points: straight down


def quat_mul(a: Quat, b: Quat) -> Quat:
    """The rotation ``b`` followed by ``a`` (Hamilton product, x, y, z, w)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return (aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz)


def quat_from_rpy(roll: float, pitch: float, yaw: float) -> Quat:
    """Roll about x, then pitch about y, then yaw about z (fixed axes, degrees): Rz·Ry·Rx."""
    r, p, y = (math.radians(v) / 2 for v in (roll, pitch, yaw))
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    return (sr * cp * cy - cr * sp * sy, cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy, cr * cp * cy + sr * sp * sy)


def rpy_of(q: Quat) -> Vec3:
    """Roll, pitch, yaw (degrees) of a unit quaternion, the inverse of :func:`quat_from_rpy`."""
    x, y, z, w = q
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return (math.degrees(roll), math.degrees(pitch), math.degrees(yaw))


def quat_between(a: Vec3, b: Vec3) -> Quat:
    """The shortest rotation turning direction ``a`` into direction ``b`` (neither zero)."""
    na, nb = math.sqrt(sum(v * v for v in a)), math.sqrt(sum(v * v for v in b))
    ua, ub = tuple(v / na for v in a), tuple(v / nb for v in b)
    dot = sum(ua[i] * ub[i] for i in range(3))
    if dot < -1 + 1e-12:  # opposite: half a turn about any axis square to a
        axis = (1.0, 0.0, 0.0) if abs(ua[0]) < 0.9 else (0.0, 1.0, 0.0)
        cx = (ua[1] * axis[2] - ua[2] * axis[1], ua[2] * axis[0] - ua[0] * axis[2], ua[0] * axis[1] - ua[1] * axis[0])
        n = math.sqrt(sum(v * v for v in cx))
        return (cx[0] / n, cx[1] / n, cx[2] / n, 0.0)
    cross = (ua[1] * ub[2] - ua[2] * ub[1], ua[2] * ub[0] - ua[0] * ub[2], ua[0] * ub[1] - ua[1] * ub[0])
    q = (*cross, 1 + dot)
    n = math.sqrt(sum(v * v for v in q))
    return (q[0] / n, q[1] / n, q[2] / n, q[3] / n)


def angle_between(a: Quat, b: Quat) -> float:
    """The angle (degrees) of the rotation taking orientation ``a`` to ``b``."""
    dot = abs(sum(a[i] * b[i] for i in range(4)))
    return math.degrees(2 * math.acos(min(1.0, dot)))


def unit(v: Vec3) -> Vec3:
    n = math.sqrt(sum(c * c for c in v))
    return (v[0] / n, v[1] / n, v[2] / n)


def scale(v: Vec3, k: float) -> Vec3:
    return (v[0] * k, v[1] * k, v[2] * k)
