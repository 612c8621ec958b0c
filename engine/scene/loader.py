"""Scene files: part instances read from a document and checked against the pack (offline plans, pack tests)."""
from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

from engine.errors import InvalidInputError, Problem
from engine.geometry import IDENTITY
from engine.pack.documents import SCENE, load_checked, parse_checked
from engine.pack.model import Pack
from engine.pack.yaml_source import Document, JsonPath
from engine.scene.model import PartInstance, Scene, quaternion_fault, unit_quaternion
from engine.scene.sequences import sequence_problems
from engine.scene.shape_check import shape_fault
from engine.scene.sides import side_problem
from engine.suggest import did_you_mean


def instances_from_data(document: Document, pack: Pack, base: JsonPath = ("instances",),
                        known_ids: Iterable[str] = ()) -> tuple[tuple[PartInstance, ...], list[Problem]]:
    """Instances from a shape-checked list of raw instances; problems for labels, ids, orientations
    and footprints that a rule tests (a missing one is filled from the label's ``default_extent``), and
    the order the pack's sequence rules ask of them (``engine.scene.sequences``).

    ``document``: the file read, which locates the problems; ``pack``: the pack whose labels and rules
    the instances are checked against; ``base``: where the list is in the document (a pack test's
    ``add`` as well as a scene's ``instances``); ``known_ids``: ids the scene has already, which an
    instance may not take again (and a numbered default id skips)."""
    problems: list[Problem] = []
    instances = []
    located: list[tuple[JsonPath, PartInstance]] = []
    seen = set(known_ids)
    counters: dict[str, int] = {}
    raw_list = document.data
    for part in base:
        raw_list = raw_list[part]
    for i, raw in enumerate(raw_list):
        path = (*base, i)
        label = pack.label_for(raw["label"])  # a label, or a detector class the pack maps to one
        if label is None:
            names = [*pack.labels, *pack.detector_classes]
            problems.append(document.problem((*path, "label"), f"label '{raw['label']}' is not declared by "
                                             f"pack '{pack.name}'{did_you_mean(raw['label'], names)}"))
            continue
        if "id" in raw:
            part_id = raw["id"]
        else:
            counters[label] = counters.get(label, 0) + 1
            part_id = f"{label}#{counters[label]}"
            while part_id in seen:
                counters[label] += 1
                part_id = f"{label}#{counters[label]}"
        if part_id in seen:
            problems.append(document.problem((*path, "id"), f"id '{part_id}' is used twice"))
            continue
        seen.add(part_id)
        orientation = raw.get("orientation", IDENTITY)
        if unit_quaternion(orientation) is None:
            problems.append(document.problem((*path, "orientation"), quaternion_fault(orientation)))
            continue
        footprint = raw.get("footprint")
        default = pack.labels[label].default_extent
        extent = footprint.get("extent") if footprint else default
        instance = PartInstance.make(part_id, label, raw["position"], extent,
                                     polygon=footprint.get("polygon") if footprint else None,
                                     orientation=orientation, confidence=raw.get("confidence", 1.0),
                                     sequence=raw.get("sequence"))
        fault = shape_fault(pack, instance, given=footprint is not None or default is not None)
        if fault:
            problems.append(document.problem((*path, "footprint") if footprint else path, fault))
            continue
        unnumbered = sequence_fault(pack, instance)
        if unnumbered:
            problems.append(document.problem(path, unnumbered))
            continue
        instances.append(instance)
        located.append((path, instance))
    problems.extend(sequence_problems(document, pack, located))
    return tuple(instances), problems


def sequence_fault(pack: Pack, part: PartInstance) -> str | None:
    """Why ``part`` cannot be put in the order a 'sequence' rule by scene number asks for."""
    if part.sequence is not None:
        return None
    rules = [r.name for r in pack.ordering_rules if r.relation.type == "sequence" and r.relation.by == "sequence"
             and r.before.matches(pack.labels[part.label])]
    if not rules:
        return None
    return (f"part '{part.id}' ({part.label}) has no 'sequence' number, but rule '{rules[0]}' orders "
            f"{part.label} parts by it; give each one its number (sequence: 1, 2, ...)")


def scene_from_document(document: Document, pack: Pack) -> Scene:
    """Validate a version- and shape-checked scene document (labels, ids, shapes and side)
    and build the Scene."""
    data: dict[str, Any] = document.data
    instances, problems = instances_from_data(document, pack)
    side = data.get("side")
    wrong_side = None if side is None else side_problem(pack, side)
    if wrong_side:
        problems.append(document.problem(("side",), wrong_side))
    if problems:
        raise InvalidInputError(problems)
    return Scene(instances, side, tuple(data.get("start", (0.0, 0.0, 0.0))), document.file)


def load_scene(path: Path | str, pack: Pack, *, display_name: str | None = None) -> Scene:
    """A scene file, validated against the schema and the pack."""
    return scene_from_document(load_checked(path, SCENE, display_name=display_name), pack)


def parse_scene(text: str, pack: Pack, name: str = "<scene>") -> Scene:
    """A scene given as text, validated like :func:`load_scene`."""
    return scene_from_document(parse_checked(text, name, SCENE), pack)
