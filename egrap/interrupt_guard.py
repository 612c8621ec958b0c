"""Ctrl-C that lands in a finalizer (a ``__del__``, a weakref callback, a garbage-collector pass) is
one Python cannot raise: it prints "Exception ignored in ..." with a traceback and drops it, and the
command runs on as if no one had asked it to stop. Matplotlib drawing a chart runs many finalizers.
``interrupts_kept`` keeps such an interrupt instead, prints nothing, and raises it again as a
``KeyboardInterrupt`` when its block ends, so the command exits 130 like Ctrl-C at any other moment."""
from __future__ import annotations

import sys
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any


@contextmanager
def interrupts_kept() -> Iterator[None]:
    """While the block runs, an interrupt raised in a finalizer is kept (other unraisable errors go to
    the hook there was); after it, a kept interrupt is raised as ``KeyboardInterrupt``."""
    earlier = sys.unraisablehook
    kept: list[BaseException] = []

    def hook(unraisable: Any) -> None:
        if isinstance(unraisable.exc_value, KeyboardInterrupt):
            kept.append(unraisable.exc_value)
        else:
            earlier(unraisable)

    sys.unraisablehook = hook
    try:
        yield
    finally:
        sys.unraisablehook = earlier
    if kept:
        raise KeyboardInterrupt from kept[0]
