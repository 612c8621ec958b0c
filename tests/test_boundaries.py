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


def _modules(file: Path) -> set[str]:
    """The dotted names ``file`` imports (modules, and names from them), at any depth of its code."""
    tree = ast.parse(file.read_text())
    found: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.add(node.module)
            found.update(f"{node.module}.{alias.name}" for alias in node.names)  # ``from sim import testbed``
    return found


def _imports(file: Path) -> set[str]:
    return {name.split(".")[0] for name in _modules(file)}


@pytest.mark.parametrize("folder", sorted(THIRD_PARTY))
def test_folder_imports_only_what_it_may(folder: str) -> None:
    allowed = THIRD_PARTY[folder] | OWN[folder] | set(sys.stdlib_module_names) | {"__future__"}
    for file in sorted((REPO / folder).rglob("*.py")):
        assert _imports(file) <= allowed, f"{file.relative_to(REPO)} imports {_imports(file) - allowed}"


# one direction inside sim/: the testbed over the primitives over the world
SIM_LAYERS = {
    "sim/world.py": ("sim.primitives", "sim.testbed"),
    "sim/primitives": ("sim.testbed",),
}


@pytest.mark.parametrize("where", sorted(SIM_LAYERS))
def test_sim_layers_import_only_downwards(where: str) -> None:
    path = REPO / where
    for file in sorted(path.rglob("*.py")) if path.is_dir() else [path]:
        above = {m for m in _modules(file) if m.startswith(SIM_LAYERS[where])}
        assert not above, f"{file.relative_to(REPO)} imports {above}, a layer above it"
