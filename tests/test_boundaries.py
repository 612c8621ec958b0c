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


def _module(file: Path) -> str:
    return ".".join(file.relative_to(REPO).with_suffix("").parts).removesuffix(".__init__")


def _engine_graph() -> dict[str, set[str]]:
    """Each engine module and the engine modules it imports (``from engine.x import y`` is engine.x,
    and engine.x.y too where that is a module)."""
    files = sorted((REPO / "engine").rglob("*.py"))
    modules = {_module(file) for file in files}
    return {_module(file): _modules(file) & modules for file in files}


def _reached(graph: dict[str, set[str]], start: str) -> set[str]:
    """Every engine module ``start`` imports, straight or through others."""
    seen: set[str] = set()
    todo = list(graph.get(start, ()))
    while todo:
        name = todo.pop()
        if name not in seen:
            seen.add(name)
            todo.extend(graph.get(name, ()))
    return seen


def _within(name: str, place: str) -> bool:
    return name == place or name.startswith(place + ".")


NEVER = [  # (modules under this name, never reach this one, why)
    ("engine.scheduling", "engine.loop", "the jobs report a failure or no ready work to the loop's Lookout"),
    ("engine.scheduling.decisions", "engine.loop", "a decision knows nothing of re-scans"),
    ("engine.audit", "engine.scheduling", "the audit re-derives what it checks from the records"),
    ("engine.records", "engine.scheduling", "the journal and the audit read the records without the planner"),
    ("engine.loop.journal", "engine.scheduling", "a journal keeps records, it does not plan"),
]


@pytest.mark.parametrize(("place", "never", "why"), NEVER, ids=[f"{p} -/-> {n}" for p, n, _ in NEVER])
def test_the_layers_keep_apart(place: str, never: str, why: str) -> None:
    graph = _engine_graph()
    for module in (m for m in graph if _within(m, place)):
        assert not any(_within(name, never) for name in _reached(graph, module)), f"{module} reaches {never}: {why}"


SCHEDULING_LAYERS = {  # each layer of engine.scheduling and the layers below it that it may import
    "state": set(),
    "windows": {"state"},
    "reservations": {"state"},
    "endings": {"state"},
    "ahead": {"state", "reservations"},
    "decisions": {"state", "reservations", "windows", "ahead"},
    "jobs": {"state", "reservations", "endings", "windows"},
    "stalls": {"state", "reservations", "decisions"},
    "scheduler": {"state", "windows", "reservations", "endings", "decisions", "jobs", "stalls"},
    "cell_fit": set(),
    "doubles": {"state", "reservations", "decisions"},
    "pilot": {"decisions", "scheduler"},
}


def test_the_scheduling_layers_import_only_those_below() -> None:
    graph = _engine_graph()
    package = {m.removeprefix("engine.scheduling.") for m in graph if m.startswith("engine.scheduling.")}
    assert package == set(SCHEDULING_LAYERS)
    for layer, below in SCHEDULING_LAYERS.items():
        used = {m.removeprefix("engine.scheduling.") for m in graph[f"engine.scheduling.{layer}"]
                if m.startswith("engine.scheduling.")}
        assert used <= below, f"engine.scheduling.{layer} imports {used - below}"


# The CP-SAT model (egrap/cpsat) checks the scheduler: it re-derives every rule it checks from the run's
# records (engine.records), the scene and the cell, and imports none of the scheduling code.
SCHEDULING_CODE = ("engine.scheduling", "engine.loop", "engine.audit.quality", "egrap.scheduling")


def test_the_cpsat_model_never_imports_the_scheduler() -> None:
    files = sorted((REPO / "egrap" / "cpsat").rglob("*.py"))
    assert files
    for file in files:
        used = {name for name in _modules(file) if name.startswith(SCHEDULING_CODE)}
        assert not used, f"{file.relative_to(REPO)} imports {used}"


# the libraries whose import costs seconds or writes into the home folder, each behind one module that
# imports it on first use (tests/test_startup.py checks that the light commands never do)
ONE_PLACE = {"pybullet": "sim/bullet.py", "xarm": "executors/xarm/sdk.py",
             "pyrealsense2": "egrap/perception/realsense.py"}


@pytest.mark.parametrize("library", sorted(ONE_PLACE))
def test_a_library_loaded_on_first_use_is_imported_in_one_place(library: str) -> None:
    importers = sorted(str(file.relative_to(REPO)) for folder in ("egrap", "engine", "executors", "sim", "benchmarks")
                       for file in (REPO / folder).rglob("*.py") if library in _imports(file))
    assert importers == [ONE_PLACE[library]]
