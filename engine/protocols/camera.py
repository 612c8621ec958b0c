"""What a camera gives the scanner: the Camera protocol and its RGB-D frames.

A camera is eye-in-hand: the arm moves, then ``capture`` takes a frame, stamped with the camera's
pose in the world (cell) frame at that moment, the arm's flange pose times the hand-eye transform
(:func:`eye_in_hand_pose`). Poses use the OpenCV camera axes (x right, y down, z along the view);
K is for pixel-index coordinates (pixel (0, 0) is the top-left pixel's centre). Types only, and
``TappedCamera``, the base of a camera that hands another's frames on (kept, recorded): the
back-ends (the sim's renderer, a recorded session folder, an Intel RealSense) live in
``executors/sim`` and ``egrap/perception``.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RgbdFrame:
    """One frame: RGB, metric depth, the intrinsics and where the camera was when it was taken."""

    camera: str
    time: float                    # s, on the clock of whatever took it (the sim's, the cell's)
    rgb: np.ndarray                # (h, w, 3) uint8
    depth: np.ndarray | None       # (h, w) float32 metres along the optical axis; 0 = no return
    intrinsics: np.ndarray         # 3x3 K
    camera_to_world: np.ndarray    # 4x4, OpenCV camera axes


class Camera(ABC):
    """A camera on an arm: a frame taken now, where the arm has put it."""

    @property
    @abstractmethod
    def name(self) -> str:
        """The cell's name for it (``cameras:`` in the cell file)."""

    @property
    @abstractmethod
    def arm(self) -> str:
        """The arm that carries it."""

    @abstractmethod
    def capture(self) -> RgbdFrame:
        """A frame taken now, stamped with the camera's pose now (the arm must be still)."""

    @abstractmethod
    def describe(self) -> str:
        """Where its frames come from, for the scanner's ``source`` (a simulated one says so)."""


class TappedCamera(Camera):
    """``camera`` with each frame it takes handed to ``tap`` (a subclass's: kept, recorded) before
    it is handed on, untouched; its name, arm and description are the wrapped camera's."""

    def __init__(self, camera: Camera):
        self.camera = camera

    @property
    def name(self) -> str:
        return self.camera.name

    @property
    def arm(self) -> str:
        return self.camera.arm

    def capture(self) -> RgbdFrame:
        """The wrapped camera's frame, tapped."""
        frame = self.camera.capture()
        self.tap(frame)
        return frame

    def describe(self) -> str:
        return self.camera.describe()

    @abstractmethod
    def tap(self, frame: RgbdFrame) -> None:
        """What is done with each frame taken."""


def eye_in_hand_pose(flange_to_world: np.ndarray, flange_from_camera: np.ndarray) -> np.ndarray:
    """The camera-to-world pose (4×4) of a camera on a flange at ``flange_to_world``, mounted at
    ``flange_from_camera`` (the hand-eye calibration: the camera's pose in the flange frame)."""
    for name, pose in (("flange_to_world", flange_to_world), ("flange_from_camera", flange_from_camera)):
        if np.shape(pose) != (4, 4):
            raise ValueError(f"{name} must be a 4x4 pose, not of shape {np.shape(pose)}")
    return np.asarray(flange_to_world, float) @ np.asarray(flange_from_camera, float)
