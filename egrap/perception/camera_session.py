"""A recorded camera session: a folder of frames, written as a scan takes them, read back frame by frame.

The folder holds, per frame ``n`` (from 1), ``n-rgb.png`` (8-bit RGB), ``n-depth.png`` (16-bit, depth
in millimetres, 0 where there is no return; none for an RGB camera) and a line of ``index.jsonl``:

    {"camera": "rgbd_camera", "arm": "tooling", "time": 12.5, "rgb": "000001-rgb.png",
     "depth": "000001-depth.png", "depth_scale": 0.001,
     "intrinsics": {"width": 640, "height": 480, "fx": 457.0, "fy": 457.0, "ppx": 319.5, "ppy": 239.5},
     "camera_to_world": [[...], [...], [...], [0, 0, 0, 1]]}

``time`` is the clock of the run that took it (s), ``camera_to_world`` the camera's pose then (OpenCV
axes, the world/cell frame). A line is appended as each frame is written, so a session cut short is
read up to its last whole frame. Replayed frames go through the same conversion a RealSense's do
(``sensor_frames.frame_from_sensor``).
"""
from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from egrap.perception.sensor_frames import MILLIMETRE, SensorIntrinsics, depth_to_raw, frame_from_sensor
from engine.errors import EgrapError, InvalidInputError, Problem
from engine.protocols.camera import RgbdFrame

INDEX = "index.jsonl"
INTRINSICS = ("width", "height", "fx", "fy", "ppx", "ppy")


@dataclass(frozen=True, slots=True)
class SessionEntry:
    """One frame of a session as its index line gives it."""

    camera: str
    arm: str
    time: float
    rgb: str
    depth: str | None
    depth_scale: float
    intrinsics: SensorIntrinsics
    camera_to_world: np.ndarray


class SessionWriter:
    """Writes frames into a new session folder (refused if the folder holds anything already), or
    (``resumed``) adds them to the session already in it."""

    def __init__(self, folder: Path, *, resumed: bool = False):
        self.folder, self.frames = folder, 0
        if resumed and (folder / INDEX).is_file():
            self.frames = len(read_session(folder))
        elif folder.exists() and (not folder.is_dir() or any(folder.iterdir())):
            raise EgrapError(f"camera session {folder}: not an empty folder; a session is recorded into a new "
                             f"one (give a path that does not exist yet)")
        folder.mkdir(parents=True, exist_ok=True)

    def write(self, frame: RgbdFrame, arm: str) -> None:
        """Add ``frame`` (taken by a camera on ``arm``): its images, then its index line."""
        self.frames += 1
        stem = f"{self.frames:06d}"
        height, width = frame.rgb.shape[:2]
        intrinsics = SensorIntrinsics.of_matrix(frame.intrinsics, width, height)
        entry: dict[str, Any] = {
            "camera": frame.camera, "arm": arm, "time": frame.time, "rgb": f"{stem}-rgb.png",
            "depth": None if frame.depth is None else f"{stem}-depth.png", "depth_scale": MILLIMETRE,
            "intrinsics": {key: getattr(intrinsics, key) for key in INTRINSICS},
            "camera_to_world": np.asarray(frame.camera_to_world, float).tolist()}
        _write_png(self.folder / entry["rgb"], cv2.cvtColor(frame.rgb, cv2.COLOR_RGB2BGR))
        if frame.depth is not None:
            _write_png(self.folder / entry["depth"], depth_to_raw(frame.depth, MILLIMETRE))
        with (self.folder / INDEX).open("a", encoding="utf-8") as index:
            index.write(json.dumps(entry) + "\n")


def read_session(folder: Path) -> list[SessionEntry]:
    """The frames ``folder``'s index lists, in order; every bad line reported, located."""
    path = folder / INDEX
    if not path.is_file():
        raise EgrapError(f"camera session {folder}: no {INDEX} (is it a folder `--record` wrote?)")
    entries, problems = [], []
    for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), start=1):
        if not line.strip():
            continue
        try:
            entries.append(_entry(json.loads(line)))
        except (json.JSONDecodeError, _Bad) as exc:
            where, message = (exc.colno, f"not JSON: {exc.msg}") if isinstance(exc, json.JSONDecodeError) \
                else (1, str(exc))
            problems.append(Problem(str(path), number, where, f"$[{number - 1}]", message))
    if problems:
        raise InvalidInputError(problems)
    if not entries:
        raise EgrapError(f"camera session {folder}: {INDEX} lists no frames")
    return entries


def load_frame(folder: Path, entry: SessionEntry) -> RgbdFrame:
    """The frame ``entry`` names, read from ``folder``'s images."""
    bgr = _read_png(folder / entry.rgb, cv2.IMREAD_COLOR)
    depth = None if entry.depth is None else _read_png(folder / entry.depth, cv2.IMREAD_UNCHANGED)
    return frame_from_sensor(entry.camera, entry.time, cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB), depth,
                             entry.depth_scale, entry.intrinsics, entry.camera_to_world)


class _Bad(ValueError):
    """An index line that is JSON but not a frame's entry."""


def _entry(raw: Any) -> SessionEntry:
    if not isinstance(raw, Mapping):
        raise _Bad("a frame's entry must be a JSON object")
    missing = [k for k in ("camera", "arm", "time", "rgb", "depth", "depth_scale", "intrinsics", "camera_to_world")
               if k not in raw]
    if missing:
        raise _Bad(f"missing {', '.join(missing)}")
    for key in ("camera", "arm", "rgb"):
        if not isinstance(raw[key], str) or not raw[key]:
            raise _Bad(f"{key} must be a non-empty string, not {raw[key]!r}")
    if raw["depth"] is not None and not isinstance(raw["depth"], str):
        raise _Bad(f"depth must be a file name or null, not {raw['depth']!r}")
    time, scale = _number(raw, "time"), _number(raw, "depth_scale")
    if scale <= 0:
        raise _Bad(f"depth_scale must be a positive number of metres, not {scale}")
    intrinsics = raw["intrinsics"]
    if not isinstance(intrinsics, Mapping) or set(intrinsics) != set(INTRINSICS):
        raise _Bad(f"intrinsics must be an object of exactly {', '.join(INTRINSICS)}")
    values = [_number(intrinsics, k) for k in INTRINSICS]
    if values[0] != int(values[0]) or values[1] != int(values[1]) or min(values[:4]) <= 0:
        raise _Bad("intrinsics: width and height must be positive whole pixels, fx and fy positive")
    pose = np.asarray(raw["camera_to_world"], dtype=object)
    if pose.shape != (4, 4) or not all(isinstance(v, int | float) and math.isfinite(v) for v in pose.flat):
        raise _Bad("camera_to_world must be a 4x4 matrix of numbers (rows of four)")
    return SessionEntry(raw["camera"], raw["arm"], time, raw["rgb"], raw["depth"], scale,
                        SensorIntrinsics(int(values[0]), int(values[1]), *values[2:]), pose.astype(float))


def _number(raw: Mapping[str, Any], key: str) -> float:
    value = raw[key]
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise _Bad(f"{key} must be a number, not {value!r}")
    return float(value)


def _write_png(path: Path, image: np.ndarray) -> None:
    if not cv2.imwrite(str(path), image):
        raise EgrapError(f"camera session: could not write {path}")


def _read_png(path: Path, flags: int) -> np.ndarray:
    image = cv2.imread(str(path), flags)
    if image is None:
        raise EgrapError(f"camera session: {path} is missing or not an image")
    return np.asarray(image)
