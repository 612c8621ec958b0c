"""One writer per run folder: an exclusive ``flock`` on ``run.lock`` in the folder, held for the
whole run, with who holds it written in the file (pid, host, start time).

The kernel drops the lock when its holder's process ends, however it ends (SIGKILL, a crash), so a
lock file left by a process that is gone never blocks: the next writer takes the lock and writes
itself in. A second writer while the holder lives is refused with a usage error naming the holder.
"""
from __future__ import annotations

import fcntl
import json
import os
import socket
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from engine.errors import UsageError

LOCK_NAME = "run.lock"


def _holder(lock: Path) -> str:
    """Who the lock file says holds it, in words."""
    try:
        data = json.loads(lock.read_text(encoding="utf-8"))
        return f"pid {data['pid']} on {data['host']} since {data['started']}"
    except (OSError, ValueError, KeyError, TypeError):
        return "a process that has not written its name yet"


@contextmanager
def run_folder_lock(folder: Path) -> Iterator[Path]:
    """Hold ``folder``'s lock (creating the folder) until the block ends; a usage error when another
    live process holds it. Yields the lock file's path. A folder this made and left holding only the
    lock (the run was refused before its first record) is removed again."""
    made = not folder.exists()
    folder.mkdir(parents=True, exist_ok=True)
    lock = folder / LOCK_NAME
    fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise UsageError(f"run folder {folder} is in use by {_holder(lock)} ({lock}); wait for that run "
                             f"to end or stop it, then try again") from None
        me = {"pid": os.getpid(), "host": socket.gethostname(),
              "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
        os.ftruncate(fd, 0)
        os.pwrite(fd, (json.dumps(me) + "\n").encode(), 0)
        os.fsync(fd)
        try:
            yield lock
        finally:
            if made and [p.name for p in folder.iterdir()] == [LOCK_NAME]:
                lock.unlink()
                folder.rmdir()
    finally:
        os.close(fd)  # closing the only descriptor releases the lock


def lock_holder(folder: Path) -> str | None:
    """Who holds ``folder``'s lock now, in words (None: no live process does); takes nothing and
    makes nothing: a folder without a lock file has no holder."""
    lock = folder / LOCK_NAME
    try:
        fd = os.open(lock, os.O_RDONLY)
    except FileNotFoundError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return _holder(lock)
    finally:
        os.close(fd)  # releases the shared lock where it was taken
    return None
