"""A wheel (not only an editable install) carries the code and the bundled packs, cells, schemas."""
from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

from tests.test_cli_validate import REPO


def test_wheel_contains_the_data_and_validates_the_bundled_pack(tmp_path: Path) -> None:
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                    "-w", str(tmp_path / "dist"), str(REPO)], check=True, capture_output=True, timeout=300)
    (wheel,) = (tmp_path / "dist").glob("egrap-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    for needed in ("device_packs/hdd_3_5/pack.yaml", "device_packs/hdd_3_5/scenes/full_teardown.yaml",
                   "device_packs/hdd_3_5/tests/l1_lid.yaml", "device_packs/cells/paper_testbed.yaml",
                   "device_packs/schema/pack.schema.json", "executors/kinematic/executor.py"):
        assert needed in names
    assert not any(n.startswith(("tests/", "benchmarks/")) for n in names)
    site = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(site), str(wheel)],
                   check=True, capture_output=True, timeout=300)
    env = {**os.environ, "PYTHONPATH": str(site), "WHEEL_SITE": str(site)}
    check_then_run = ("import os, sys, engine; assert engine.__file__.startswith(os.environ['WHEEL_SITE']); "
                      "from egrap.cli import main; sys.exit(main())")
    result = subprocess.run([sys.executable, "-c", check_then_run, "validate", "hdd_3_5"], cwd=tmp_path,
                            env=env, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "hdd_3_5/pack.yaml: valid" in result.stdout
