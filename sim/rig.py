"""An arm in the world: the cell arm's model (``engine.cell.arm_models``: xArm5, xArm6, UF850) built
from its description at the cell's base pose, its tool body, IK and tool-path planning.

The arm is kinematic: joints are set, never driven. The tool is its own body
kept on the flange; the tool frame is the flange frame, its z axis the tool
axis, pointing from the flange to the tip (bit tip or suction cup). A pose the
arm's joints cannot give (out of reach, past a joint limit, or a tool
orientation a 5-DoF wrist cannot take) is missed, and the miss is what IK
reports.
"""
from __future__ import annotations

import math
import os
import tempfile
import time
from dataclasses import dataclass, field

import numpy as np

from engine.cell.arm_models import arm_model
from engine.cell.arm_reach import TURN_LEVER
from engine.cell.model import Arm
from engine.geometry import Vec3
from sim.arm_urdf import arm_urdf
from sim.build import Shape, box, cylinder, make_body
from sim.bullet import pb
from sim.materials import Material
from sim.motion import JointPath
from sim.poses import Pose, angle_between, frame_looking, quat, quaternion, slerp, vec3

WAYPOINT_SPACING = 0.02     # m between IK waypoints along a tool path
WAYPOINT_TURN = math.radians(10)
WAYPOINT_SLACK = 0.01      # m a waypoint between the ends may miss the line by
IK_TOLERANCE = 2e-5         # m
IK_ROUNDS = 20
_TOOL_MATERIAL = Material((0.16, 0.17, 0.19, 1.0), 0.0, False)
_BIT_RGBA = (0.78, 0.78, 0.80, 1.0)
_CUP_RGBA = (0.85, 0.45, 0.10, 1.0)
_CAMERA_RGBA = (0.05, 0.05, 0.05, 1.0)
BIT_RADIUS = 0.002   # m: the screwdriver's bit, a cylinder up the tool axis from the tip
BIT_LENGTH = 0.015   # m
PEEK = 0.0015        # m: how far fine alignment moves past the bit to look again for a head it hid


def past_the_bit(camera_to_world: np.ndarray, tip: np.ndarray) -> np.ndarray:
    """The in-plane move (dx, dy, 0; ``PEEK`` long) that brings into a tool camera's view a head the
    bit hides from it: the bit stands between the camera and what lies beyond it, so the move is
    from the camera towards the tool axis (the camera at ``camera_to_world``, the axis through
    ``tip``)."""
    away = np.asarray(tip, dtype=float)[:2] - np.asarray(camera_to_world)[:2, 3]
    size = float(np.hypot(*away))
    return np.zeros(3) if size < 1e-9 else np.array([*(PEEK * away / size), 0.0])


def tool_shapes(arm: Arm) -> list[Shape]:
    """The tool as pieces along its axis: a screwdriver (housing, nose, bit, RGB-D camera) or a vacuum
    gripper (body, stem, cup); the housing has the cell's tool radius."""
    length, radius = arm.tool.length, arm.tool.radius
    if "screwdriver" in arm.capabilities:
        housing = length - 0.05
        shapes = [cylinder((0, 0, housing / 2), radius, housing),
                  cylinder((0, 0, housing + 0.0175), 0.009, 0.035),
                  cylinder((0, 0, length - BIT_LENGTH / 2), BIT_RADIUS, BIT_LENGTH, rgba=_BIT_RGBA)]
        if arm.cameras:  # the RGB-D camera on the housing (see sim.cameras for its mount)
            shapes.append(box((0, -0.045, 0.05), (0.025, 0.025, 0.09), rgba=_CAMERA_RGBA))
        return shapes
    body = length - 0.06
    return [cylinder((0, 0, body / 2), radius, body),
            cylinder((0, 0, body + 0.025), 0.006, 0.05),
            cylinder((0, 0, length - 0.005), 0.009, 0.01, rgba=_CUP_RGBA)]


def down_orientation(lean: np.ndarray | None = None, tilt: float = 0.0) -> tuple[float, float, float, float]:
    """Tool axis straight down (x of the tool along world x); with ``lean`` (a horizontal unit vector)
    and ``tilt``, the tool body leans that way by ``tilt`` radians."""
    direction = np.array([0.0, 0.0, -1.0])
    if lean is not None and tilt:
        direction = np.array([-lean[0] * math.sin(tilt), -lean[1] * math.sin(tilt), -math.cos(tilt)])
    return quaternion(frame_looking(direction, [1.0, 0.0, 0.0]))


@dataclass
class Timers:
    """Wall-clock seconds the world spends per kind of work (for the benchmark)."""

    ik: float = 0.0
    render: float = 0.0
    step: float = 0.0
    frames: int = 0
    ik_calls: int = 0
    ticks: int = 0
    contact_queries: int = 0
    by_camera: dict[str, int] = field(default_factory=dict)


class ArmRig:
    def __init__(self, client: int, arm: Arm, holder: Vec3, timers: Timers):
        """The cell's ``arm`` loaded into pybullet ``client`` at its base, turned to face the device
        ``holder``; its IK time adds up in ``timers``."""
        self.client, self.arm, self.timers = client, arm, timers
        base = np.asarray(arm.base, dtype=float)
        yaw = math.atan2(holder[1] - base[1], holder[0] - base[0])
        self.model = arm_model(arm.model)
        self.base: Pose = (vec3(base), quat(pb.getQuaternionFromEuler((0, 0, yaw))))  # the arm's base frame
        self.body = _load_urdf(client, arm_urdf(self.model), self.base)
        self.joint_ids = tuple(range(self.model.dof))  # pybullet's joint i moves link i; the last is the flange
        self.flange_link = self.model.dof - 1
        info = [pb.getJointInfo(self.body, j, physicsClientId=client) for j in self.joint_ids]
        self.lower = [i[8] for i in info]
        self.upper = [i[9] for i in info]
        self.length = arm.tool.length
        self.tool = make_body(client, tool_shapes(arm), _TOOL_MATERIAL, ((0, 0, 0), (0, 0, 0, 1)))
        self.joints = np.zeros(self.model.dof)
        self.rest = np.zeros(self.model.dof)

    # --- state ---------------------------------------------------------------------------------
    def set_joints(self, q: np.ndarray) -> None:
        """Put the arm at joints ``q`` at once (at rest), its tool on the flange."""
        ids = self.joint_ids
        if len(q) != len(ids):
            raise ValueError(f"{len(q)} joint values for the {len(ids)} joints of the {self.model.name}")
        pb.resetJointStatesMultiDof(self.body, ids, [[float(v)] for v in q], [[0.0]] * len(ids),
                                    physicsClientId=self.client)  # one call: the same state as one a joint
        self.joints = np.array(q, dtype=float)
        pb.resetBasePositionAndOrientation(self.tool, *self.flange(), physicsClientId=self.client)

    def flange(self) -> Pose:
        state = pb.getLinkState(self.body, self.flange_link, computeForwardKinematics=True,
                                physicsClientId=self.client)
        return (tuple(state[4]), tuple(state[5]))

    def tip(self) -> tuple[np.ndarray, tuple[float, float, float, float]]:
        """Tool tip position and the tool orientation."""
        position, orientation = pb.getBasePositionAndOrientation(self.tool, physicsClientId=self.client)
        axis = np.asarray(pb.getMatrixFromQuaternion(orientation)).reshape(3, 3)[:, 2]
        return np.asarray(position) + axis * self.length, tuple(orientation)

    # --- inverse kinematics ----------------------------------------------------------------------
    def solve(self, tip: np.ndarray, orientation: tuple[float, float, float, float]) -> tuple[np.ndarray, float]:
        """Joints that put the tool tip at ``tip`` with ``orientation``, searched from the current joints
        (then from the rest pose); with the remaining miss (``miss``). Leaves the arm at the solution."""
        started = time.perf_counter()
        axis = np.asarray(pb.getMatrixFromQuaternion(orientation)).reshape(3, 3)[:, 2]
        flange = (np.asarray(tip) - axis * self.length).tolist()
        best, best_error = self.joints, math.inf
        for seed in (self.joints, self.rest):
            self.set_joints(seed)
            q, error = self._refine(flange, orientation)
            if error < best_error:
                best, best_error = q, error
            if error < IK_TOLERANCE:
                break
        self.set_joints(best)
        self.timers.ik += time.perf_counter() - started
        return best, best_error

    def _refine(self, flange: list[float], orientation: tuple[float, float, float, float]) -> tuple[np.ndarray, float]:
        error, q = math.inf, self.joints
        for _ in range(IK_ROUNDS):
            q = np.asarray(pb.calculateInverseKinematics(
                self.body, self.flange_link, flange, orientation, maxNumIterations=60, residualThreshold=1e-6,
                physicsClientId=self.client))[:len(self.joint_ids)]
            q = np.clip(q, self.lower, self.upper)
            self.set_joints(q)
            error = self.miss(flange, orientation)
            self.timers.ik_calls += 1
            if error < IK_TOLERANCE:
                break
        return q, error

    def miss(self, flange: list[float], orientation: tuple[float, float, float, float]) -> float:
        """How far the flange is now from ``flange`` (m), plus its turn short of ``orientation`` as
        the miss of a point TURN_LEVER off the flange: a 5-DoF arm asked for a tool orientation
        its wrist cannot take misses by the turn even where its flange point is right."""
        here, turned = self.flange()
        return float(np.linalg.norm(np.asarray(here) - flange)) + TURN_LEVER * angle_between(turned, orientation)

    def plan(self, tip: np.ndarray, orientation: tuple[float, float, float, float],
             spacing: float = WAYPOINT_SPACING) -> tuple[JointPath, float, float]:
        """A joint path along the straight tool-tip line from here to ``tip`` (orientation slerped),
        an IK waypoint every ``spacing``; returns it with the line's length and the IK error at the
        end (waypoints on the way may stray by up to WAYPOINT_SLACK, near wrist singularities). The
        arm is left where it was."""
        start_q = self.joints.copy()
        here, start_orientation = self.tip()
        distance = float(np.linalg.norm(np.asarray(tip) - here))
        turn = angle_between(start_orientation, orientation)
        n = max(1, math.ceil(distance / spacing), math.ceil(turn / WAYPOINT_TURN * WAYPOINT_SPACING / spacing))
        fractions, joints, worst = [0.0], [start_q], 0.0
        for i in range(1, n + 1):
            s = i / n
            q, error = self.solve(here + s * (np.asarray(tip) - here), slerp(start_orientation, orientation, s))
            fractions.append(s)
            joints.append(q)
            worst = max(worst, error if i == n else max(0.0, error - WAYPOINT_SLACK))
        self.set_joints(start_q)
        return JointPath(np.asarray(fractions), np.asarray(joints)), distance, worst


def _load_urdf(client: int, urdf: str, base: Pose) -> int:
    """The arm of ``urdf`` loaded into ``client`` at ``base``, fixed there (pybullet reads URDF from a
    file only: one written for the load and removed after)."""
    handle, path = tempfile.mkstemp(prefix="egrap-arm-", suffix=".urdf")
    try:
        with os.fdopen(handle, "w") as out:
            out.write(urdf)
        return int(pb.loadURDF(path, base[0], base[1], useFixedBase=True, physicsClientId=client))
    finally:
        os.unlink(path)
