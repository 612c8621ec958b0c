"""Find a device pack, validate it in two layers (shape, then meaning) and freeze it."""
from __future__ import annotations

import os
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from engine.errors import InvalidInputError, Problem, UsageError
from engine.pack.checks import TemplateInheritance, check_meaning
from engine.pack.documents import PACK, has_supported_version, read_document
from engine.pack.hazard_reach import impossible_chains
from engine.pack.model import (
    Count,
    ExpectedCount,
    Fallback,
    Forbid,
    Hazard,
    Hold,
    HoldMotion,
    Label,
    Layer,
    Pack,
    PackDetector,
    Relation,
    Reorientation,
    RetryPolicy,
    Rule,
    Selector,
    Step,
    Template,
    Window,
    deep_freeze,
    frozen_map,
)
from engine.pack.primitives import CORE_PRIMITIVES
from engine.pack.yaml_source import Document, display_path
from engine.suggest import did_you_mean

PACK_FILE = "pack.yaml"
PACK_PATH_ENV = "EGRAP_PACK_PATH"


def bundled_packs_root() -> Path:
    """Folder of the packs shipped with eGRAP (works from a wheel as well as a checkout)."""
    return Path(str(resources.files("device_packs")))


def pack_search_path() -> list[Path]:
    """Folders searched for packs by name: ``$EGRAP_PACK_PATH`` entries, then the bundled ones."""
    extra = [Path(p) for p in os.environ.get(PACK_PATH_ENV, "").split(os.pathsep) if p]
    return [*extra, bundled_packs_root()]


def available_packs() -> list[str]:
    return sorted({d.name for root in pack_search_path() if root.is_dir()
                   for d in root.iterdir() if (d / PACK_FILE).is_file()})


def locate_pack(path_or_name: str | Path) -> Path:
    """The pack.yaml for a path (folder or file) or a pack name; UsageError if neither exists."""
    candidate = Path(path_or_name)
    if candidate.is_dir() and (candidate / PACK_FILE).is_file():
        return candidate / PACK_FILE
    if candidate.is_file():
        return candidate
    if candidate.is_dir():
        raise UsageError(f"{candidate} is a folder without a {PACK_FILE}")
    for root in pack_search_path():
        if (root / str(path_or_name) / PACK_FILE).is_file():
            return root / str(path_or_name) / PACK_FILE
    names = available_packs()
    raise UsageError(f"no such path or pack '{path_or_name}'{did_you_mean(str(path_or_name), names)} "
                     f"(packs found: {', '.join(names) or 'none'})")


@dataclass(frozen=True)
class PackReport:
    """Outcome of validating one pack file: every problem, and the pack if it is valid."""

    file: Path
    problems: tuple[Problem, ...]
    pack: Pack | None
    document: Document | None = None

    @property
    def errors(self) -> tuple[Problem, ...]:
        return tuple(p for p in self.problems if p.severity == "error")


def validate_pack_file(file: Path, known_primitives: Iterable[str] = CORE_PRIMITIVES) -> PackReport:
    """Shape then meaning; a pack only comes back when there are no errors."""
    try:
        document, problems = read_document(file, PACK, display_name=display_path(file))
    except InvalidInputError as exc:
        return PackReport(file, exc.problems, None)
    if not has_supported_version(document, PACK):
        return PackReport(file, tuple(problems), None, document)
    problems += check_meaning(document, known_primitives, reach=not problems)
    problems.sort(key=lambda p: (p.line, p.col))
    if any(p.severity == "error" for p in problems):
        return PackReport(file, tuple(problems), None, document)
    pack = build_pack(document)
    impossible = impossible_chains(pack, document)
    if impossible:
        return PackReport(file, tuple(sorted([*problems, *impossible], key=lambda p: (p.line, p.col))), None, document)
    return PackReport(file, tuple(problems), pack, document)


def load_pack(path_or_name: str | Path, known_primitives: Iterable[str] = CORE_PRIMITIVES) -> Pack:
    """A valid, frozen Pack, or InvalidInputError with every problem. A pack file read before and
    unchanged since (the same size and modification time, seen from the same folder: its messages
    name it as seen from there) is not read again."""
    file, primitives = locate_pack(path_or_name), tuple(known_primitives)
    stat = file.stat()
    key = (str(file.resolve()), stat.st_size, stat.st_mtime_ns, frozenset(primitives), os.getcwd())
    pack = _LOADED.get(key)
    if pack is None:
        report = validate_pack_file(file, primitives)
        if report.pack is None:
            raise InvalidInputError(report.errors)
        pack = _LOADED[key] = report.pack
        while len(_LOADED) > _KEPT:  # the oldest read first: a long run of generated packs stays bounded
            del _LOADED[next(iter(_LOADED))]
    return pack


_KEPT = 32
_LOADED: dict[tuple[str, int, int, frozenset[str], str], Pack] = {}  # the valid packs read last (frozen: shared)


def _names(value: Any) -> frozenset[str]:
    if value is None:
        return frozenset()
    return frozenset([value] if isinstance(value, str) else value)


def _selector(raw: dict[str, Any]) -> Selector:
    excluded = raw.get("except")
    return Selector(_names(raw.get("label")), _names(raw.get("category")), _names(raw.get("layer")),
                    None if excluded is None else _selector(excluded))


def _vec3(raw: Any) -> tuple[float, float, float]:
    return (float(raw[0]), float(raw[1]), float(raw[2]))


def _extent(raw: Any) -> tuple[float, float] | None:
    return None if raw is None else (float(raw[0]), float(raw[1]))


def _template(name: str, raw: dict[str, Any], fallbacks: Sequence[Mapping[str, Any]]) -> Template:
    """The template ``raw`` (its keys after ``extends``) with its own ``fallbacks`` (never inherited)."""
    retry = raw.get("retry", {})
    hold, within = raw.get("hold"), raw.get("within")
    return Template(
        name=name,
        capability=raw["capability"],
        steps=tuple(Step(s["primitive"], deep_freeze({k: v for k, v in s.items() if k != "primitive"}))
                    for s in raw["steps"]),
        retry=RetryPolicy(retry.get("tries", 1), frozenset(retry.get("on", ())),
                          tuple(_vec3(o) for o in retry.get("offsets", ()))),
        hold=_hold(hold) if hold else None,
        description=raw.get("description", ""),
        tool=raw.get("tool"),
        within=Window(within["after"], float(within["seconds"])) if within else None,
        fallbacks=_fallbacks(fallbacks),
    )


def _hold(raw: Mapping[str, Any]) -> Hold:
    """A template's ``hold``: its capability and offset, and (format 3) its tool and motion."""
    motion = raw.get("motion")
    return Hold(raw["capability"], _vec3(raw.get("offset", (0, 0, 0))), raw.get("tool"),
                None if motion is None else HoldMotion(float(motion["lift_edge_mm"]),
                                                       None if "force_n" not in motion else float(motion["force_n"])))


def _fallbacks(raw: Sequence[Mapping[str, Any]]) -> tuple[Fallback, ...]:
    return tuple(Fallback(frozenset(f["on"]), f["use"]) for f in raw)


def _count(raw: int | Mapping[str, int]) -> Count:
    return Count(raw, raw) if isinstance(raw, int) else Count(raw["min"], raw["max"])


def _expected_count(raw: int | Mapping[str, Any] | None) -> ExpectedCount | None:
    """A label's ``expected_count``: a count, a ``{min, max}`` range, or counts ``by_device`` beside them."""
    if raw is None:
        return None
    if isinstance(raw, int) or "by_device" not in raw:
        return ExpectedCount(_count(raw))
    default = _count(raw) if "min" in raw else None
    return ExpectedCount(default, frozen_map({device: _count(c) for device, c in raw["by_device"].items()}))


def _relation(raw: dict[str, Any]) -> Relation:
    numbers = ("margin", "max_distance", "min_overlap", "min_height")
    return Relation(raw["type"], **{f: float(raw[f]) for f in numbers if f in raw}, by=raw.get("by", ""))


def _hazard(raw: dict[str, Any]) -> Hazard:
    forbid = raw["forbid"]
    return Hazard(raw["name"], _selector(raw["part"]),
                  Forbid(_names(forbid.get("primitives")), _names(forbid.get("tools")),
                         None if "max_force" not in forbid else float(forbid["max_force"]),
                         bool(forbid.get("contact", False))),
                  float(raw.get("within", 0.0)), _selector(raw["until"]) if "until" in raw else None,
                  raw.get("description", ""))


def build_pack(document: Document) -> Pack:
    """Freeze a document that passed both validation layers."""
    data = document.data
    inheritance = TemplateInheritance(data["templates"])
    return Pack(
        name=data["name"],
        version=data["egrap_pack"],
        title=data.get("title", data["name"]),
        description=data.get("description", ""),
        categories=frozen_map(data["categories"]),
        bins=frozen_map(data["bins"]),
        layers=tuple(Layer(layer["name"], layer["side"], layer.get("title", "")) for layer in data["layers"]),
        reorientations=tuple(Reorientation(r["from"], r["to"], r["template"])
                             for r in data.get("reorientations", ())),
        labels=frozen_map({n: Label(n, raw["category"], raw["priority"], raw["layer"], tuple(raw["actions"]),
                                    raw.get("description", ""), _extent(raw.get("default_extent")),
                                    _expected_count(raw.get("expected_count")),
                                    frozen_map({t: _fallbacks(f) for t, f in raw.get("fallbacks", {}).items()}))
                           for n, raw in data["labels"].items()}),
        rules=tuple(Rule(r["name"], r["kind"], _selector(r["before"]), _selector(r["after"]),
                         _relation(r["relation"]), r.get("description", "")) for r in data["rules"]),
        tie_breaks=tuple(data["tie_breaks"]),
        templates=frozen_map({n: _template(n, inheritance.resolved(n), raw.get("fallbacks", ()))
                              for n, raw in data["templates"].items()}),
        source=document.file,
        detector_classes=frozen_map(data.get("detector_classes", {})),
        cell=data.get("cell"),
        detector=_detector(data.get("detector"), Path(document.file).parent),
        hazards=tuple(_hazard(raw) for raw in data.get("hazards", ())),
    )


def _detector(data: Mapping[str, Any] | None, folder: Path) -> PackDetector | None:
    """The pack's ``detector``, its weights' path resolved against the pack's folder."""
    if data is None:
        return None
    weights = data.get("weights")
    return PackDetector(data["backend"], str((folder / weights).resolve()) if weights is not None else None,
                        tuple(data.get("labels", ())))
