"""Back-ends by name: the built-ins plus plugins from an entry-point group (as pluggy does).

A plugin whose name is already taken, that fails to import, or that is not a subclass of the
protocol's base is reported in the problems; it is never dropped in silence."""
from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from importlib.metadata import EntryPoint, entry_points
from typing import Generic, TypeVar, cast

from engine.errors import UsageError
from engine.suggest import did_you_mean

T = TypeVar("T")


@dataclass(frozen=True)
class Plugins(Generic[T]):
    """What was found: each name's class, where it came from, and every plugin that was refused."""

    kind: str  # "executor", "detector": how messages name one
    found: dict[str, type[T]]
    origins: dict[str, str]
    problems: list[str]

    def get(self, name: str) -> type[T]:
        """The back-end called ``name``; a usage error names the ones there are."""
        if name not in self.found:
            raise UsageError(f"no {self.kind} '{name}'{did_you_mean(name, self.found)} "
                             f"(available: {', '.join(sorted(self.found))})")
        return self.found[name]


def load_plugins(kind: str, base: type, base_name: str, builtin: Mapping[str, type[T]], group: str,
                 plugins: Iterable[EntryPoint] | None = None) -> Plugins[T]:
    """The built-ins, then each plugin of ``group`` (or the ``plugins`` given, for tests) that is a
    subclass of ``base`` (the protocol's abstract base, so typed plainly as a class); ``kind``
    (``executor``) and ``base_name`` (``an Executor``) word the problems."""
    result = Plugins(kind, dict(builtin), {name: "built-in" for name in builtin}, [])
    for plugin in entry_points(group=group) if plugins is None else plugins:
        origin = f"plugin {plugin.value}"
        if plugin.name in result.found:
            result.problems.append(f"{kind} '{plugin.name}' from {origin} is ignored: the name is "
                                   f"already taken by {result.origins[plugin.name]}")
            continue
        try:
            loaded = plugin.load()
        except Exception as exc:
            result.problems.append(f"{kind} '{plugin.name}' from {origin} failed to load: "
                                   f"{type(exc).__name__}: {exc}")
            continue
        if not (isinstance(loaded, type) and issubclass(loaded, base)):
            result.problems.append(f"{kind} '{plugin.name}' from {origin} is not {base_name} "
                                   f"subclass (got {loaded!r})")
            continue
        result.found[plugin.name] = cast("type[T]", loaded)  # a subclass of base, checked above
        result.origins[plugin.name] = origin
    return result
