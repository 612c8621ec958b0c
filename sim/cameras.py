"""The cell's cameras in the world: intrinsics, mounts on the tool, rendering with sensor effects.

Frames come from pybullet's CPU renderer (ER_TINY_RENDERER, no GPU). The RGB-D
camera gives metric z-depth with noise that grows with the square of the
distance (a stereo sensor's error) and drop-outs on shiny metal; the
micro-camera gives RGB only, blurred outside its focus range. Poses are given
in the OpenCV convention: camera x right, y down, z along the view.
"""
from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from engine.protocols.camera import RgbdFrame
from sim.bullet import pb
from sim.poses import frame_looking

DEPTH_NOISE_PER_M2 = 0.0042  # m of depth noise (1 sigma) per m² of distance: 0.08 px subpixel, 50 mm baseline
DEPTH_RANGE = (0.11, 3.0)     # m: no depth closer than min-Z or beyond the useful range
MAX_DEFOCUS_RADIUS = 12       # px: the widest box blur of the micro-camera out of focus


@dataclass(frozen=True, slots=True)
class CameraSpec:
    """One camera: image size, horizontal field of view, where it sits on its arm's tool."""

    name: str
    arm: str
    width: int
    height: int
    hfov_deg: float
    depth: bool
    offset: tuple[float, float, float]     # in the tool frame (z along the tool axis, towards the work)
    direction: tuple[float, float, float]  # view direction in the tool frame
    focus: tuple[float, float] | None = None  # sharp range, m
    near: float = 0.01
    far: float = 3.0

    @property
    def fx(self) -> float:
        return (self.width / 2) / math.tan(math.radians(self.hfov_deg) / 2)

    @property
    def intrinsics(self) -> np.ndarray:
        """K for pixel-index coordinates (pixel (0, 0) is the top-left pixel's centre)."""
        f = self.fx
        return np.array([[f, 0.0, (self.width - 1) / 2], [0.0, f, (self.height - 1) / 2], [0.0, 0.0, 1.0]])

    @property
    def vfov_deg(self) -> float:
        return math.degrees(2 * math.atan((self.height / 2) / self.fx))


@dataclass(frozen=True)
class Frame(RgbdFrame):
    """One rendered image with what perception needs to use it: the camera protocol's frame (its
    ``time`` on the sim clock) and the ground truth a real camera has not."""

    segmentation: np.ndarray       # (h, w) int32 body id per pixel (-1: background); ground truth


def camera_specs(cell_cameras: Mapping[str, Mapping[str, Any]], arm_of: Mapping[str, str],
                 tool_length_of: Mapping[str, float]) -> dict[str, CameraSpec]:
    """Specs for the cameras the cell's arms carry; the mount on the tool follows the camera's kind."""
    specs = {}
    for name, raw in cell_cameras.items():
        if name not in arm_of:
            continue  # a fixed camera: not simulated yet
        width, height = (int(v) for v in raw.get("resolution", (640, 480)))
        if raw["kind"] == "rgbd":
            # D435i colour-aligned depth: 69 deg horizontal; on the tool housing, looking 30 deg ahead
            tilt = math.radians(30)
            specs[name] = CameraSpec(name, arm_of[name], width, height, float(raw.get("fov_deg", 69.4)), True,
                                     (0.0, -0.045, 0.05), (0.0, -math.sin(tilt), math.cos(tilt)))
        else:
            # in the tool body, 8 mm off the driver axis, 40 mm behind the bit tip, aimed at the point on
            # the axis 20 mm past the tip (where the screw head is during fine alignment)
            offset = (0.008, 0.0, tool_length_of[arm_of[name]] - 0.04)
            look = (-offset[0], 0.0, 0.06)
            focus = raw.get("focus_range")
            specs[name] = CameraSpec(name, arm_of[name], width, height, float(raw.get("fov_deg", 67.0)), False,
                                     offset, look, tuple(focus) if focus else None, near=0.005)
    return specs


def camera_pose(spec: CameraSpec, tool_position: np.ndarray, tool_rotation: np.ndarray) -> np.ndarray:
    """4x4 camera-to-world (OpenCV axes) for a tool whose frame is at ``tool_position``/``tool_rotation``
    (the flange; the tool axis is its z)."""
    eye = tool_position + tool_rotation @ np.asarray(spec.offset)
    look = tool_rotation @ np.asarray(spec.direction)
    rotation = frame_looking(look, tool_rotation @ np.array([1.0, 0.0, 0.0]))
    out = np.eye(4)
    out[:3, :3], out[:3, 3] = rotation, eye
    return out


BENCH_RGB = np.array([140, 128, 108], dtype=np.float32)


@dataclass(frozen=True, slots=True)
class Window:
    """A rectangle of a camera's full frame, in pixels: columns ``left`` to ``left + width``, rows
    ``top`` to ``top + height``."""

    left: int
    top: int
    width: int
    height: int

    @classmethod
    def full(cls, spec: CameraSpec) -> Window:
        return cls(0, 0, spec.width, spec.height)

    @classmethod
    def centred(cls, spec: CameraSpec, side: int) -> Window:
        """The ``side`` × ``side`` square at the centre of the frame (all of it where it is smaller)."""
        width, height = min(side, spec.width), min(side, spec.height)
        return cls((spec.width - width) // 2, (spec.height - height) // 2, width, height)


def render(client: int, spec: CameraSpec, pose: np.ndarray, time: float, rng: np.random.Generator, *,
           dropout_of: Mapping[int, float], bench_z: float, light: float = 1.0, glare: bool = False,
           window: Window | None = None) -> Frame:
    """Render ``spec`` in pybullet ``client`` at ``pose`` (camera-to-world, 4×4), stamped with sim
    ``time``, its noise drawn from ``rng``; ``dropout_of`` maps body ids to depth drop-out probabilities,
    ``light`` scales the scene light (the micro-camera's ring light), ``glare`` adds a specular flare.
    ``window`` renders only that part of the frame (the pixels are those of the full frame, K is
    shifted to the window; the CPU renderer's cost falls with the pixels it fills).

    The bench (the plane z = ``bench_z``) is not a body: where no body is hit, the pixel shows the
    bench, coloured flat and with its depth from the plane (a full-frame body would cost the CPU
    renderer more than everything else in view)."""
    window = window or Window.full(spec)
    eye, rotation = pose[:3, 3], pose[:3, :3]
    target = eye + rotation[:, 2]
    up = -rotation[:, 1]
    view = pb.computeViewMatrix(eye.tolist(), target.tolist(), up.tolist(), physicsClientId=client)
    light_direction = (-rotation[:, 2] + np.array([0.2, 0.1, 0.6])).tolist()
    h, w = window.height, window.width
    _, _, rgba, buffer, seg = pb.getCameraImage(
        w, h, view, _projection(spec, window), renderer=pb.ER_TINY_RENDERER, shadow=0,
        lightDirection=light_direction, lightAmbientCoeff=0.4 * light, lightDiffuseCoeff=0.45 * light,
        lightSpecularCoeff=0.1 * light, physicsClientId=client)
    rgb = np.asarray(rgba, dtype=np.uint8).reshape(h, w, 4)[:, :, :3].copy()
    seg = np.asarray(seg, dtype=np.int32).reshape(h, w)
    body = np.where(seg >= 0, seg, -1)
    buffer = np.asarray(buffer, dtype=np.float32).reshape(h, w)
    z = metric_depth(spec, buffer)
    intrinsics = spec.intrinsics
    intrinsics[0, 2] -= window.left
    intrinsics[1, 2] -= window.top
    background = body < 0
    if background.any():
        _paint(rgb, background, np.clip(BENCH_RGB * min(1.0, 0.85 * light), 0, 255).astype(np.uint8))
        z[background] = _plane_depth(intrinsics, z.shape, pose, bench_z)[background]
    depth = None
    if spec.depth:
        depth = _sensor_depth(z, body, rng, dropout_of, glare)
    if glare:
        _flare(rgb, spec, window, rng, centred=not spec.depth)
    if spec.focus is not None:
        rgb = _defocus(rgb, spec.focus, z)
    return Frame(spec.name, time, rgb, depth, intrinsics, pose, body)


def _paint(rgb: np.ndarray, where: np.ndarray, colour: np.ndarray) -> None:
    """Set the pixels of ``rgb`` (h × w × 3, C-contiguous uint8) that ``where`` (h × w) marks to
    ``colour`` (3 uint8), in place: each pixel's three bytes as one item, so one masked store a pixel
    (``rgb[where] = colour`` stores a byte at a time, several times slower on a full frame)."""
    pixel = np.dtype((np.void, 3))
    rgb.view(pixel).reshape(where.shape)[where] = colour.view(pixel)[0]


def _projection(spec: CameraSpec, window: Window) -> list[float]:
    """The OpenGL projection (column-major) of the window's part of the camera's frustum: the full
    frame's symmetric frustum, cut to the window's columns and rows (row 0 at the top)."""
    near, far = spec.near, spec.far
    half_height = near * math.tan(math.radians(spec.vfov_deg) / 2)
    half_width = half_height * spec.width / spec.height
    left = half_width * (2 * window.left / spec.width - 1)
    right = half_width * (2 * (window.left + window.width) / spec.width - 1)
    top = half_height * (1 - 2 * window.top / spec.height)
    bottom = half_height * (1 - 2 * (window.top + window.height) / spec.height)
    matrix = np.zeros((4, 4))
    matrix[0, 0], matrix[0, 2] = 2 * near / (right - left), (right + left) / (right - left)
    matrix[1, 1], matrix[1, 2] = 2 * near / (top - bottom), (top + bottom) / (top - bottom)
    matrix[2, 2], matrix[2, 3] = -(far + near) / (far - near), -2 * far * near / (far - near)
    matrix[3, 2] = -1.0
    return matrix.T.reshape(-1).tolist()


def metric_depth(spec: CameraSpec, buffer: np.ndarray) -> np.ndarray:
    """The OpenGL depth buffer turned into z-depth in metres."""
    near, far = spec.near, spec.far
    return (far * near / (far - (far - near) * buffer)).astype(np.float32)


def _plane_depth(k: np.ndarray, shape: tuple[int, ...], pose: np.ndarray, plane_z: float) -> np.ndarray:
    """z-depth of the horizontal plane z = ``plane_z`` for every pixel of an image of ``shape`` seen
    through ``k`` (inf where it is not ahead)."""
    rays = _rays(float(k[0, 0]), float(k[1, 1]), float(k[0, 2]), float(k[1, 2]), shape[0], shape[1])
    down = rays @ pose[:3, :3].T[:, 2]  # world z of each ray (camera z = 1)
    with np.errstate(divide="ignore", invalid="ignore"):
        depth = (plane_z - pose[2, 3]) / down
    return np.where(depth > 0, depth, np.inf).astype(np.float32)


@functools.lru_cache(maxsize=8)
def _rays(fx: float, fy: float, cx: float, cy: float, height: int, width: int) -> np.ndarray:
    """Each pixel's ray (camera z = 1) through the intrinsics ``fx``, ``fy``, ``cx``, ``cy``: the
    same for every frame of a camera and window, so made once (read-only: it is shared)."""
    v, u = np.mgrid[0:height, 0:width]
    rays = np.stack([(u - cx) / fx, (v - cy) / fy, np.ones(u.shape)], axis=-1)
    rays.setflags(write=False)
    return rays


def _sensor_depth(z: np.ndarray, body: np.ndarray, rng: np.random.Generator,
                  dropout_of: Mapping[int, float], glare: bool) -> np.ndarray:
    z = z + rng.standard_normal(z.shape).astype(np.float32) * DEPTH_NOISE_PER_M2 * z * z
    table = _dropout_table(dropout_of, glare)
    chance = table[np.minimum(body, len(table) - 2) + 1]  # an id past the table's last: its 0
    lost = rng.random(z.shape) < chance
    lost |= (z < DEPTH_RANGE[0]) | (z > DEPTH_RANGE[1]) | ~np.isfinite(z)
    z[lost] = 0.0
    return z


def _dropout_table(dropout_of: Mapping[int, float], glare: bool) -> np.ndarray:
    """Each pixel's depth drop-out chance looked up by its body id + 1 (index 0: the background, -1):
    ``dropout_of``'s chance (three times it in ``glare``, at most 1), 0 for a body it does not list.
    Its size follows ``dropout_of``'s ids, not the frame's: its last entry, one past the highest id
    listed, is a 0 for every id above (the caller clips to it), so an id of any size (one with a link
    index in its high bits too) costs nothing and finds 0."""
    table = np.zeros(max((i for i in dropout_of if i >= -1), default=-1) + 3, dtype=np.float32)
    for body_id, p in dropout_of.items():
        if p > 0 and body_id >= -1:  # an id below -1 is on no pixel (render() makes every negative -1)
            table[body_id + 1] = min(1.0, p * (3.0 if glare else 1.0))
    return table


def _flare(rgb: np.ndarray, spec: CameraSpec, window: Window, rng: np.random.Generator, centred: bool) -> None:
    """A saturated specular highlight, placed on the full frame (of which ``rgb`` is the window): at
    the centre for the on-axis ring light, anywhere else."""
    h, w = spec.height, spec.width
    if centred:
        cy, cx = h / 2 + rng.normal(0, h * 0.03), w / 2 + rng.normal(0, w * 0.03)
    else:
        cy, cx = rng.uniform(0.2, 0.8) * h, rng.uniform(0.2, 0.8) * w
    radius = 0.12 * min(h, w)
    yy, xx = np.ogrid[window.top:window.top + window.height, window.left:window.left + window.width]
    rgb[(yy - cy) ** 2 + (xx - cx) ** 2 <= radius * radius] = 255


def _defocus(rgb: np.ndarray, focus: tuple[float, float], z: np.ndarray) -> np.ndarray:
    """Box blur growing with how far the centre of view lies outside the focus range (near, far); the
    centre is the rendered image's (a window's own: the windows the world renders are centred)."""
    near, far = focus
    h, w = z.shape
    centre = float(np.median(z[h // 2 - 8:h // 2 + 8, w // 2 - 8:w // 2 + 8]))
    miss = max(near - centre, centre - far, 0.0)
    radius = int(min(MAX_DEFOCUS_RADIUS, round(miss / 0.01 * 3)))
    if radius <= 0:
        return rgb
    return _box_blur(rgb, radius)


def _box_blur(image: np.ndarray, radius: int) -> np.ndarray:
    out = image.astype(np.float32)
    for axis in (0, 1):
        padded = np.concatenate([np.repeat(out.take([0], axis=axis), radius + 1, axis=axis), out,
                                 np.repeat(out.take([-1], axis=axis), radius, axis=axis)], axis=axis)
        summed = np.cumsum(padded, axis=axis)
        n = out.shape[axis]
        upper = summed.take(range(2 * radius + 1, 2 * radius + 1 + n), axis=axis)
        lower = summed.take(range(n), axis=axis)
        out = (upper - lower) / (2 * radius + 1)
    return np.clip(out, 0, 255).astype(np.uint8)
