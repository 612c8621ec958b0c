"""Shared fixtures: the bundled HDD pack, the minimal example pack, and the CLI run in-process."""
from __future__ import annotations

import contextlib
import io
import os
from dataclasses import dataclass
from pathlib import Path

import pytest

from egrap.cli import main
from engine.pack_loader import load_pack
from engine.pack_model import Pack

REPO = Path(__file__).resolve().parents[1]
DATA = Path(__file__).parent / "data"
MINIMAL_PACK = DATA / "minimal_pack.yaml"


@dataclass(frozen=True)
class CliResult:
    """What one ``egrap`` command returned and printed."""
    returncode: int
    stdout: str
    stderr: str


def egrap(*args: str, cwd: Path = REPO) -> CliResult:
    """Run ``egrap ARGS`` in this process through ``egrap.cli.main`` (so coverage counts it),
    from the working folder ``cwd``, capturing what it prints."""
    out, err = io.StringIO(), io.StringIO()
    previous = Path.cwd()
    os.chdir(cwd)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            code = main(list(args))
    finally:
        os.chdir(previous)
    return CliResult(code, out.getvalue(), err.getvalue())


@pytest.fixture(scope="session")
def hdd_pack() -> Pack:
    return load_pack("hdd_3_5")


@pytest.fixture(scope="session")
def minimal_pack() -> Pack:
    return load_pack(MINIMAL_PACK)
