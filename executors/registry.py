"""Executors by name: the built-ins plus plugins from the ``egrap.executors`` entry-point group.

A built-in is imported when it is first asked for (``engine.protocols.plugins``). A plugin whose name is
already taken, that fails to import, or that is not an Executor is reported in ``problems``; it is
never dropped in silence.
"""
from __future__ import annotations

from collections.abc import Iterable
from importlib.metadata import EntryPoint

from engine.protocols.executor import Executor
from engine.protocols.plugins import Plugins, load_plugins

ENTRY_POINT_GROUP = "egrap.executors"
BUILTIN = {"kinematic": "executors.kinematic:KinematicExecutor", "sim": "executors.sim:SimExecutor",
           "xarm": "executors.xarm.executor:XArmExecutor"}


class ExecutorRegistry(Plugins[Executor]):
    """The executors by name (``get``), where each came from, and the plugins refused."""

    @property
    def executors(self) -> dict[str, type[Executor]]:
        return self.found

    def primitives(self) -> frozenset[str]:
        """Every primitive some registered executor can run (each executor is imported: they are light
        until set up)."""
        return frozenset().union(*(e.primitives for e in self.found.values()))


def load_registry(plugins: Iterable[EntryPoint] | None = None) -> ExecutorRegistry:
    found: Plugins[Executor] = load_plugins("executor", Executor, "an Executor", BUILTIN, ENTRY_POINT_GROUP, plugins)
    return ExecutorRegistry(found.kind, found.entries, found.origins, found.problems)
