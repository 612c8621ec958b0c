"""Test harness: run `egrap ARGS` and SIGKILL the process at the N-th action start or finish."""
import os
import signal
import sys

from egrap import teardown_progress

n, where = int(sys.argv[1]), sys.argv[2]
count = [0]
hook = getattr(teardown_progress.Progress, where)
def killing(self: teardown_progress.Progress, *args: object) -> None:
    hook(self, *args)
    count[0] += 1
    if count[0] == n:
        os.kill(os.getpid(), signal.SIGKILL)
setattr(teardown_progress.Progress, where, killing)
from egrap.cli import main  # noqa: E402 - after the hook is in place

sys.exit(main(sys.argv[3:]))
