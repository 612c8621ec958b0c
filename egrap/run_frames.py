"""The camera frames a teardown saw, kept in its run folder for ``egrap view``: ``FrameKeeper``.

Each frame a scan takes (through ``KeepingCamera``, around the scanner's camera) is kept as a JPEG
of its RGB and one of its depth coloured for viewing (near warm, far cool, no return black); each
frame fine alignment reads on the micro-camera (through ``KeepingLocator``, around the sim's recess
locator) as a JPEG of what it read. Every image is scaled down to at most ``MAX_SIDE`` px a side
and written whole (``engine.atomic_file``) under ``RUN/frames/`` by the run's one writer, as
``scan-0003-view-1-rgb.jpg``, ``scan-0003-view-1-depth.jpg`` and ``align-0012-view-2-micro.jpg``.
The folder holds at most ``MAX_BYTES``: a frame past it is not written, and counted.

The journal names them: after each scan (its number, counted over every session, so a resumed run
goes on numbering) and after each action whose fine alignment kept frames, one ``frames`` record
(``Journal.frames``) lists the files. An oracle scanner takes no frames: nothing is written.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from engine.actions.factory import Action
from engine.atomic_file import write_bytes_atomic
from engine.errors import EgrapError
from engine.loop.journal import Journal, JournalState
from engine.protocols.camera import Camera, RgbdFrame, TappedCamera
from engine.protocols.scanner import RunListener
from engine.records import Outcome

if TYPE_CHECKING:
    from sim.cameras import Frame
    from sim.world import RecessLocator

FRAMES_FOLDER = "frames"
MAX_SIDE = 320                  # px: the longer side of a kept image at most
MAX_BYTES = 64 * 1024 * 1024    # what the frames folder holds at most
JPEG_QUALITY = 80
ALIGN_PRIMITIVE = "align"       # the step whose micro-camera frames fine alignment reads
RGB, DEPTH, MICRO = "rgb", "depth", "micro"


@dataclass(frozen=True)
class KeptFile:
    """One image kept: its name under ``frames/``, what it shows (rgb, depth, micro) and its view."""

    file: str
    kind: str
    view: int


class FrameKeeper(RunListener):
    """Keeps the frames of a run in ``folder``/frames and tells ``journal`` (set once it is open)
    what each scan and each fine alignment kept; ``simulated``: the frames are rendered; ``state``:
    the journal of a run resumed (its scans and alignments are counted on from, its kept bytes
    count against the bound); ``limit``: the bytes the folder holds at most."""

    def __init__(self, folder: Path, simulated: bool, state: JournalState | None = None, limit: int = MAX_BYTES):
        self.folder, self.simulated, self.limit = folder / FRAMES_FOLDER, simulated, limit
        self.journal: Journal | None = None
        self.scan = len(state.scans) if state else 0
        self.alignments = sum(1 for f in state.frames if f.get("action")) if state else 0
        self.used = sum(p.stat().st_size for p in self.folder.iterdir() if p.is_file()) \
            if self.folder.is_dir() else 0
        self.scan_files: list[KeptFile] = []
        self.micro_files: list[KeptFile] = []
        self.skipped = 0
        self.micro_skipped = 0

    # -- what the cameras hand on ----------------------------------------------------------------
    def scan_frame(self, frame: RgbdFrame) -> None:
        """Keep one view of the scan under way: its RGB, and its depth where it has one."""
        view = len({f.view for f in self.scan_files}) + 1
        images = [(RGB, frame.rgb)]
        if frame.depth is not None:
            images.append((DEPTH, coloured_depth(shrunk(frame.depth))))
        for kind, image in images:
            kept = self._keep(f"scan-{self.scan + 1:04d}-view-{view}-{kind}.jpg", image)
            if kept:
                self.scan_files.append(KeptFile(kept, kind, view))
            else:
                self.skipped += 1

    def micro_frame(self, rgb: np.ndarray) -> None:
        """Keep one micro-camera frame of the fine alignment under way."""
        view = len(self.micro_files) + self.micro_skipped + 1
        kept = self._keep(f"align-{self.alignments + 1:04d}-view-{view}-{MICRO}.jpg", rgb)
        if kept:
            self.micro_files.append(KeptFile(kept, MICRO, view))
        else:
            self.micro_skipped += 1

    def _keep(self, name: str, image: np.ndarray) -> str | None:
        """``image`` written whole as ``name``; None (not written) past the folder's bound."""
        data = encoded(image)
        if self.used + len(data) > self.limit:
            return None
        self.folder.mkdir(parents=True, exist_ok=True)
        write_bytes_atomic(self.folder / name, data)
        self.used += len(data)
        return name

    # -- RunListener -----------------------------------------------------------------------------
    def scanning(self, side: str, at: float) -> None:
        self.scan_files, self.skipped = [], 0

    def scanned(self, side: str, start: float, end: float) -> None:
        self.scan += 1
        if self.scan_files or self.skipped:
            self._record(self.scan, None, self.scan_files, self.skipped, end)
        self.scan_files, self.skipped = [], 0

    def finished(self, action: Action, outcome: Outcome) -> None:
        if not (self.micro_files or self.micro_skipped) or \
                not any(step.primitive == ALIGN_PRIMITIVE for step in action.steps):
            return
        self.alignments += 1
        self._record(None, action.id, self.micro_files, self.micro_skipped, outcome.finished_at)
        self.micro_files, self.micro_skipped = [], 0

    def _record(self, scan: int | None, action: str | None, files: Sequence[KeptFile], skipped: int,
                at: float) -> None:
        if self.journal is None:
            raise EgrapError("frame keeper: no journal to name its frames in (FrameKeeper.journal is unset)")
        self.journal.frames(scan, action, [asdict(f) for f in files], skipped, self.simulated, at)


class KeepingCamera(TappedCamera):
    """``camera`` with every frame it takes kept by ``keeper`` as well; the frame handed on is untouched."""

    def __init__(self, camera: Camera, keeper: FrameKeeper):
        super().__init__(camera)
        self.keeper = keeper

    def tap(self, frame: RgbdFrame) -> None:
        self.keeper.scan_frame(frame)


class KeepingLocator:
    """A recess locator (``sim.world.RecessLocator``) that hands each micro-camera frame it reads to
    ``keeper`` before ``locator`` measures it."""

    def __init__(self, locator: RecessLocator, keeper: FrameKeeper):
        self.locator, self.keeper = locator, keeper
        self.window_side: int | None = locator.window_side

    def __call__(self, frame: Frame, tip: np.ndarray, head_z: float) -> np.ndarray | None:
        """``frame`` kept, then measured by the wrapped locator."""
        self.keeper.micro_frame(frame.rgb)
        return self.locator(frame, tip, head_z)


def coloured_depth(depth: np.ndarray) -> np.ndarray:
    """Metric depth as an RGB image for the eye: near warm, far cool (turbo, over the frame's own
    range of returns), no return black."""
    import cv2

    valid = np.isfinite(depth) & (depth > 0)
    if not valid.any():
        return np.zeros((*depth.shape, 3), np.uint8)
    near, far = float(depth[valid].min()), float(depth[valid].max())
    scaled = np.where(valid, (far - np.where(valid, depth, far)) / max(far - near, 1e-6), 0.0)
    bgr = cv2.applyColorMap(np.clip(scaled * 255, 0, 255).astype(np.uint8), cv2.COLORMAP_TURBO)
    bgr[~valid] = 0
    return np.ascontiguousarray(bgr[:, :, ::-1])


def shrunk(image: np.ndarray) -> np.ndarray:
    """``image`` scaled down to at most ``MAX_SIDE`` px a side: colours averaged, a depth image's
    pixels picked (an average would blend a return into its no-return neighbours)."""
    import cv2

    h, w = image.shape[:2]
    scale = MAX_SIDE / max(h, w)
    if scale >= 1:
        return image
    size = (max(1, round(w * scale)), max(1, round(h * scale)))
    return cv2.resize(image, size, interpolation=cv2.INTER_AREA if image.ndim == 3 else cv2.INTER_NEAREST)


def encoded(rgb: np.ndarray) -> bytes:
    """An RGB image scaled down to at most ``MAX_SIDE`` px a side, as JPEG bytes."""
    import cv2

    rgb = shrunk(rgb)
    h, w = rgb.shape[:2]
    ok, data = cv2.imencode(".jpg", np.ascontiguousarray(rgb[:, :, ::-1]), [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    if not ok:
        raise EgrapError(f"frame keeper: OpenCV could not encode a {w}x{h} image as JPEG")
    return bytes(data.tobytes())
