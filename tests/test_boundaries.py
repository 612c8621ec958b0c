"""Who may import whom (docs/architecture.md): checked on the source, module by module."""
from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
THIRD_PARTY = {
    "engine": {"yaml", "jsonschema", "referencing", "networkx", "numpy"},
    "executors": {"yaml", "networkx", "numpy", "xarm"},
    "sim": {"pybullet", "numpy"},
}
OWN = {"engine": {"engine"}, "executors": {"engine", "executors", "sim"}, "sim": {"engine", "sim"}}


def _imports(file: Path) -> set[str]:
    tree = ast.parse(file.read_text())
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module.split(".")[0])
    return found


@pytest.mark.parametrize("folder", sorted(THIRD_PARTY))
def test_folder_imports_only_what_it_may(folder: str) -> None:
    allowed = THIRD_PARTY[folder] | OWN[folder] | set(sys.stdlib_module_names) | {"__future__"}
    for file in sorted((REPO / folder).rglob("*.py")):
        assert _imports(file) <= allowed, f"{file.relative_to(REPO)} imports {_imports(file) - allowed}"


# The CP-SAT model (egrap/cpsat) checks the scheduler: it re-derives every rule it checks from the run's
# records, the scene and the cell, so of the scheduling code it may read the run records alone.
SCHEDULING_CODE = ("engine.scheduler", "engine.scheduling", "engine.loop", "engine.pilot", "engine.quality",
                   "egrap.scheduling")
RUN_RECORDS = {"RunResult", "Interval", "Resumed"}


def _scheduling_imports(file: Path) -> set[str]:
    """What ``file`` imports of the scheduling code, less the run records."""
    found: set[str] = set()
    for node in ast.walk(ast.parse(file.read_text())):
        if isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.startswith(SCHEDULING_CODE))
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and (node.module or "").startswith(SCHEDULING_CODE):
            found.update(f"{node.module}.{a.name}" for a in node.names if a.name not in RUN_RECORDS)
    return found


def test_the_cpsat_model_never_imports_the_scheduler() -> None:
    files = sorted((REPO / "egrap" / "cpsat").rglob("*.py"))
    assert files
    for file in files:
        assert _scheduling_imports(file) == set(), f"{file.relative_to(REPO)} imports {_scheduling_imports(file)}"
