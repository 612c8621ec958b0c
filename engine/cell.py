"""The robot cell: arms, capabilities, tools, cameras, bins and safety margins."""
from __future__ import annotations

from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Mapping

from engine.documents import CELL, load_checked
from engine.errors import InvalidInputError, Problem, UsageError
from engine.geometry import Vec3
from engine.pack_model import Pack, frozen_map
from engine.suggest import did_you_mean
from engine.yaml_source import Document, JsonPath, display_path

DEFAULT_CELL = "paper_testbed"


@dataclass(frozen=True, slots=True)
class Tool:
    name: str
    radius: float
    length: float
    rpm: float | None = None


@dataclass(frozen=True, slots=True)
class Arm:
    name: str
    model: str
    capabilities: frozenset[str]
    base: Vec3
    reach: float
    speed: float
    acceleration: float
    home: Vec3
    tool: Tool
    cameras: tuple[str, ...] = ()


@dataclass(frozen=True)
class Cell:
    name: str
    arms: Mapping[str, Arm]
    bins: Mapping[str, Vec3]
    cameras: Mapping[str, str]  # camera name -> kind
    margin: float
    max_speed: float | None
    holder: Vec3
    source: str = ""

    def arms_with(self, capability: str) -> list[Arm]:
        return [arm for arm in self.arms.values() if capability in arm.capabilities]

    @property
    def capabilities(self) -> frozenset[str]:
        return frozenset().union(*(arm.capabilities for arm in self.arms.values()))


def bundled_cells_root() -> Path:
    return Path(str(resources.files("device_packs"))) / "cells"


def locate_cell(path_or_name: str | Path) -> Path:
    candidate = Path(path_or_name)
    if candidate.is_file():
        return candidate
    bundled = bundled_cells_root() / f"{path_or_name}.yaml"
    if bundled.is_file():
        return bundled
    names = sorted(p.stem for p in bundled_cells_root().glob("*.yaml"))
    raise UsageError(f"no such cell file or bundled cell '{path_or_name}'"
                     f"{did_you_mean(str(path_or_name), names)} (bundled cells: {', '.join(names)})")


def _cell_problems(document: Document) -> list[Problem]:
    """Meaning problems of a cell document whose version and shape are right."""
    problems: list[Problem] = []
    data = document.data
    cameras = data.get("cameras", {})
    for name, arm in data["arms"].items():
        for i, camera in enumerate(arm.get("cameras", ())):
            if camera not in cameras:
                problems.append(document.problem(("arms", name, "cameras", i), f"undeclared camera "
                                                 f"'{camera}'{did_you_mean(camera, cameras)}"))
    return problems


def load_cell(path_or_name: str | Path = DEFAULT_CELL, *, display_name: str | None = None) -> Cell:
    """A validated cell file (by path, or the name of a bundled cell)."""
    file = locate_cell(path_or_name)
    document = load_checked(file, CELL, display_name=display_name or display_path(file))
    problems = _cell_problems(document)
    if problems:
        raise InvalidInputError(problems)
    data = document.data
    arms = {}
    for name, raw in data["arms"].items():
        tool = raw["tool"]
        arms[name] = Arm(name, raw["model"], frozenset(raw["capabilities"]), tuple(raw["base"]),  # type: ignore[arg-type]
                         raw["reach"], raw["speed"], raw["acceleration"], tuple(raw["home"]),  # type: ignore[arg-type]
                         Tool(tool["name"], tool["radius"], tool["length"], tool.get("rpm")),
                         tuple(raw.get("cameras", ())))
    return Cell(
        name=data["name"],
        arms=frozen_map(arms),
        bins=frozen_map({k: tuple(v["position"]) for k, v in data["bins"].items()}),
        cameras=frozen_map({k: v["kind"] for k, v in data.get("cameras", {}).items()}),
        margin=data["safety"]["margin"],
        max_speed=data["safety"].get("max_speed"),
        holder=tuple(data.get("device_holder", {}).get("position", (0.0, 0.0, 0.0))),  # type: ignore[arg-type]
        source=document.file,
    )


def check_pack_against_cell(pack: Pack, cell: Cell) -> list[tuple[JsonPath, str]]:
    """What the pack asks of a cell that this cell cannot give, located in the pack (empty: they fit)."""
    found: list[tuple[JsonPath, str]] = []
    arms = ", ".join(f"{a.name} [{', '.join(sorted(a.capabilities))}]" for a in cell.arms.values())
    for template in pack.templates.values():
        path: JsonPath = ("templates", template.name)
        if not cell.arms_with(template.capability):
            found.append(((*path, "capability"), f"template '{template.name}' needs capability "
                          f"'{template.capability}', which no arm of cell '{cell.name}' has (arms: {arms})"))
        if template.hold:
            holders = {a.name for a in cell.arms_with(template.hold.capability)}
            operators = {a.name for a in cell.arms_with(template.capability)}
            if not any(h != o for h in holders for o in operators):
                found.append(((*path, "hold"), f"template '{template.name}' needs a second arm with "
                              f"'{template.hold.capability}' to hold while another operates; cell "
                              f"'{cell.name}' has none (arms: {arms})"))
        for i, step in enumerate(template.steps):
            camera = step.params.get("camera")
            if camera and not any(camera in a.cameras for a in cell.arms_with(template.capability)):
                found.append(((*path, "steps", i, "camera"), f"template '{template.name}' uses camera "
                              f"'{camera}', which no arm with '{template.capability}' carries in cell "
                              f"'{cell.name}'"))
    for name in pack.bins:
        if name not in cell.bins:
            found.append((("bins", name), f"bin '{name}' has no pose in cell '{cell.name}'"
                          f"{did_you_mean(name, cell.bins)}"))
    return found
