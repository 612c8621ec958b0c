"""Files written whole or not at all: a temporary file in the same folder, renamed into place.

A reader (or a second run writing the same file) sees either the old file or the new one,
never a torn mix; a crash, an error or Ctrl-C while writing leaves the old file as it was and
removes the temporary file. A path that is a symbolic link is written through: the file it
points to is replaced and the link is kept.
"""
from __future__ import annotations

import os
import stat
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path


def _mode_for(target: Path) -> int:
    """The permission bits an ordinary ``open(target, "w")`` would leave on the file."""
    try:
        return stat.S_IMODE(target.stat().st_mode)
    except FileNotFoundError:
        umask = os.umask(0)
        os.umask(umask)
        return 0o666 & ~umask


@contextmanager
def atomic_path(path: Path) -> Iterator[Path]:
    """A temporary path beside ``path`` to write to; renamed onto ``path`` when the block ends
    without an exception (after an fsync), deleted when it ends with one."""
    target = Path(os.path.realpath(path))
    try:
        fd, name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=".tmp", dir=target.parent)
    except OSError as exc:
        raise _naming(exc, path) from exc
    temporary = Path(name)
    try:
        os.close(fd)
        yield temporary
        os.chmod(temporary, _mode_for(target))
        with open(temporary, "rb") as written:
            os.fsync(written.fileno())
        os.replace(temporary, target)
    except BaseException as exc:
        temporary.unlink(missing_ok=True)
        if isinstance(exc, OSError) and exc.filename in (name, temporary):
            raise _naming(exc, path) from exc
        raise
    _fsync_folder(target.parent)


def _naming(exc: OSError, path: Path) -> OSError:
    """``exc`` (disk full, no permission, ...) about ``path``, the file the user named, not the temporary one."""
    return OSError(exc.errno, exc.strerror, str(path))


def _fsync_folder(folder: Path) -> None:
    """Make the rename itself durable, where the platform lets a folder be opened."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass  # some file systems do not sync folders; the rename has happened all the same
    finally:
        os.close(fd)


def write_bytes_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` whole or not at all."""
    with atomic_path(path) as temporary:
        temporary.write_bytes(data)


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` whole or not at all."""
    write_bytes_atomic(path, text.encode("utf-8"))
