"""Test harness: run `egrap ARGS` with every finished action followed by DELAY seconds of wall time,
so a test can act on a live run (send it a signal, try a second writer on its folder)."""
import signal
import sys
import time

from egrap import teardown_progress
from engine.actions.factory import Action
from engine.records import Outcome

delay = float(sys.argv[1])
signal.signal(signal.SIGHUP, signal.SIG_DFL)  # as a terminal's hang-up finds a run, even if the tests run under nohup
finished = teardown_progress.Progress.finished
def slowed(self: teardown_progress.Progress, action: Action, outcome: Outcome) -> None:
    finished(self, action, outcome)
    time.sleep(delay)
teardown_progress.Progress.finished = slowed  # type: ignore[method-assign]
from egrap.cli import main  # noqa: E402 - after the hook is in place

sys.exit(main(sys.argv[2:]))
