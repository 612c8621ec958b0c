"""Cameras over recorded sessions (``camera_session``): ``RecordingCamera`` saves every frame another
camera takes, ``RecordedCamera`` replays a session's frames one per capture, in the order taken."""
from __future__ import annotations

from pathlib import Path

from egrap.perception.camera_session import SessionWriter, load_frame, read_session
from engine.errors import EgrapError
from engine.protocols.camera import Camera, RgbdFrame, TappedCamera


class RecordingCamera(TappedCamera):
    """``camera`` with each frame it takes written to the session folder ``folder`` as well (a new
    one; ``resumed``: the session of a run resumed, added to); the frame handed on is the one taken,
    untouched."""

    def __init__(self, camera: Camera, folder: Path, *, resumed: bool = False):
        super().__init__(camera)
        self.writer = SessionWriter(folder, resumed=resumed)

    def tap(self, frame: RgbdFrame) -> None:
        self.writer.write(frame, self.arm)

    def describe(self) -> str:
        """The wrapped camera's description, and where its frames are kept."""
        return f"{self.camera.describe()} (recorded to {self.writer.folder})"


class RecordedCamera(Camera):
    """The frames camera ``name`` took in session ``folder`` (its only camera's when ``name`` is
    None), one per capture; asking past the last is an error naming how many there were."""

    def __init__(self, folder: Path, name: str | None = None):
        entries = read_session(folder)
        names = sorted({e.camera for e in entries})
        if name is None and len(names) > 1:
            raise EgrapError(f"camera session {folder} holds frames of {', '.join(names)}: name the camera to replay")
        self._name = name or names[0]
        self.entries = [e for e in entries if e.camera == self._name]
        if not self.entries:
            raise EgrapError(f"camera session {folder}: no frame of camera '{self._name}' "
                             f"(cameras: {', '.join(names)})")
        arms = sorted({e.arm for e in self.entries})
        if len(arms) > 1:
            raise EgrapError(f"camera session {folder}: camera '{self._name}' is on arms {', '.join(arms)}; "
                             f"an eye-in-hand camera is on one")
        self.folder, self._arm, self.taken = folder, arms[0], 0

    @property
    def name(self) -> str:
        return self._name

    @property
    def arm(self) -> str:
        return self._arm

    def describe(self) -> str:
        """The session replayed."""
        return f"camera '{self._name}' replayed from the recorded session {self.folder}"

    def capture(self) -> RgbdFrame:
        """The session's next frame."""
        if self.taken == len(self.entries):
            raise EgrapError(f"camera session {self.folder}: all {len(self.entries)} frames of camera "
                             f"'{self._name}' replayed; the scan asked for one more (was it recorded on the same "
                             f"device, seed and scan poses?)")
        self.taken += 1
        return load_frame(self.folder, self.entries[self.taken - 1])
