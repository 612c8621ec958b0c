"""The camera frames a run kept (``egrap/run_frames.py``) as ``egrap view`` shows them: each scan's
views (RGB and depth) and each fine alignment's micro-camera frames as thumbnails (click one to
enlarge it), the latest frame, and the one file of the run folder's ``frames/`` a request may have.
The journal's ``frames`` records say which files there are; a file the record names that is not on
disk is shown as missing. A served page links the files (``/run/NAME/frames/FILE``); an exported one
holds a bounded subset inside it as data (the last view of each scan, the last frame of each
alignment), the rest said to be in the run folder."""
from __future__ import annotations

import base64
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from html import escape
from pathlib import Path
from typing import Any

from egrap.run_frames import FRAMES_FOLDER, MAX_BYTES, KeptFile
from engine.errors import EgrapError

KIND_NAMES = {"rgb": "RGB", "depth": "depth", "micro": "micro-camera"}
EXPORT_MAX_BYTES = 8 * 1024 * 1024  # the frames an exported page holds at most

FRAMES_STYLE = """
.frameset { margin: 0.4em 0; } .frameset figure { display: inline-block; margin: 2px 4px; text-align: center; }
.frameset img.frame { width: 120px; cursor: zoom-in; border: 1px solid #ccc; } figcaption { font-size: 11px; }
.frame.missing { display: inline-block; width: 120px; font-size: 11px; color: #a33; border: 1px dashed #a33; }
#enlarged { position: fixed; inset: 0; background: rgba(0,0,0,0.8); display: none; align-items: center;
justify-content: center; cursor: zoom-out; } #enlarged img { width: min(90vw, 960px); }
.latest img.frame { width: 320px; }
"""

ENLARGE_SCRIPT = """
document.addEventListener('click', (e) => {
  const box = document.getElementById('enlarged');
  if (e.target.matches && e.target.matches('img.frame')) {
    box.querySelector('img').src = e.target.src; box.querySelector('img').alt = e.target.alt;
    box.style.display = 'flex';
  } else if (box && box.contains(e.target)) { box.style.display = 'none'; }
});
"""
ENLARGED = "<div id='enlarged'><img alt=''></div>"


@dataclass(frozen=True)
class FrameSet:
    """What one scan (``scan``) or one action's fine alignment (``action``) kept."""

    scan: int | None
    action: str | None
    files: tuple[KeptFile, ...]
    skipped: int
    simulated: bool
    t: float

    @property
    def title(self) -> str:
        return f"scan {self.scan}" if self.scan is not None else f"fine alignment of {self.action}"


def frame_sets(records: Iterable[Mapping[str, Any]]) -> tuple[FrameSet, ...]:
    """The journal's ``frames`` records (checked as read) as the page shows them."""
    return tuple(FrameSet(r["scan"], r["action"], tuple(KeptFile(f["file"], f["kind"], f["view"]) for f in r["files"]),
                          int(r["skipped"]), bool(r["simulated"]), float(r["t"])) for r in records)


class NoSuchFrame(EgrapError):
    """A frame asked for that is not a file of the run folder's ``frames/``."""


def frame_file(folder: Path, name: str) -> Path:
    """The kept frame ``name`` of the run in ``folder``: refused unless it is a file directly in its
    ``frames/`` (no other folder, no way out of it through ``..`` or a link)."""
    frames = (folder / FRAMES_FOLDER).resolve()
    path = (frames / name).resolve()
    if "/" in name or "\\" in name or name.startswith(".") or path.parent != frames or not path.is_file():
        raise NoSuchFrame(f"no frame '{name}' in {folder.name}/{FRAMES_FOLDER}")
    return path


Source = Callable[[KeptFile], "str | None"]  # where the page's image of a kept file comes from (None: not shown)


def served(run_name: str) -> Source:
    """Each frame linked as the server serves it."""
    return lambda kept: f"/run/{run_name}/{FRAMES_FOLDER}/{kept.file}"


def embedded(folder: Path, sets: Sequence[FrameSet], budget: int = EXPORT_MAX_BYTES) -> Source:
    """The exported page's frames as data: each set's last view (RGB and depth; the last micro
    frame), newest sets first until ``budget`` bytes are spent; the others not shown."""
    chosen: dict[str, str] = {}
    spent = 0
    for frame_set in reversed(sets):
        last = max((k.view for k in frame_set.files), default=0)
        for kept in (k for k in frame_set.files if k.view == last):
            path = folder / FRAMES_FOLDER / kept.file
            size = path.stat().st_size if path.is_file() else 0
            if size and spent + size <= budget:
                chosen[kept.file] = "data:image/jpeg;base64," + base64.b64encode(path.read_bytes()).decode()
                spent += size
    return lambda kept: chosen.get(kept.file)


def frames_section(folder: Path, sets: Sequence[FrameSet], scanner: str, source: Source) -> str:
    """The run's frames: the latest, each scan's views, each fine alignment's micro frames; or what
    says there are none (an oracle scanner takes no images)."""
    if not sets:
        return f"<h2>Camera frames</h2><p class='muted frames-none'>no camera frames (scanner: {escape(scanner)})</p>"
    scans = [s for s in sets if s.scan is not None]
    alignments = [s for s in sets if s.scan is None]
    return ("<h2>Camera frames</h2>" + latest_frame(folder, sets, source)
            + (f"<h3>Scans</h3>{''.join(_frame_set(folder, s, source) for s in scans)}" if scans else "")
            + (f"<h3>Fine alignment (micro-camera)</h3>{''.join(_frame_set(folder, s, source) for s in alignments)}"
               if alignments else "") + ENLARGED)


def latest_frame(folder: Path, sets: Sequence[FrameSet], source: Source) -> str:
    """The last frame the run kept, larger, its RGB (or micro-camera) image rather than its depth (a
    live page shows each new one as it comes)."""
    for frame_set in reversed(sets):
        for kept in sorted(reversed(frame_set.files), key=lambda k: k.kind == "depth"):
            src = source(kept)
            if src is not None and (folder / FRAMES_FOLDER / kept.file).is_file():
                return (f"<div class='latest'><p>Latest: {escape(frame_set.title)}, "
                        f"{_caption(kept, frame_set)}</p>{_image(kept, frame_set, src)}</div>")
    return ""


def _frame_set(folder: Path, frame_set: FrameSet, source: Source) -> str:
    shown, left_out = [], 0
    for kept in frame_set.files:
        src = source(kept)
        if not (folder / FRAMES_FOLDER / kept.file).is_file():
            shown.append(f"<span class='frame missing' title='{escape(kept.file)}'>{_caption(kept, frame_set)}: "
                         f"missing</span>")
        elif src is None:
            left_out += 1
        else:
            shown.append(f"<figure>{_image(kept, frame_set, src)}<figcaption>{_caption(kept, frame_set)}"
                         f"</figcaption></figure>")
    notes = ([f"{left_out} more in the run folder's {FRAMES_FOLDER}/, not in this file"] if left_out else []) \
        + ([f"{frame_set.skipped} not kept: the frames folder's bound of {MAX_BYTES // 2**20} MiB was reached"]
           if frame_set.skipped else [])
    return (f"<div class='frameset'><b>{escape(frame_set.title)}</b> "
            f"<span class='muted'>at {frame_set.t:.1f} s{' (simulated)' if frame_set.simulated else ''}</span><br>"
            + "".join(shown) + "".join(f"<p class='muted'>{escape(n)}</p>" for n in notes) + "</div>")


def _caption(kept: KeptFile, frame_set: FrameSet) -> str:
    return (f"view {kept.view} {KIND_NAMES.get(kept.kind, escape(kept.kind))}"
            + (" (simulated)" if frame_set.simulated else ""))


def _image(kept: KeptFile, frame_set: FrameSet, src: str) -> str:
    alt = f"{frame_set.title}, {_caption(kept, frame_set)}"
    return (f"<img class='frame {escape(kept.kind)}' loading='lazy' alt='{escape(alt)}' title='{escape(alt)}' "
            f"src='{escape(src)}'>")
