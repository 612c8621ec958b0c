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
from engine.actions.factory import Action
from engine.geometry import Vec3
from engine.pack.loader import load_pack
from engine.pack.model import Pack
from engine.protocols.executor import Executor
from engine.records import Outcome
from sim.model import ModelPart, ScrewVariant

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


def first_pose(action: Action) -> Vec3:
    """The pose of ``action``'s first step, where the tests start the arm that runs it."""
    pose = action.steps[0].pose
    assert pose is not None, f"{action.id} starts with a step that does not move"
    return pose


def next_outcome(executor: Executor, timeout: float | None = None) -> Outcome:
    """The next outcome of ``executor``, which comes (within ``timeout`` s where one is given)."""
    outcome = executor.wait_next(timeout=timeout)
    assert outcome is not None, "no outcome came" if timeout is None else f"no outcome within {timeout} s"
    return outcome


def screw_variant(part: ModelPart) -> ScrewVariant:
    """The variant of ``part``, a screw (every screw of a device model has one)."""
    assert part.variant is not None, f"part '{part.id}' is not a screw"
    return part.variant


@pytest.fixture(scope="session")
def hdd_pack() -> Pack:
    return load_pack("hdd_3_5")


@pytest.fixture(scope="session")
def minimal_pack() -> Pack:
    return load_pack(MINIMAL_PACK)


@pytest.fixture(scope="session")
def drive_pack() -> Pack:
    return load_pack(DRIVE)
