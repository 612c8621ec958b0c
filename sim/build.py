"""Static bodies of the world: the bench, the holder fixture, the bins and the device's parts.

Every body is kinematic (mass 0): the world moves bodies by setting their poses,
never by integrating dynamics, so a coarse tick stays exact and fast.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from engine.geometry import Vec3
from sim.bullet import pb
from sim.materials import BIN, FIXTURE, MATERIALS, Material
from sim.model import DeviceModel, ModelPart
from sim.poses import FLIP_X, Pose, Vector, compose, vec3

BENCH_DROP = 0.02        # m: the bench top (where bins stand) lies this far below the holder's support plane
BIN_WALL_HEIGHT = 0.03
_RECESS_RGBA = (0.05, 0.05, 0.06, 1.0)
# What a cylinder piece is drawn with: a mesh of radius 1 and length 1, scaled per piece. pybullet's own
# visual cylinder is drawn about 0.9 mm wider and taller than its shape, more than a screw's capture
# tolerance: a camera would see every head, platter and ring bigger and higher than the body it touches.
MESHES = Path(__file__).with_name("meshes")
UNIT_CYLINDER = str(MESHES / "unit_cylinder.obj")
SCREW_HEAD = str(MESHES / "screw_head.obj")   # the same with its top rim bevelled, as a pan head's
_TURNED_OVER = (1.0, 0.0, 0.0, 0.0)           # half a turn about x
Rgba = tuple[float, float, float, float]


@dataclass(frozen=True, slots=True)
class Shape:
    kind: int                         # pb.GEOM_BOX or pb.GEOM_CYLINDER
    half: Vec3                        # box half extents, or (radius, radius, half length)
    offset: Vec3 = (0.0, 0.0, 0.0)
    rgba: Rgba | None = None
    collides: bool = True
    look: str = UNIT_CYLINDER         # a cylinder's drawing: a mesh of radius 1 and length 1 about z
    upside_down: bool = False         # the look turned over (its top towards -z)


def box(center: Sequence[float], size: Sequence[float], *, rgba: Rgba | None = None, collides: bool = True) -> Shape:
    """A box piece of a body: ``center`` in the body's frame and ``size`` its full edges (m), ``rgba``
    its colour (None: the body's material), ``collides`` whether it collides (else it is only seen)."""
    return Shape(pb.GEOM_BOX, (size[0] / 2, size[1] / 2, size[2] / 2), vec3(center), rgba, collides)


def cylinder(center: Sequence[float], radius: float, length: float, *, rgba: Rgba | None = None,
             collides: bool = True, look: str = UNIT_CYLINDER, upside_down: bool = False) -> Shape:
    """A cylinder piece along the body's z axis: ``center`` in the body's frame, ``radius`` and
    ``length`` (m); ``rgba`` and ``collides`` as for ``box``; ``look`` the mesh it is drawn with,
    turned over where ``upside_down``."""
    return Shape(pb.GEOM_CYLINDER, (radius, radius, length / 2), vec3(center), rgba, collides, look, upside_down)


def make_body(client: int, shapes: Sequence[Shape], material: Material, pose: Pose) -> int:
    """One static body in pybullet ``client`` from the box/cylinder pieces ``shapes`` (collision for
    those that collide, visual for all, a cylinder drawn as ``UNIT_CYLINDER`` scaled to it), coloured
    by ``material`` where a piece has no colour of its own, its frame at ``pose`` in the world."""
    solid = [s for s in shapes if s.collides]

    def arrays(items: Sequence[Shape], visual: bool) -> dict[str, list]:
        out: dict[str, list] = {"shapeTypes": [s.kind for s in items],
                                "halfExtents": [list(s.half) for s in items],
                                "radii": [s.half[0] for s in items],
                                "lengths": [2 * s.half[2] for s in items],
                                ("visualFramePositions" if visual else "collisionFramePositions"):
                                    [list(s.offset) for s in items]}
        if visual:
            drawn = [s.kind == pb.GEOM_CYLINDER for s in items]
            out["shapeTypes"] = [pb.GEOM_MESH if mesh else s.kind for s, mesh in zip(items, drawn, strict=True)]
            out["fileNames"] = [s.look if mesh else "" for s, mesh in zip(items, drawn, strict=True)]
            out["meshScales"] = [[s.half[0], s.half[1], 2 * s.half[2]] if mesh else [1.0, 1.0, 1.0]
                                 for s, mesh in zip(items, drawn, strict=True)]
            out["visualFrameOrientations"] = [_TURNED_OVER if s.upside_down else (0.0, 0.0, 0.0, 1.0) for s in items]
            out["rgbaColors"] = [list(s.rgba or material.rgba) for s in items]
        return out

    collision = pb.createCollisionShapeArray(**arrays(solid, False), physicsClientId=client) if solid else -1
    visual = pb.createVisualShapeArray(**arrays(shapes, True), physicsClientId=client)
    return pb.createMultiBody(0, collision, visual, pose[0], pose[1], physicsClientId=client)


def device_pose(model: DeviceModel, holder: Vec3, first_side_up: bool) -> Pose:
    """Where the device frame sits when seated in the holder with either side up.

    Turned over, the chassis's top rim rests on the holder (the parts above it are gone by then)."""
    if first_side_up:
        return (vec3(holder), (0.0, 0.0, 0.0, 1.0))
    root = model.parts[model.root]
    rim = root.center[2] + root.size[2] / 2
    return ((holder[0], holder[1], holder[2] + rim), FLIP_X)


def part_pose(device: Pose, part: ModelPart) -> Pose:
    return compose(device, (part.center, (0.0, 0.0, 0.0, 1.0)))


def part_shapes(part: ModelPart) -> list[Shape]:
    """The part's pieces relative to its bounding-box centre (device-frame axes)."""
    sx, sy, sz = part.size
    if part.shape == "box":
        return [box((0, 0, 0), part.size)]
    if part.shape == "disc":
        return [cylinder((0, 0, 0), sx / 2, sz)]
    if part.shape == "screw":
        top = part.outward * sz / 2
        star = [box((0, 0, top), (sx * 0.55, sx * 0.14, 0.0002), rgba=_RECESS_RGBA, collides=False),
                box((0, 0, top), (sx * 0.14, sx * 0.55, 0.0002), rgba=_RECESS_RGBA, collides=False)]
        return [cylinder((0, 0, 0), sx / 2, sz, look=SCREW_HEAD, upside_down=part.outward < 0), *star]
    # tray: floor, four walls, an optional hub
    f0, f1 = part.tray_floor()
    w = part.wall
    shapes = [box((0, 0, (f0 + f1) / 2 - part.center[2]), (sx, sy, f1 - f0)),
              box((0, sy / 2 - w / 2, 0), (sx, w, sz)), box((0, -sy / 2 + w / 2, 0), (sx, w, sz)),
              box((sx / 2 - w / 2, 0, 0), (w, sy - 2 * w, sz)), box((-sx / 2 + w / 2, 0, 0), (w, sy - 2 * w, sz))]
    if part.hub is not None:
        length = part.hub.top - f1
        shapes.append(cylinder((part.hub.at[0] - part.center[0], part.hub.at[1] - part.center[1],
                                f1 + length / 2 - part.center[2]), part.hub.diameter / 2, length))
    return shapes


def build_part(client: int, part: ModelPart, device: Pose) -> int:
    return make_body(client, part_shapes(part), MATERIALS[part.material], part_pose(device, part))


def build_holder(client: int, model: DeviceModel, holder: Vec3) -> int:
    """Two rails under the long edges and end stops at both ends: the device rests on z = holder."""
    length, width, _ = model.size
    rail = 0.012
    shapes = [box((0, s * (width / 2 - rail / 2), -BENCH_DROP / 2), (length * 0.9, rail, BENCH_DROP))
              for s in (-1, 1)]
    shapes += [box((s * (length / 2 + 0.004), 0, -BENCH_DROP / 2 + 0.004), (0.006, width * 0.6, BENCH_DROP + 0.008))
               for s in (-1, 1)]
    return make_body(client, shapes, FIXTURE, (vec3(holder), (0, 0, 0, 1)))


@dataclass(frozen=True, slots=True)
class BinBody:
    name: str
    body: int
    center: Vec3       # drop point (the cell's bin position)
    floor_z: float
    half: tuple[float, float]  # inner half extents

    def contains(self, point: Vector) -> bool:
        return all(abs(point[i] - self.center[i]) <= self.half[i] for i in range(2))


def build_bin(client: int, name: str, position: Vec3, holder: Vec3, small: bool) -> BinBody:
    """An open tray on the bench under the bin's drop point, in pybullet ``client``: the cell's bin
    ``name`` and drop point ``position``; ``holder`` is the device holder's position (the bench lies
    ``BENCH_DROP`` below it); ``small``: the screws' smaller tray."""
    sx, sy = (0.10, 0.10) if small else (0.18, 0.14)
    floor = holder[2] - BENCH_DROP
    h, w = BIN_WALL_HEIGHT, 0.004
    shapes = [box((0, 0, w / 2), (sx, sy, w)),
              box((0, sy / 2, h / 2), (sx, w, h)), box((0, -sy / 2, h / 2), (sx, w, h)),
              box((sx / 2, 0, h / 2), (w, sy, h)), box((-sx / 2, 0, h / 2), (w, sy, h))]
    body = make_body(client, shapes, BIN, ((position[0], position[1], floor), (0, 0, 0, 1)))
    return BinBody(name, body, vec3(position), floor + w, (sx / 2 - w, sy / 2 - w))


def aabb(client: int, body: int) -> tuple[np.ndarray, np.ndarray]:
    lo, hi = pb.getAABB(body, -1, physicsClientId=client)
    return np.asarray(lo), np.asarray(hi)
