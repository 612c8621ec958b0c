"""Detector back-ends by name: the built-ins plus plugins from the ``egrap.detectors`` entry-point group.

A plugin whose name is already taken, that fails to import, or that is not a Detector subclass is
reported in ``problems``; it is never dropped in silence."""
from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from importlib.metadata import EntryPoint, entry_points

from egrap.perception.onnx_detector import OnnxDetector
from egrap.perception.oracle import OracleDetector
from egrap.perception.torch_detector import TorchDetector
from engine.errors import UsageError
from engine.perception import Detector
from engine.suggest import did_you_mean

ENTRY_POINT_GROUP = "egrap.detectors"
DEFAULT_DETECTOR = "torch"
BUILTIN: dict[str, type[Detector]] = {"torch": TorchDetector, "onnx": OnnxDetector, "oracle": OracleDetector}


@dataclass
class DetectorRegistry:
    detectors: dict[str, type[Detector]] = field(default_factory=dict)
    origins: dict[str, str] = field(default_factory=dict)
    problems: list[str] = field(default_factory=list)

    def get(self, name: str) -> type[Detector]:
        if name not in self.detectors:
            raise UsageError(f"no detector '{name}'{did_you_mean(name, self.detectors)} "
                             f"(available: {', '.join(sorted(self.detectors))})")
        return self.detectors[name]


def load_detector_registry(plugins: Iterable[EntryPoint] | None = None) -> DetectorRegistry:
    registry = DetectorRegistry(dict(BUILTIN), {name: "built-in" for name in BUILTIN})
    found = entry_points(group=ENTRY_POINT_GROUP) if plugins is None else plugins
    for plugin in found:
        origin = f"plugin {plugin.value}"
        if plugin.name in registry.detectors:
            registry.problems.append(f"detector '{plugin.name}' from {origin} is ignored: the name is "
                                     f"already taken by {registry.origins[plugin.name]}")
            continue
        try:
            loaded = plugin.load()
        except Exception as exc:
            registry.problems.append(f"detector '{plugin.name}' from {origin} failed to load: "
                                     f"{type(exc).__name__}: {exc}")
            continue
        if not (isinstance(loaded, type) and issubclass(loaded, Detector)):
            registry.problems.append(f"detector '{plugin.name}' from {origin} is not a Detector "
                                     f"subclass (got {loaded!r})")
            continue
        registry.detectors[plugin.name] = loaded
        registry.origins[plugin.name] = origin
    return registry
