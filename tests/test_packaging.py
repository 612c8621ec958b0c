"""A wheel (not only an editable install) carries the code and the bundled packs, cells, schemas."""
from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
CODE = ("egrap", "engine", "executors", "sim")
DATA = "device_packs"


def _shipped_in_the_checkout() -> set[str]:
    """What the wheel must hold, read off the source tree: every module, every data file."""
    modules = {p for folder in CODE for p in (REPO / folder).rglob("*.py")}
    data = {p for p in (REPO / DATA).rglob("*") if p.is_file() and p.suffix in (".py", ".yaml", ".json")}
    data |= {p for folder in CODE for suffix in ("*.obj", "*.pt") for p in (REPO / folder).rglob(suffix)}
    return {p.relative_to(REPO).as_posix() for p in modules | data if "__pycache__" not in p.parts}


@pytest.mark.slow
def test_wheel_contains_the_code_and_data_and_validates_the_bundled_pack(tmp_path: Path) -> None:
    subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q",
                    "-w", str(tmp_path / "dist"), str(REPO)], check=True, capture_output=True, timeout=300)
    (wheel,) = (tmp_path / "dist").glob("egrap-*.whl")
    names = set(zipfile.ZipFile(wheel).namelist())
    needed = _shipped_in_the_checkout()
    assert {f"{DATA}/schema/pack.schema.json", "engine/scheduling/scheduler.py"} <= needed  # the tree was read
    assert sorted(needed - names) == []
    assert not any(n.startswith(("tests/", "benchmarks/")) for n in names)
    site = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(site), str(wheel)],
                   check=True, capture_output=True, timeout=300)
    env = {**os.environ, "PYTHONPATH": str(site), "WHEEL_SITE": str(site)}
    check_then_run = ("import os, sys, engine; assert engine.__file__.startswith(os.environ['WHEEL_SITE']); "
                      "from egrap.cli import main; sys.exit(main())")
    result = subprocess.run([sys.executable, "-c", check_then_run, "validate", "hdd_3_5"], check=False,
                            cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert result.returncode == 0, result.stderr
    assert "hdd_3_5/pack.yaml: valid" in result.stdout
