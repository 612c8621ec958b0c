"""An arm model (``engine.cell.arm_models``) as URDF with primitive link shapes, written at run time.

Each link is a tube (a cylinder of the model's link radius) from its joint to the next joint's
origin and a housing round its joint's axis; the base is a pedestal up to the first joint and the
flange a short disc behind the flange plane. No meshes: the shapes are sized from the model's
lengths, so the arm's reach and its links' swept space are the model's, its looks are not.
"""
from __future__ import annotations

import math
from xml.sax.saxutils import quoteattr

from engine.cell.arm_models import ArmModel

_WHITE = "0.92 0.92 0.92 1"
_GREY = "0.55 0.56 0.58 1"
_FLANGE_DEPTH = 0.02  # m: the disc behind the flange plane
_INERTIAL = ('<inertial><origin xyz="0 0 0"/><mass value="1"/>'
             '<inertia ixx="0.001" ixy="0" ixz="0" iyy="0.001" iyz="0" izz="0.001"/></inertial>')


def _numbers(values: tuple[float, ...] | list[float]) -> str:
    return " ".join(f"{v:.9g}" for v in values)


def _cylinder(start: tuple[float, float, float], end: tuple[float, float, float], radius: float,
              rgba: str) -> str:
    """A cylinder from ``start`` to ``end`` (link frame), as visual and collision."""
    d = [e - s for s, e in zip(start, end, strict=True)]
    length = math.hypot(*d)
    middle = [(s + e) / 2 for s, e in zip(start, end, strict=True)]
    pitch = math.atan2(math.hypot(d[0], d[1]), d[2])
    yaw = math.atan2(d[1], d[0])
    origin = f'<origin xyz="{_numbers(middle)}" rpy="0 {pitch:.9g} {yaw:.9g}"/>'
    shape = f'<geometry><cylinder radius="{radius:.9g}" length="{length:.9g}"/></geometry>'
    return (f'<visual>{origin}{shape}<material name="c{rgba.replace(" ", "_")}"><color rgba="{rgba}"/>'
            f'</material></visual><collision>{origin}{shape}</collision>')


def _link(name: str, shapes: list[str]) -> str:
    return f"<link name={quoteattr(name)}>{_INERTIAL}{''.join(shapes)}</link>"


def arm_urdf(model: ArmModel) -> str:
    """The URDF of ``model``: ``link_base``, then ``link1``.. joined by ``joint1``.. (revolute, the
    model's origins, axes and limits); pybullet's link i is joint i+1's child, the last the flange."""
    r = model.link_radius
    joints = model.joints
    first = joints[0].xyz
    links = [_link("link_base", [_cylinder((0.0, 0.0, 0.0), first, r * 1.25, _GREY)])]
    parts = []
    for i, joint in enumerate(joints):
        name = f"link{i + 1}"
        shapes = []
        if i + 1 < len(joints):
            ahead = joints[i + 1].xyz
            if math.hypot(*ahead) > r:
                shapes.append(_cylinder((0.0, 0.0, 0.0), ahead, r * 0.85, _WHITE))
            ax, ay, az = joint.axis
            shapes.append(_cylinder((-ax * r, -ay * r, -az * r), (ax * r, ay * r, az * r), r, _WHITE))
        else:
            shapes.append(_cylinder((0.0, 0.0, -_FLANGE_DEPTH), (0.0, 0.0, 0.0), r * 0.8, _GREY))
        links.append(_link(name, shapes))
        parent = "link_base" if i == 0 else f"link{i}"
        parts.append(
            f'<joint name="joint{i + 1}" type="revolute"><parent link="{parent}"/><child link="{name}"/>'
            f'<origin xyz="{_numbers(joint.xyz)}" rpy="{_numbers(joint.rpy)}"/><axis xyz="{_numbers(joint.axis)}"/>'
            f'<limit lower="{joint.lower:.9g}" upper="{joint.upper:.9g}" effort="50" velocity="3.14"/></joint>')
    return (f'<?xml version="1.0"?>\n<robot name={quoteattr(model.name)}>'
            + "".join(links) + "".join(parts) + "</robot>\n")
