"""Shared fixtures: the bundled HDD pack, the test-owned packs under tests/data/, and the CLI run in-process.

Engine tests use the test drive (tests/data/drive: pack, scenes, pack tests) or the minimal pack, never the
shipped device_packs/hdd_3_5, so a pack author editing the shipped pack breaks no engine test; the tests
that check the shipped files themselves use ``hdd_pack``."""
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
DRIVE = DATA / "drive"  # the test drive: a three-layer pack with every relation, see its pack.yaml
DRIVE_SCENES = DRIVE / "scenes"
CELL = DATA / "cell.yaml"  # the tests' two-arm cell, modelled on the paper's testbed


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


@pytest.fixture(scope="session")
def drive_pack() -> Pack:
    return load_pack(DRIVE)
