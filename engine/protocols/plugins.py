"""Back-ends by name: the built-ins plus plugins from an entry-point group (as pluggy does).

A built-in is named by ``"module:attr"`` and imported the first time it is asked for, so a command
pays for the back-ends it uses only (the torch detector loads torch). A plugin whose name is
already taken, that fails to import, or that is not a subclass of the protocol's base is reported
in the problems; it is never dropped in silence.

Each back-end class declares the ``options`` its ``from_options`` reads; ``check_options`` refuses
one it does not take, and ``options_for`` hands it what a command knows of the run (a seed, the
device) only where it takes them."""
from __future__ import annotations

import importlib
from collections.abc import Collection, Iterable, Mapping
from dataclasses import dataclass
from importlib.metadata import EntryPoint, entry_points
from typing import Any, Generic, TypeVar, cast

from engine.errors import UsageError
from engine.suggest import did_you_mean

T = TypeVar("T")


@dataclass(frozen=True)
class Plugins(Generic[T]):
    """What was found: each name's class (or the ``"module:attr"`` of a built-in not imported yet),
    where it came from, and every plugin that was refused."""

    kind: str  # "executor", "detector": how messages name one
    entries: dict[str, type[T] | str]
    origins: dict[str, str]
    problems: list[str]

    def names(self) -> list[str]:
        return sorted(self.entries)

    def get(self, name: str) -> type[T]:
        """The back-end called ``name``, imported on first use; a usage error names the ones there
        are, or what a built-in that cannot be imported lacks."""
        if name not in self.entries:
            raise UsageError(f"no {self.kind} '{name}'{did_you_mean(name, self.entries)} "
                             f"(available: {', '.join(self.names())})")
        entry = self.entries[name]
        if isinstance(entry, str):
            module, _, attr = entry.partition(":")
            try:
                entry = self.entries[name] = getattr(importlib.import_module(module), attr)
            except ImportError as exc:
                raise UsageError(f"{self.kind} '{name}' cannot be used here: {exc}") from None
        return cast("type[T]", entry)

    @property
    def found(self) -> dict[str, type[T]]:
        """Every back-end by name, each imported."""
        return {name: self.get(name) for name in self.names()}


def load_plugins(kind: str, base: type, base_name: str, builtin: Mapping[str, str], group: str,
                 plugins: Iterable[EntryPoint] | None = None) -> Plugins[T]:
    """The ``builtin`` back-ends (name -> ``"module:attr"``, imported on use), then each plugin of ``group`` (or the
    ``plugins`` given, for tests) that is a subclass of ``base`` (the protocol's abstract base, so
    typed plainly as a class); ``kind`` (``executor``) and ``base_name`` (``an Executor``) word the
    problems."""
    result: Plugins[T] = Plugins(kind, dict(builtin), {name: "built-in" for name in builtin}, [])
    for plugin in entry_points(group=group) if plugins is None else plugins:
        origin = f"plugin {plugin.value}"
        if plugin.name in result.entries:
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
        result.entries[plugin.name] = cast("type[T]", loaded)  # a subclass of base, checked above
        result.origins[plugin.name] = origin
    return result


def check_options(kind: str, name: str, accepted: Collection[str], options: Mapping[str, Any]) -> None:
    """A usage error for each of the ``options`` given (set, not empty) that back-end ``name`` does not
    take: those it takes are ``accepted``; ``kind`` (``executor``) words the error."""
    unknown = sorted(k for k, v in options.items() if v and k not in accepted)
    if unknown:
        takes = f"options: {', '.join(accepted)}" if accepted else "it takes none"
        raise UsageError(f"{kind} '{name}' has no option {', '.join(unknown)} ({takes})")


def options_for(accepted: Collection[str], given: Mapping[str, Any], known: Mapping[str, Any]) -> dict[str, Any]:
    """The options for a back-end taking ``accepted``: every one the user ``given`` (refused later if
    it takes it not), and of what the command ``known``, those it takes."""
    return {**{k: v for k, v in known.items() if k in accepted}, **given}
