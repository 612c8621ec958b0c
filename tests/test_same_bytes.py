"""Same input, same bytes: what a command prints and writes does not depend on ``PYTHONHASHSEED``
(no sum, order or tie-break taken over a set's iteration order)."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from tests.conftest import REPO

HASH_SEEDS = ("0", "1", "4242")


def _egrap(hash_seed: str, *args: str, cwd: Path = REPO) -> subprocess.CompletedProcess[bytes]:
    return subprocess.run([sys.executable, "-m", "egrap", *args], cwd=cwd, capture_output=True, check=False,
                          env={**os.environ, "PYTHONPATH": str(REPO), "PYTHONHASHSEED": hash_seed})


@pytest.mark.parametrize("pack, scene, cell", [("hdd_3_5", "full_teardown", "paper_testbed"),
                                               ("laptop_14", "full_teardown", "device_packs/cells/laptop_cell.yaml")])
def test_a_scheduled_plan_prints_the_same_json_under_every_hash_seed(pack: str, scene: str, cell: str) -> None:
    outputs = {_egrap(seed, "plan", "--pack", pack, "--scene", scene, "--cell", cell, "--schedule",
                      "--json").stdout for seed in HASH_SEEDS}
    assert len(outputs) == 1, "the plan's JSON (critical_path_s, lower_bound_s, ...) differs between hash seeds"
    assert b'"critical_path_s"' in outputs.pop()


def _files(folder: Path) -> dict[str, bytes]:
    """Every file of a run folder but its lock, which names the process that held it."""
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir()) if p.is_file() and p.name != "run.lock"}


@pytest.mark.slow
def test_a_kinematic_teardown_writes_the_same_run_folder_under_two_hash_seeds(tmp_path: Path) -> None:
    folders = []
    for seed in HASH_SEEDS[:2]:
        (tmp_path / seed).mkdir()
        result = _egrap(seed, "teardown", "--pack", "hdd_3_5", "--executor", "kinematic", "--device", "seagate",
                        "--seed", "4", "--no-live", "--run-dir", "run", cwd=tmp_path / seed)
        assert result.returncode == 0, result.stderr.decode()
        folders.append(_files(tmp_path / seed / "run"))
    assert sorted(folders[0]) == sorted(folders[1]) and "journal.jsonl" in folders[0]
    assert [name for name in folders[0] if folders[0][name] != folders[1][name]] == []
