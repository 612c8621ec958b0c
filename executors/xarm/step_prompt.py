"""The step mode of a first run on a real cell (``egrap teardown --executor xarm --step``): before
each motion the operator is asked on the terminal to go on (Enter), skip the rest of the questions
(``s``: the run goes on without asking) or stop (``q``).

``TerminalStepper.ask`` writes the question to stderr and reads the answer from stdin, one question
at a time however many arms ask; anything else is asked again, and a closed stdin stops (nothing is
moved without an answer). After ``q`` the executor stops every arm, then ``stopped()`` interrupts
the run as Ctrl-C does (``interrupt_main``), so the journal ends ``interrupted``.
"""
from __future__ import annotations

import ctypes
import os
import signal
import sys
import threading
from typing import Literal, Protocol

Answer = Literal["go", "stop"]
QUESTION = "[Enter] go on, [s] skip the rest (no more questions), [q] stop every arm: "


class Stepper(Protocol):
    """Asked before each motion of a run in step mode."""

    def ask(self, arm: str, motion: str) -> Answer:
        """Whether ``arm`` may make ``motion`` (a line saying what it is)."""
        ...

    def stopped(self) -> None:
        """Told once every arm was stopped after an answer ``stop``."""
        ...


class TerminalStepper:
    """The operator at this process's terminal (stdin and stderr)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.skipping = False

    def ask(self, arm: str, motion: str) -> Answer:
        """Ask until the operator answers Enter, ``s`` or ``q`` (a closed stdin: ``q``)."""
        with self._lock:
            while not self.skipping:
                sys.stderr.write(f"step: {arm}: {motion}\n  {QUESTION}")
                sys.stderr.flush()
                line = sys.stdin.readline()
                answer = line.strip().lower()
                if not line or answer == "q":
                    sys.stderr.write("step: stopping every arm\n" if line else "\nstep: no answer (stdin closed): "
                                     "stopping every arm\n")
                    return "stop"
                if answer == "s":
                    self.skipping = True
                    sys.stderr.write("step: no more questions; the run goes on\n")
                elif answer == "":
                    return "go"
                else:
                    sys.stderr.write(f"step: '{answer}' is not an answer\n")
            return "go"

    def stopped(self) -> None:
        """Interrupt the run as Ctrl-C does: its record ends ``interrupted``."""
        interrupt_main()


def interrupt_main() -> None:
    """A KeyboardInterrupt in the main thread, as Ctrl-C raises it, whatever this process does with
    SIGINT: where Python's own handler has it, the signal itself; where it does not (a run started
    in the background ignores SIGINT, a harness may have put back its default action, which would
    kill the process unrecorded), the exception set on the main thread directly."""
    main = threading.main_thread()
    if signal.getsignal(signal.SIGINT) is signal.default_int_handler:
        os.kill(os.getpid(), signal.SIGINT)
    elif threading.current_thread() is main:
        raise KeyboardInterrupt
    else:
        ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(main.ident or 0), ctypes.py_object(KeyboardInterrupt))
