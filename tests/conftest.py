"""Shared fixtures: the bundled HDD pack and the minimal example pack."""
from __future__ import annotations

from pathlib import Path

import pytest

from engine.pack_loader import load_pack
from engine.pack_model import Pack

DATA = Path(__file__).parent / "data"
MINIMAL_PACK = DATA / "minimal_pack.yaml"


@pytest.fixture(scope="session")
def hdd_pack() -> Pack:
    return load_pack("hdd_3_5")


@pytest.fixture(scope="session")
def minimal_pack() -> Pack:
    return load_pack(MINIMAL_PACK)
