"""pybullet, imported in one place and only when the sim first calls it: a command that never builds a
world never loads it. The build banner its C library prints on import is kept out of the terminal and
of what tools parse (``egrap plan --json``)."""
from __future__ import annotations

import ctypes
import os
import sys
from types import ModuleType
from typing import Any


def _import_quietly() -> ModuleType:
    sys.stdout.flush()
    sys.stderr.flush()
    saved = {fd: os.dup(fd) for fd in (1, 2)}
    try:
        with open(os.devnull, "w") as null:
            for fd in saved:
                os.dup2(null.fileno(), fd)
            import pybullet

            ctypes.CDLL(None).fflush(None)  # what C buffered goes to /dev/null too
    finally:
        for fd, copy in saved.items():
            os.dup2(copy, fd)
            os.close(copy)
    return pybullet


class _OnFirstUse(ModuleType):
    """Stands for pybullet: the first name read imports it and copies its names in, so later reads
    are plain attribute look-ups."""

    def __getattr__(self, name: str) -> Any:
        self.__dict__.update(vars(_import_quietly()))
        return self.__dict__[name] if name in self.__dict__ else super().__getattribute__(name)


pb = _OnFirstUse("pybullet")
