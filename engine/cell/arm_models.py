"""Arm models: each a chain of revolute joints from the base to the flange, read from the bundled
``device_packs/arms/*.yaml`` (joint origins, axes and limits from UFACTORY's published descriptions;
the sources are listed there and in docs/sim.md), and their forward kinematics in plain Python (no
numpy: ``egrap validate`` loads none). A cell arm's ``model`` names one, matched without regard to case.
"""
from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from engine.errors import InvalidInputError, Problem, UsageError
from engine.geometry import Vec3
from engine.pack.documents import ARM_MODELS, load_checked
from engine.pack.yaml_source import Document, display_path
from engine.suggest import did_you_mean

Matrix = tuple[tuple[float, ...], ...]  # 4x4 homogeneous transform, by rows


@dataclass(frozen=True, slots=True)
class ArmJoint:
    """A revolute joint: its frame's origin in the parent link's frame (``xyz`` m, ``rpy`` radians
    about fixed x, y, z), its axis in its own frame, its limits (radians)."""

    xyz: Vec3
    rpy: Vec3
    axis: Vec3
    lower: float
    upper: float


@dataclass(frozen=True, slots=True)
class ArmModel:
    """An arm model: its joints from the base to the flange (the last joint's frame, whose z axis
    is the tool axis) and the radius of the primitive link shapes the sim builds."""

    name: str
    link_radius: float
    joints: tuple[ArmJoint, ...]
    source: str

    @property
    def dof(self) -> int:
        """How many joints the arm has."""
        return len(self.joints)


def bundled_arm_files() -> list[Path]:
    """The arm model files shipped in ``device_packs/arms``."""
    return sorted((Path(str(resources.files("device_packs"))) / "arms").glob("*.yaml"))


def _joint(raw: Mapping[str, Any]) -> ArmJoint:
    """One joint entry of a (validated) model file, in radians."""
    x, y, z, roll, pitch, yaw = (float(v) for v in raw["origin"])
    lower, upper = (math.radians(float(v)) for v in raw["limits"])
    ax, ay, az = (float(v) for v in raw.get("axis", (0.0, 0.0, 1.0)))
    return ArmJoint((x, y, z), (math.radians(roll), math.radians(pitch), math.radians(yaw)), (ax, ay, az),
                    lower, upper)


def _model_problems(document: Document) -> list[Problem]:
    """Meaning problems of a model file whose shape is right: limits in order, unit axes."""
    problems = []
    for name, model in document.data["models"].items():
        for i, joint in enumerate(model["joints"]):
            lower, upper = joint["limits"]
            if lower >= upper:
                problems.append(document.problem(("models", name, "joints", i, "limits"), f"lower limit {lower} "
                                                 f"must be below the upper {upper} (degrees)"))
            axis = joint.get("axis", (0, 0, 1))
            if abs(math.hypot(*axis) - 1.0) > 1e-6:
                problems.append(document.problem(("models", name, "joints", i, "axis"), f"axis {axis} must be "
                                                 f"a unit vector (length 1, e.g. [0, 0, 1])"))
    return problems


def read_arm_models(file: Path) -> dict[str, ArmModel]:
    """The models of one arm model file, by lower-case name; InvalidInputError with every problem."""
    document = load_checked(file, ARM_MODELS, display_name=display_path(file))
    problems = _model_problems(document)
    if problems:
        raise InvalidInputError(problems)
    return {name.lower(): ArmModel(name, float(raw["link_radius"]), tuple(_joint(j) for j in raw["joints"]),
                                   document.file)
            for name, raw in document.data["models"].items()}


@functools.cache
def arm_models() -> Mapping[str, ArmModel]:
    """Every bundled arm model, by lower-case name."""
    found: dict[str, ArmModel] = {}
    for file in bundled_arm_files():
        found.update(read_arm_models(file))
    return found


def model_names() -> list[str]:
    """The bundled models' names as written."""
    return sorted(model.name for model in arm_models().values())


def arm_model(name: str) -> ArmModel:
    """The bundled model ``name`` (any case); UsageError naming the models there are."""
    model = arm_models().get(name.lower())
    if model is None:
        names = model_names()
        raise UsageError(f"no arm model '{name}'{did_you_mean(name, names)} (models: {', '.join(names)}; "
                         f"device_packs/arms/)")
    return model


# --- forward kinematics (plain Python) ----------------------------------------------------------
def _multiply(a: Matrix, b: Matrix) -> Matrix:
    return tuple(tuple(float(sum(a[i][k] * b[k][j] for k in range(4))) for j in range(4)) for i in range(4))


def _transform(xyz: Sequence[float], rotation: Sequence[Sequence[float]]) -> Matrix:
    r = rotation
    return ((r[0][0], r[0][1], r[0][2], xyz[0]), (r[1][0], r[1][1], r[1][2], xyz[1]),
            (r[2][0], r[2][1], r[2][2], xyz[2]), (0.0, 0.0, 0.0, 1.0))


def rpy_matrix(rpy: Sequence[float]) -> tuple[tuple[float, float, float], ...]:
    """The rotation of URDF's ``rpy``: roll about x, then pitch about y, then yaw about z (fixed axes)."""
    (cr, sr), (cp, sp), (cy, sy) = ((math.cos(a), math.sin(a)) for a in rpy)
    return ((cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
            (sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
            (-sp, cp * sr, cp * cr))


def _about(axis: Vec3, angle: float) -> tuple[tuple[float, float, float], ...]:
    """Rotation by ``angle`` about the unit ``axis`` (Rodrigues)."""
    x, y, z = axis
    c, s = math.cos(angle), math.sin(angle)
    t = 1 - c
    return ((t * x * x + c, t * x * y - s * z, t * x * z + s * y),
            (t * x * y + s * z, t * y * y + c, t * y * z - s * x),
            (t * x * z - s * y, t * y * z + s * x, t * z * z + c))


def joint_frames(model: ArmModel, q: Sequence[float]) -> list[Matrix]:
    """Each joint's frame in the base frame at joint angles ``q`` (radians), turned by its angle;
    the last is the flange."""
    if len(q) != model.dof:
        raise ValueError(f"{len(q)} joint angles for the {model.dof} joints of a {model.name}")
    frame: Matrix = _transform((0.0, 0.0, 0.0), ((1.0, 0.0, 0.0), (0.0, 1.0, 0.0), (0.0, 0.0, 1.0)))
    frames = []
    for joint, angle in zip(model.joints, q, strict=True):
        frame = _multiply(frame, _transform(joint.xyz, rpy_matrix(joint.rpy)))
        frame = _multiply(frame, _transform((0.0, 0.0, 0.0), _about(joint.axis, angle)))
        frames.append(frame)
    return frames


def flange_pose(model: ArmModel, q: Sequence[float]) -> Matrix:
    """The flange frame in the base frame at joint angles ``q`` (radians)."""
    return joint_frames(model, q)[-1]
