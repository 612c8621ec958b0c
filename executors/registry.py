"""Executors by name: the built-ins plus plugins from the ``egrap.executors`` entry-point group.

A plugin whose name is already taken, that fails to import, or that is not an
Executor is reported in ``problems``; it is never dropped in silence.
"""
from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from importlib.metadata import EntryPoint

from engine.errors import UsageError
from engine.executor import Executor
from engine.plugins import load_plugins
from engine.suggest import did_you_mean
from executors.kinematic import KinematicExecutor
from executors.sim import SimExecutor
from executors.xarm import XArmExecutor

ENTRY_POINT_GROUP = "egrap.executors"
BUILTIN: dict[str, type[Executor]] = {"kinematic": KinematicExecutor, "sim": SimExecutor, "xarm": XArmExecutor}


@dataclass
class ExecutorRegistry:
    executors: dict[str, type[Executor]] = field(default_factory=dict)
    origins: dict[str, str] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)

    def get(self, name: str) -> type[Executor]:
        if name not in self.executors:
            raise UsageError(f"no executor '{name}'{did_you_mean(name, self.executors)} "
                             f"(available: {', '.join(sorted(self.executors))})")
        return self.executors[name]

    def primitives(self) -> frozenset[str]:
        """Every primitive some registered executor can run."""
        return frozenset().union(*(e.primitives for e in self.executors.values()))


def load_registry(plugins: Iterable[EntryPoint] | None = None) -> ExecutorRegistry:
    found = load_plugins("executor", Executor, "an Executor", BUILTIN, ENTRY_POINT_GROUP, plugins)
    return ExecutorRegistry(found.found, found.origins, found.problems)
