"""The bench's progress on stderr: a rich progress bar (jobs done, time left) on a terminal, a plain
line per finished job otherwise (a log, a CI run)."""
from __future__ import annotations

import sys
import time
from types import TracebackType
from typing import Any, TextIO


class BenchProgress:
    """``with BenchProgress(total) as p: p.advance(what)`` once per finished job."""

    def __init__(self, total: int, stream: TextIO | None = None):
        self.total, self.done = total, 0
        self.stream = stream or sys.stderr
        self.started = time.perf_counter()
        self._bar: Any = None
        self._task: Any = None

    def __enter__(self) -> BenchProgress:
        if self.stream.isatty():
            from rich.console import Console
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

            self._bar = Progress(TextColumn("bench (simulated)"), BarColumn(), MofNCompleteColumn(),
                                 TextColumn("jobs, time left"), TimeRemainingColumn(),
                                 console=Console(file=self.stream))
            self._bar.start()
            self._task = self._bar.add_task("bench", total=self.total)
        return self

    def advance(self, what: str) -> None:
        self.done += 1
        if self._bar is not None:
            self._bar.advance(self._task)
            return
        elapsed = time.perf_counter() - self.started
        left = elapsed / self.done * (self.total - self.done)
        print(f"bench: {self.done}/{self.total} jobs done ({what}), about {left / 60:.1f} min left",
              file=self.stream, flush=True)

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None,
                 trace: TracebackType | None) -> None:
        if self._bar is not None:
            self._bar.stop()
