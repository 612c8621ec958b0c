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


# the libraries whose import costs seconds or writes into the home folder, each behind one module that
# imports it on first use (tests/test_startup.py checks that the light commands never do)
ONE_PLACE = {"pybullet": "sim/bullet.py", "xarm": "executors/xarm/sdk.py"}


@pytest.mark.parametrize("library", sorted(ONE_PLACE))
def test_a_library_loaded_on_first_use_is_imported_in_one_place(library: str) -> None:
    importers = sorted(str(file.relative_to(REPO)) for folder in ("egrap", "engine", "executors", "sim", "benchmarks")
                       for file in (REPO / folder).rglob("*.py") if library in _imports(file))
    assert importers == [ONE_PLACE[library]]
