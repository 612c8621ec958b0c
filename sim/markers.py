"""Printed marker sheets in the world: a calibration board on the bench, a marker plate on a tool.

A sheet is a thin body whose top face carries an image (pybullet's texture API). The image comes
from the caller as pixels (the ArUco patterns are drawn outside ``sim/``, which does not use
OpenCV). Sheet frame: origin at the image centre, x along the image's columns, y up its rows
(towards row 0), z out of the printed face; each pixel is ``pixel`` metres square.
"""
from __future__ import annotations

import struct
import tempfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from sim.bullet import pb
from sim.poses import Pose, compose, quat, vec3

SHEET_THICKNESS = 0.0005  # m: paper on a backing card


@dataclass(frozen=True)
class Sheet:
    """An image printed at ``pixel`` metres per pixel (rows top to bottom, uint8 grey)."""

    image: np.ndarray
    pixel: float

    @property
    def size(self) -> tuple[float, float]:
        """Width and height in metres."""
        return self.image.shape[1] * self.pixel, self.image.shape[0] * self.pixel


def png_bytes(grey: np.ndarray) -> bytes:
    """A greyscale PNG of ``grey`` (uint8, rows top to bottom), from the standard library alone."""
    if grey.dtype != np.uint8 or grey.ndim != 2:
        raise ValueError(f"expected a 2-D uint8 image, got {grey.dtype} with shape {grey.shape}")
    height, width = grey.shape
    rows = b"".join(b"\x00" + grey[r].tobytes() for r in range(height))

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    header = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header) + chunk(b"IDAT", zlib.compress(rows, 6)) + chunk(b"IEND", b"")


def _quad(width: float, height: float) -> dict[str, list]:
    """A flat rectangle on z = 0 facing +z, its texture upright (row 0 at +y)."""
    w, h = width / 2, height / 2
    return {"vertices": [[-w, -h, 0.0], [w, -h, 0.0], [w, h, 0.0], [-w, h, 0.0]],
            "indices": [0, 1, 2, 0, 2, 3],
            "uvs": [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]],
            "normals": [[0.0, 0.0, 1.0]] * 4}


def place_sheet(client: int, sheet: Sheet, pose: Pose) -> int:
    """A body showing ``sheet`` with its sheet frame at ``pose`` (world); visual only, no collision."""
    width, height = sheet.size
    visual = pb.createVisualShape(pb.GEOM_MESH, meshScale=[1, 1, 1], rgbaColor=[1, 1, 1, 1],
                                  physicsClientId=client, **_quad(width, height))
    body = pb.createMultiBody(0, -1, visual, pose[0], pose[1], physicsClientId=client)
    with tempfile.TemporaryDirectory(prefix="egrap-sheet-") as folder:
        file = Path(folder) / "sheet.png"
        file.write_bytes(png_bytes(sheet.image))
        texture = pb.loadTexture(str(file), physicsClientId=client)
    if texture < 0:
        raise RuntimeError("pybullet could not load the sheet's texture")
    pb.changeVisualShape(body, -1, textureUniqueId=texture, rgbaColor=[1, 1, 1, 1], physicsClientId=client)
    return body


def move_sheet(client: int, body: int, pose: Pose) -> None:
    pb.resetBasePositionAndOrientation(body, pose[0], pose[1], physicsClientId=client)


def on_tool(client: int, body: int, tool_body: int, mount: Pose) -> None:
    """Put the sheet ``body`` at ``mount`` in the frame of ``tool_body`` (a plate fixed to the tool),
    in pybullet ``client``."""
    position, orientation = pb.getBasePositionAndOrientation(tool_body, physicsClientId=client)
    move_sheet(client, body, compose((vec3(position), quat(orientation)), mount))
