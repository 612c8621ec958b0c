"""An Intel RealSense (D400) on an arm's flange behind the camera protocol, through ``pyrealsense2``.

``pyrealsense2`` is an optional extra (``pip install egrap[realsense]``) imported here only, on the
first capture, so nothing else of eGRAP needs it. The stream is colour (RGB8) and depth (Z16)
aligned to the colour image; each frame goes through ``sensor_frames.frame_from_sensor``, the
conversion a recorded session's replay uses (which is how this path is tested without a camera),
stamped with the flange pose read when it is taken times the hand-eye transform. Not yet run on
hardware (docs/real-cell.md).
"""
from __future__ import annotations

import functools
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from egrap.perception.sensor_frames import SensorIntrinsics, frame_from_sensor
from engine.errors import EgrapError
from engine.protocols.camera import Camera, RgbdFrame, eye_in_hand_pose

WAIT_MS = 2000     # a frame's longest wait (ms): a stream that sends none is an error, not a hang
SETTLE_FRAMES = 30  # dropped after the stream starts, while the auto-exposure settles (1 s at 30 fps)


@functools.cache
def _rs() -> Any:
    """The pyrealsense2 module, imported on first use."""
    try:
        import pyrealsense2
    except ImportError as exc:
        raise EgrapError(f"the RealSense camera needs pyrealsense2 (pip install egrap[realsense]), "
                         f"which does not import: {exc}") from None
    return pyrealsense2


class RealSenseCamera(Camera):
    """Camera ``name`` on ``arm``: a RealSense (``serial``, else the only one plugged in) mounted at
    ``flange_from_camera`` (4×4, the hand-eye calibration), its pose taken from ``flange_pose``
    (the arm's flange in the world frame, read back from the controller) and its time from ``clock``."""

    def __init__(self, name: str, arm: str, flange_pose: Callable[[], np.ndarray], flange_from_camera: np.ndarray,
                 *, serial: str | None = None, size: tuple[int, int] = (640, 480), fps: int = 30,
                 clock: Callable[[], float] = time.monotonic):
        if np.shape(flange_from_camera) != (4, 4):
            raise EgrapError(f"camera '{name}': the hand-eye transform must be a 4x4 pose, "
                             f"not of shape {np.shape(flange_from_camera)}")
        self._name, self._arm = name, arm
        self.flange_pose, self.flange_from_camera = flange_pose, np.asarray(flange_from_camera, float)
        self.serial, self.size, self.fps, self.clock = serial, size, fps, clock
        self._stream: tuple[Any, Any, float, SensorIntrinsics] | None = None  # pipeline, align, scale, K

    @property
    def name(self) -> str:
        return self._name

    @property
    def arm(self) -> str:
        return self._arm

    def capture(self) -> RgbdFrame:
        """The next aligned colour and depth frames, with the flange pose read now."""
        pipeline, align, scale, intrinsics = self._stream or self._start()
        try:
            frames = align.process(pipeline.wait_for_frames(WAIT_MS))
        except RuntimeError as exc:
            raise EgrapError(f"camera '{self._name}': no frame from the RealSense in {WAIT_MS} ms: {exc}") from None
        taken = self.clock()
        color, depth = frames.get_color_frame(), frames.get_depth_frame()
        if not color or not depth:
            raise EgrapError(f"camera '{self._name}': the RealSense sent a frame without colour or depth")
        pose = eye_in_hand_pose(self.flange_pose(), self.flange_from_camera)
        return frame_from_sensor(self._name, taken, np.asanyarray(color.get_data()),
                                 np.asanyarray(depth.get_data()), scale, intrinsics, pose)

    def describe(self) -> str:
        """The RealSense on its arm."""
        return f"the RealSense{' ' + self.serial if self.serial else ''} '{self._name}' on arm '{self._arm}'"

    def close(self) -> None:
        """Stop the stream (if it was started)."""
        if self._stream is not None:
            self._stream[0].stop()
            self._stream = None

    def _start(self) -> tuple[Any, Any, float, SensorIntrinsics]:
        rs = _rs()
        pipeline, config = rs.pipeline(), rs.config()
        if self.serial:
            config.enable_device(self.serial)
        width, height = self.size
        config.enable_stream(rs.stream.color, width, height, rs.format.rgb8, self.fps)
        config.enable_stream(rs.stream.depth, width, height, rs.format.z16, self.fps)
        try:
            profile = pipeline.start(config)
        except RuntimeError as exc:
            raise EgrapError(f"camera '{self._name}': the RealSense{' ' + self.serial if self.serial else ''} "
                             f"does not start at {width}x{height} {self.fps} fps: {exc}") from None
        scale = float(profile.get_device().first_depth_sensor().get_depth_scale())
        k = profile.get_stream(rs.stream.color).as_video_stream_profile().get_intrinsics()
        intrinsics = SensorIntrinsics(int(k.width), int(k.height), float(k.fx), float(k.fy), float(k.ppx), float(k.ppy))
        for _ in range(SETTLE_FRAMES):
            pipeline.wait_for_frames(WAIT_MS)
        self._stream = (pipeline, rs.align(rs.stream.color), scale, intrinsics)
        return self._stream
