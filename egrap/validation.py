"""What ``egrap validate`` checks: the pack, its fit to a cell, its scenes and rule tests."""
from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path

from engine.cell.loader import check_pack_against_cell, load_cell, locate_cell
from engine.cell.model import Cell
from engine.errors import InvalidInputError, Problem, UsageError
from engine.pack.documents import CELL, load_checked
from engine.pack.loader import PACK_FILE, validate_pack_file
from engine.pack.model import Pack
from engine.pack.yaml_source import JsonPath, display_path
from engine.scene.loader import load_scene
from engine.scheduling.cell_fit import cell_misfits
from engine.validation.folder_check import SCENES_DIR, check_pack_folder

FileResult = tuple[str, tuple[Problem, ...], str]


def validate_target(file: Path, primitives: Iterable[str], cell: str | None) -> list[FileResult]:
    """(file, problems, summary) for the pack file and, for a pack folder, each scene and test file."""
    report = validate_pack_file(file, primitives)
    shown = display_path(file)
    if report.pack is None:
        return [(shown, report.problems, "")]
    pack = report.pack
    layers = len(pack.layers)
    what = (f"pack '{pack.name}': {len(pack.labels)} labels, {len(pack.rules)} rules, "
            f"{len(pack.templates)} templates, {layers} layer{'s' * (layers != 1)}")
    problems = report.problems + tuple(report.document.problem(path, message, key=key)  # type: ignore[union-attr]
                                       for path, message, key in check_pack_detector(pack))
    results = []
    if cell is not None:
        cell_file = locate_cell(cell)
        try:
            the_cell = load_cell(cell_file, display_name=display_path(cell_file))
        except InvalidInputError as exc:
            results.append((display_path(cell_file), exc.problems, ""))
        else:
            problems += tuple(report.document.problem(path, message)  # type: ignore[union-attr]
                              for path, message in check_pack_against_cell(pack, the_cell))
            what += f", checked against cell '{the_cell.name}'"
            pack_dir = file.parent if file.name == PACK_FILE else None
            results.append(check_cell_for_pack(pack, the_cell, cell_file, pack_dir))
    results.insert(0, (shown, problems, what))
    if file.name == PACK_FILE:
        results += check_pack_folder(pack, file.parent, display_path)
    return results


def check_cell_for_pack(pack: Pack, cell: Cell, cell_file: Path, pack_dir: Path | None) -> FileResult:
    """(cell file, problems, summary): the cell's bins, homes, margin and arms that leave some
    action of ``pack`` unreachable or always blocked (``engine.scheduling.cell_fit``), tried at the
    device holder and at every part of the scenes in ``pack_dir`` (None: the holder alone)."""
    parts = []
    for scene_file in sorted((pack_dir / SCENES_DIR).glob("*.yaml")) if pack_dir else ():
        try:
            scene = load_scene(scene_file, pack)
        except InvalidInputError:
            continue  # the folder check reports it
        parts += [(f"scene {scene_file.stem}", part) for part in scene.instances]
    document = load_checked(cell_file, CELL, display_name=display_path(cell_file))
    problems = tuple(document.problem(path, message, severity=severity)
                     for path, message, severity in cell_misfits(pack, cell, parts))
    arms = len(cell.arms)
    return (display_path(cell_file), problems, f"cell '{cell.name}': {arms} arm{'s' * (arms != 1)}, "
            f"{len(cell.bins)} bins, margin {cell.margin:g} m, tried at the holder and {len(parts)} scene parts")


def check_pack_detector(pack: Pack) -> list[tuple[JsonPath, str, bool]]:
    """(path, message, at the key) for what is wrong with the pack's ``detector``: a back-end no
    registry here has, or an option (weights, labels) that its back-end does not take. A back-end
    that is registered but cannot be imported here (torch missing) is left to the run to refuse."""
    named = pack.detector
    if named is None:
        return []
    from egrap.perception.registry import load_detector_registry  # numpy: only for a pack that names one

    registry = load_detector_registry()
    given = {"weights": named.weights, "labels": named.labels}
    if named.backend in registry.entries and not any(given.values()):
        return []  # a known back-end and no options: nothing to import it for (torch is slow to load)
    try:
        accepted = registry.get(named.backend).options
    except UsageError as exc:  # no such back-end, or one that cannot be imported here
        return [] if named.backend in registry.entries else [(("detector", "backend"), str(exc), False)]
    takes = f"its options: {', '.join(accepted)}" if accepted else "it takes none"
    return [(("detector", option), f"detector '{named.backend}' takes no {option} ({takes})", True)
            for option, value in given.items() if value and option not in accepted]
