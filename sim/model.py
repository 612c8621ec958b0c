"""Device models as frozen objects: the validated model file turned into geometry the world builds.

Every part gets its bounding box in the device frame (origin at the centre of the
bottom face, z up with the first side up). A screw's head sits on its host's face
on the screw's side: the top face for parts of the pack's first side, the bottom
face for the other side.
"""
from __future__ import annotations

import random
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from engine.errors import UsageError
from engine.geometry import Vec3
from engine.pack.loader import locate_pack
from engine.pack.model import Pack, frozen_map
from engine.pack.yaml_source import display_path
from engine.scene.sides import sides_in_order
from engine.suggest import did_you_mean
from engine.validation.device_model_check import (
    MODELS_DIR,
    load_device_model_document,
    model_files,
)
from sim.adhesive import Adhesive

Vec2 = tuple[float, float]


@dataclass(frozen=True, slots=True)
class ScrewVariant:
    name: str
    head_diameter: float
    head_height: float
    shank_length: float
    thread_pitch: float
    capture_tolerance: float
    drive: str = "torx_t8"

    @property
    def turns(self) -> float:
        """Turns to back the thread out of its full engaged length."""
        return self.shank_length / self.thread_pitch


@dataclass(frozen=True, slots=True)
class SuctionRegion:
    face: str  # "top" or "bottom" of the part, in the device frame
    center: Vec2  # relative to the part's centre
    size: Vec2

    def holds_cup(self, point: Vec2, cup_radius: float) -> bool:
        """The whole cup (a disc at ``point``, part-relative) lies on this region."""
        return all(abs(point[i] - self.center[i]) + cup_radius <= self.size[i] / 2 for i in range(2))


@dataclass(frozen=True, slots=True)
class Hub:
    at: Vec2
    diameter: float
    top: float


@dataclass(frozen=True, slots=True)
class Connector:
    kind: str          # board_to_board, zif, coax or wire_to_board
    mates_with: str    # the part its socket is on
    mated: bool = True


@dataclass(frozen=True, slots=True)
class ModelPart:
    id: str
    label: str
    side: str            # the pack side the part is removed from
    outward: int         # +1: faces the device's top (first side), -1: its bottom
    shape: str           # "screw", "box", "disc" or "tray"
    center: Vec3         # bounding-box centre, device frame
    size: Vec3           # bounding box
    host: str | None
    material: str
    variant: ScrewVariant | None = None
    threads_into: str | None = None
    wall: float = 0.0
    floor: tuple[float, float] | None = None
    hub: Hub | None = None
    suction: tuple[SuctionRegion, ...] = ()
    captive: bool = False              # a screw that stays in its host once loosened
    connector: Connector | None = None
    sequence: int | None = None        # its number in a documented order
    adhesive: Adhesive | None = None   # glue under the part (it resists removal until released)

    @property
    def is_screw(self) -> bool:
        return self.variant is not None

    def tray_floor(self) -> tuple[float, float]:
        """A tray's floor: device-frame z of its bottom and top; UsageError for a part without one."""
        if self.floor is None:
            raise UsageError(f"part '{self.id}' (shape '{self.shape}') has no floor: only a tray has one")
        return self.floor

    @property
    def outer_z(self) -> float:
        """Device-frame z of the part's face on its own side (a screw's head top)."""
        return self.center[2] + self.outward * self.size[2] / 2


@dataclass(frozen=True)
class DeviceModel:
    name: str
    title: str
    pack: str
    size: Vec3
    parts: Mapping[str, ModelPart]
    sides: tuple[str, str]  # (first side: up as mounted, the other side)
    source: str = ""

    @property
    def root(self) -> str:
        return next(p.id for p in self.parts.values() if p.host is None)

    def screws(self) -> list[ModelPart]:
        return [p for p in self.parts.values() if p.is_screw]

    def children(self, part_id: str) -> list[str]:
        return [p.id for p in self.parts.values() if p.host == part_id]

    def glued(self) -> dict[str, Adhesive]:
        """Every glued part with its adhesive."""
        return {p.id: p.adhesive for p in self.parts.values() if p.adhesive is not None}

    def held_by(self, part_id: str) -> tuple[str, ...]:
        """The parts that ``part_id`` (a screw or a mated connector) holds together while it is
        fastened: its host and what it threads into or mates with, never the chassis (it sits in the
        holder); () for a part that fastens nothing."""
        part = self.parts[part_id]
        if part.is_screw:
            joined = (part.host, part.threads_into)
        elif part.connector is not None and part.connector.mated:
            joined = (part.host, part.connector.mates_with)
        else:
            return ()
        return tuple(dict.fromkeys(p for p in joined if p is not None and p != self.root))


_DEFAULT_MATERIAL = {"screw": "stainless_steel"}


def pack_folder(pack: Pack) -> Path:
    """The folder the pack was loaded from (its models lie beside it), else the one its name finds."""
    source = Path(pack.source) if pack.source else None
    return source.parent if source is not None and source.is_file() else locate_pack(pack.name).parent


def available_models(pack: Pack) -> list[str]:
    """The names of the device models in the pack's ``models/`` folder."""
    return [f.stem for f in model_files(pack_folder(pack))]


def is_model_path(device: str) -> bool:
    """Whether ``--device`` names a model file (a path) rather than one of the pack's models."""
    return device.endswith((".yaml", ".yml")) or "/" in device


def draw_model(pack: Pack, seed: int) -> str:
    """The pack's device model a run with ``seed`` takes when none is named: drawn by the seed from the
    pack's models in name order; UsageError for a pack with none."""
    models = sorted(available_models(pack))
    if not models:
        raise UsageError(f"pack '{pack.name}' has no device models (its {MODELS_DIR}/ folder holds no *.yaml) "
                         f"to take apart in simulation; docs/device-models.md says how to write one")
    return random.Random(seed).choice(models)


def locate_model(path_or_name: str | Path, pack: Pack) -> Path:
    """A model file by path, or by name among the ``models/`` beside the pack."""
    candidate = Path(path_or_name)
    if candidate.is_file():
        return candidate
    if is_model_path(str(path_or_name)):
        raise UsageError(f"--device {path_or_name}: no such device model file")
    bundled = pack_folder(pack) / MODELS_DIR / f"{path_or_name}.yaml"
    if bundled.is_file():
        return bundled
    names = available_models(pack)
    raise UsageError(f"no device model file or model '{path_or_name}' for pack '{pack.name}'"
                     f"{did_you_mean(str(path_or_name), names)} (models: {', '.join(names) or 'none'})")


def load_device_model(path_or_name: str | Path, pack: Pack) -> DeviceModel:
    """A validated device model of ``pack``, by path or by name (``seagate``)."""
    file = locate_model(path_or_name, pack)
    document = load_device_model_document(file, pack, display_name=display_path(file))
    return build_device_model(document.data, pack, document.file)


def build_device_model(data: Mapping[str, Any], pack: Pack, source: str = "") -> DeviceModel:
    """Geometry from an already validated model document's data."""
    sides = sides_in_order(pack)
    if len(sides) != 2:
        raise UsageError(f"the simulator turns a device over once: it needs a pack with two sides, pack "
                         f"'{pack.name}' has {len(sides)} ({', '.join(sides)})")
    variants = {name: ScrewVariant(name, v["head_diameter"], v["head_height"], v["shank_length"],
                                   v["thread_pitch"], v["capture_tolerance"], v["drive"])
                for name, v in data["screw_variants"].items()}
    raw_parts: dict[str, Any] = data["parts"]
    parts: dict[str, ModelPart] = {}
    for part_id, raw in raw_parts.items():  # solids first: screws sit on them
        if "variant" not in raw:
            parts[part_id] = _solid(part_id, raw, pack, sides)
    root = next(p for p, raw in raw_parts.items() if "host" not in raw)
    for part_id, raw in raw_parts.items():
        if "variant" in raw:
            parts[part_id] = _screw(part_id, raw, pack, sides, variants[raw["variant"]], parts, root)
    ordered = {p: parts[p] for p in raw_parts}
    return DeviceModel(data["name"], data.get("title", data["name"]), data["pack"], tuple(data["size"]),
                       frozen_map(ordered), (sides[0], sides[1]), source)


def _outward(label: str, pack: Pack, sides: list[str]) -> int:
    return 1 if pack.side_of(label) == sides[0] else -1


def _solid(part_id: str, raw: Mapping[str, Any], pack: Pack, sides: list[str]) -> ModelPart:
    hub, connector = raw.get("hub"), raw.get("connector")
    return ModelPart(
        part_id, raw["label"], pack.side_of(raw["label"]), _outward(raw["label"], pack, sides), raw["shape"],
        tuple(raw["center"]), tuple(raw["size"]), raw.get("host"), raw.get("material", "aluminium"),
        wall=raw.get("wall", 0.0), floor=tuple(raw["floor"]) if "floor" in raw else None,
        hub=Hub(tuple(hub["at"]), hub["diameter"], hub["top"]) if hub else None,
        suction=tuple(SuctionRegion(r["face"], tuple(r["center"]), tuple(r["size"]))
                      for r in raw.get("suction", ())),
        connector=Connector(connector["kind"], connector["mates_with"], connector.get("mated", True))
        if connector else None, sequence=raw.get("sequence"), adhesive=_adhesive(raw.get("adhesive")))


def _adhesive(raw: Mapping[str, Any] | None) -> Adhesive | None:
    if raw is None:
        return None
    return Adhesive(float(raw["strength_n"]), float(raw["softens_at_c"]), float(raw["soft_for_s"]),
                    float(raw.get("heat_s", 0.0)), bool(raw.get("pull_tabs", False)))


def _screw(part_id: str, raw: Mapping[str, Any], pack: Pack, sides: list[str], variant: ScrewVariant,
           solids: Mapping[str, ModelPart], root: str) -> ModelPart:
    host = solids[raw["host"]]
    outward = _outward(raw["label"], pack, sides)
    face = host.center[2] + outward * host.size[2] / 2
    z = face + outward * variant.head_height / 2
    d = variant.head_diameter
    return ModelPart(part_id, raw["label"], pack.side_of(raw["label"]), outward, "screw",
                     (raw["at"][0], raw["at"][1], z), (d, d, variant.head_height), raw["host"],
                     raw.get("material", _DEFAULT_MATERIAL["screw"]), variant=variant,
                     threads_into=raw.get("threads_into", root), captive=bool(raw.get("captive", False)),
                     sequence=raw.get("sequence"))
