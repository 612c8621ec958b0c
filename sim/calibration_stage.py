"""The world set up for calibration: a marker board on the bench, a marker plate on an arm's tool.

It moves arms to tool poses, renders what a camera sees and reads an arm's flange pose in its own
base frame, as the arm's controller reports it (forward kinematics). What a calibration must find
(where the bases are, where a camera sits on its tool) is available separately as the sim's truth,
to score a calibration, never to make one.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from sim.build import BENCH_DROP
from sim.bullet import pb
from sim.cameras import Frame, camera_pose, render
from sim.markers import SHEET_THICKNESS, Sheet, on_tool, place_sheet
from sim.poses import Pose, compose, frame_looking, invert, matrix, quaternion, vec3
from sim.world import SimError, World


@dataclass(frozen=True)
class Plate:
    """A marker sheet fixed to ``arm``'s tool at ``mount`` (in the tool's flange frame)."""

    arm: str
    sheet: Sheet
    mount: Pose


class CalibrationStage:
    """Markers placed in a set-up ``world``; the board lies flat on the bench, ``board_at`` (x, y, yaw
    in radians) giving where its sheet frame is in the world."""

    def __init__(self, world: World, board: Sheet, board_at: tuple[float, float, float],
                 plate: Plate | None = None, supersample: int = 2):
        """``board`` is the sheet laid on the bench at ``board_at``, ``plate`` the sheet on a tool (None:
        no plate), ``supersample`` how many times the resolution ``render`` renders at."""
        if world.client is None:
            raise SimError("set the world up before placing markers in it")
        self.world, self.plate, self.client, self.supersample = world, plate, world.client, supersample
        client = world.client
        x, y, yaw = board_at
        z = world.cell.holder[2] - BENCH_DROP + SHEET_THICKNESS
        self.board_pose: Pose = ((x, y, z), (0.0, 0.0, float(np.sin(yaw / 2)), float(np.cos(yaw / 2))))
        place_sheet(client, board, self.board_pose)
        self._plate_body = None if plate is None else place_sheet(client, plate.sheet, self.board_pose)
        if plate is not None:
            self._follow()

    def move(self, arm: str, tip: np.ndarray, rotation: np.ndarray) -> bool:
        """Put ``arm``'s tool tip at ``tip`` with the tool frame turned to ``rotation`` (3x3, world);
        False when the pose is out of its reach (the arm is then left at its nearest try)."""
        try:
            self.world.move_tool(arm, tip, quaternion(rotation))
        except SimError:
            return False
        finally:
            self._follow()
        return True

    def carry_plate(self, arm: str) -> None:
        """Move the plate to ``arm``'s tool, at the same mount."""
        if self.plate is None:
            raise SimError("no marker plate was placed in the world")
        self.plate = replace(self.plate, arm=arm)
        self._follow()

    def _follow(self) -> None:
        if self.plate is not None and self._plate_body is not None:
            on_tool(self.client, self._plate_body, self.world.rigs[self.plate.arm].tool,
                    self.plate.mount)

    def render(self, camera: str) -> Frame:
        """The camera's frame now, supersampled: rendered at ``supersample`` times the resolution and
        averaged down, as a sensor integrates light over each pixel (the CPU renderer point-samples, which
        leaves marker edges aliased)."""
        world = self.world
        spec = world.cameras[camera]
        fine = replace(spec, width=spec.width * self.supersample, height=spec.height * self.supersample, depth=False)
        position, orientation = pb.getBasePositionAndOrientation(world.rigs[spec.arm].tool,
                                                                 physicsClientId=self.client)
        pose = camera_pose(spec, np.asarray(position), matrix(orientation))
        frame = render(self.client, fine, pose, world.time, world.rng, dropout_of=world.dropout,
                       bench_z=world.cell.holder[2] - BENCH_DROP)
        n = self.supersample
        summed = frame.rgb.reshape(spec.height, n, spec.width, n, 3).astype(np.uint32).sum(axis=(1, 3))
        rgb = ((summed + n * n // 2) // (n * n)).astype(np.uint8)
        return Frame(camera, frame.time, rgb, None, spec.intrinsics, pose, frame.segmentation[::n, ::n])

    def flange_in_base(self, arm: str) -> Pose:
        """The flange pose in the arm's base frame: what the arm's controller reports."""
        rig = self.world.rigs[arm]
        return compose(invert(rig.base), rig.flange())

    # --- the sim's truth, for scoring -------------------------------------------------------------
    def true_base(self, arm: str) -> Pose:
        """Where the arm's base frame is in the world."""
        return self.world.rigs[arm].base

    def true_hand_eye(self, camera: str) -> Pose:
        """Where the camera (OpenCV axes) sits in its arm's flange frame."""
        spec = self.world.cameras[camera]
        return (vec3(spec.offset), quaternion(frame_looking(spec.direction, (1.0, 0.0, 0.0))))

    def true_plate_mount(self) -> Pose:
        if self.plate is None:
            raise SimError("no marker plate is mounted on a tool")
        return self.plate.mount
