"""Executors by name: the built-ins plus plugins from the ``egrap.executors`` entry-point group.

A plugin whose name is already taken, that fails to import, or that is not an
Executor is reported in ``problems``; it is never dropped in silence.
"""
from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from importlib.metadata import EntryPoint, entry_points

from engine.errors import UsageError
from engine.executor import Executor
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
    registry = ExecutorRegistry(dict(BUILTIN), {name: "built-in" for name in BUILTIN})
    found = entry_points(group=ENTRY_POINT_GROUP) if plugins is None else plugins
    for plugin in found:
        origin = f"plugin {plugin.value}"
        if plugin.name in registry.executors:
            registry.problems.append(f"executor '{plugin.name}' from {origin} is ignored: the name is "
                                     f"already taken by {registry.origins[plugin.name]}")
            continue
        try:
            loaded = plugin.load()
        except Exception as exc:
            registry.problems.append(f"executor '{plugin.name}' from {origin} failed to load: "
                                     f"{type(exc).__name__}: {exc}")
            continue
        if not (isinstance(loaded, type) and issubclass(loaded, Executor)):
            registry.problems.append(f"executor '{plugin.name}' from {origin} is not an Executor "
                                     f"subclass (got {loaded!r})")
            continue
        registry.executors[plugin.name] = loaded
        registry.origins[plugin.name] = origin
    return registry
