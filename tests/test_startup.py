"""Commands start fast and touch nothing of the user's: the heavy libraries (torch, pybullet, OpenCV,
the xArm SDK, Ray, OR-Tools, matplotlib) load only in the commands that use them, and every command
works with a home folder nothing can be written to. Each check runs the commands in a fresh
interpreter, as a user's shell does."""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

from tests.conftest import CELL, DRIVE, REPO

HEAVY = ("torch", "pybullet", "cv2", "xarm", "ray", "ortools", "matplotlib")
RUNNER = """
import contextlib, io, json, sys
from egrap.cli import main
done = []
for argv in json.loads(sys.argv[2]):
    err = io.StringIO()
    with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(err):
        code = main(argv)
    done.append({"argv": argv, "code": code, "stderr": err.getvalue(),
                 "heavy": sorted(m for m in json.loads(sys.argv[3]) if m in sys.modules)})
with open(sys.argv[1], "w") as out:
    json.dump(done, out)
"""
LIGHT_COMMANDS = [
    ["--help"],
    ["validate", "hdd_3_5"],
    ["plan", "--pack", "hdd_3_5", "--scene", "full_teardown"],
    ["plan", "--pack", str(DRIVE), "--scene", "l1_lid", "--cell", str(CELL), "--schedule", "--rollouts", "50"],
    ["plan", "--pack", "hdd_3_5", "--scene", "full_teardown", "--schedule"],
    ["test", "hdd_3_5"],
    ["executors"],
]


def _run(commands: list[list[str]], home: Path, tmp_path: Path,
         watched: tuple[str, ...] = HEAVY) -> list[dict[str, object]]:
    """Run ``commands`` one after the other in one fresh interpreter with ``home`` as $HOME, noting
    which of the ``watched`` modules each left loaded."""
    report = tmp_path / "report.json"
    env = {**os.environ, "HOME": str(home), "PYTHONPATH": str(REPO)}
    subprocess.run([sys.executable, "-c", RUNNER, str(report), json.dumps(commands), json.dumps(watched)],
                   check=True, cwd=tmp_path, env=env, timeout=600)
    return list(json.loads(report.read_text()))


def test_the_light_commands_load_no_heavy_library_and_work_where_home_cannot_be_written(tmp_path: Path) -> None:
    (tmp_path / "file").write_text("a regular file: nothing can be made under it, even by root\n")
    home = tmp_path / "file" / "home"
    done = _run([*LIGHT_COMMANDS, ["xarm", "check", "--cell", "xarm_example"]], home, tmp_path)
    *light, xarm = done
    for command in light:
        assert (command["code"], command["heavy"]) == (0, []), command
        assert "Traceback" not in str(command["stderr"]), command
    assert xarm["code"] == 1 and "Traceback" not in str(xarm["stderr"])
    assert str(xarm["stderr"]).startswith("error: xarm-python-sdk cannot start: on import it makes its log folder "
                                          "under the home folder (~/.UFACTORY)")


def test_no_command_writes_into_the_home_folder(tmp_path: Path) -> None:
    home = tmp_path / "home"
    home.mkdir()
    done = _run(LIGHT_COMMANDS, home, tmp_path)
    assert [command["code"] for command in done] == [0] * len(LIGHT_COMMANDS)
    assert list(home.iterdir()) == []  # no ~/.UFACTORY, no cache


BENCH_HELP = """
import contextlib, io, json, runpy, sys
report, scripts = sys.argv[1], json.loads(sys.argv[2])
done = {}
for script in scripts:
    sys.argv = [script, "--help"]
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.suppress(SystemExit):
        runpy.run_path(script, run_name="__main__")
    done[script] = {"usage": "usage:" in out.getvalue(), "torch": "torch" in sys.modules}
with open(report, "w") as out:
    json.dump(done, out)
"""


def test_no_benchmarks_help_loads_torch(tmp_path: Path) -> None:
    scripts = [str(p) for p in sorted((REPO / "benchmarks").glob("bench_*.py"))]
    report = tmp_path / "report.json"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), str(REPO / "benchmarks")])}
    subprocess.run([sys.executable, "-c", BENCH_HELP, str(report), json.dumps(scripts)], check=True, cwd=tmp_path,
                   env=env, timeout=600)
    done = json.loads(report.read_text())
    assert done == {script: {"usage": True, "torch": False} for script in scripts}


def test_validate_loads_neither_the_graph_library_nor_numpy(tmp_path: Path) -> None:
    # checking a pack needs its documents, not the live graph (networkx) or the geometry (numpy)
    [done] = _run([["validate", "hdd_3_5"]], tmp_path, tmp_path, ("networkx", "numpy"))
    assert (done["code"], done["heavy"]) == (0, []), done


def test_help_loads_none_of_the_runs_machinery(tmp_path: Path) -> None:
    # egrap --help names every command: it imports their modules, never what they run on
    watched = ("engine.loop.journal", "engine.scheduling.scheduler", "numpy", "starlette", "uvicorn")
    [done] = _run([["--help"]], tmp_path, tmp_path, watched)
    assert (done["code"], done["heavy"]) == (0, []), done
