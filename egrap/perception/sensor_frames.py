"""A depth camera's raw streams turned into the camera protocol's frame: one conversion for a
RealSense's live frames and a recorded session's replayed ones.

A depth sensor gives its depth as 16-bit integers in units of ``depth_scale`` metres (a RealSense
D400: 0.001 m, one millimetre; 0 is no return) aligned to the colour image, and its intrinsics as
fx, fy, ppx, ppy in pixels of that image (librealsense's convention: pixel (0, 0) is the top-left
pixel's centre, as K here is).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from engine.errors import EgrapError
from engine.protocols.camera import RgbdFrame

MILLIMETRE = 0.001  # m: a recorded session's depth unit (a D400's default depth scale)
MAX_RAW = np.iinfo(np.uint16).max


@dataclass(frozen=True, slots=True)
class SensorIntrinsics:
    """A pinhole camera's intrinsics as a depth SDK gives them (pixels; no distortion: the colour
    stream of a D400 is rectified)."""

    width: int
    height: int
    fx: float
    fy: float
    ppx: float
    ppy: float

    @classmethod
    def of_matrix(cls, k: np.ndarray, width: int, height: int) -> SensorIntrinsics:
        """The intrinsics in K (3×3) of an image ``width`` × ``height``."""
        return cls(width, height, float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2]))

    @property
    def matrix(self) -> np.ndarray:
        """K for pixel-index coordinates."""
        return np.array([[self.fx, 0.0, self.ppx], [0.0, self.fy, self.ppy], [0.0, 0.0, 1.0]])


def frame_from_sensor(camera: str, time: float, color: np.ndarray, depth_raw: np.ndarray | None, depth_scale: float,
                      intrinsics: SensorIntrinsics, camera_to_world: np.ndarray) -> RgbdFrame:
    """The frame of ``color`` (h×w×3 uint8 RGB) and ``depth_raw`` (h×w uint16 in ``depth_scale`` m,
    aligned to the colour image; None for an RGB camera) taken at ``time`` by a camera at
    ``camera_to_world``; refused, naming what is wrong, where the streams do not fit together."""
    size = (intrinsics.height, intrinsics.width)
    if color.dtype != np.uint8 or color.shape != (*size, 3):
        raise EgrapError(f"camera '{camera}': the colour image must be {size[1]}x{size[0]} RGB of uint8 (as its "
                         f"intrinsics say), not of shape {color.shape} and type {color.dtype}")
    depth = None
    if depth_raw is not None:
        if depth_raw.dtype != np.uint16 or depth_raw.shape != size:
            raise EgrapError(f"camera '{camera}': the depth image must be {size[1]}x{size[0]} of uint16, aligned to "
                             f"the colour image, not of shape {depth_raw.shape} and type {depth_raw.dtype}")
        if not depth_scale > 0:
            raise EgrapError(f"camera '{camera}': the depth scale must be a positive number of metres, "
                             f"not {depth_scale}")
        depth = depth_raw.astype(np.float32) * np.float32(depth_scale)
    if np.shape(camera_to_world) != (4, 4):
        raise EgrapError(f"camera '{camera}': its pose must be a 4x4 camera-to-world matrix, "
                         f"not of shape {np.shape(camera_to_world)}")
    return RgbdFrame(camera, float(time), color, depth, intrinsics.matrix, np.asarray(camera_to_world, float))


def depth_to_raw(depth: np.ndarray, depth_scale: float = MILLIMETRE) -> np.ndarray:
    """Metric depth as a sensor's 16-bit integers in ``depth_scale`` m: rounded, 0 where there is no
    return (0, not finite, or beyond what 16 bits hold)."""
    steps = np.where(np.isfinite(depth), np.rint(np.nan_to_num(depth, posinf=0.0) / depth_scale), 0.0)
    return np.where((steps > 0) & (steps <= MAX_RAW), steps, 0).astype(np.uint16)
