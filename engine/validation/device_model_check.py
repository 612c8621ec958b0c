"""Validation of device models (``<pack>/models/*.yaml``) against their schema and their pack.

A device model is one product variant's geometry, the simulator's ground truth.
The engine only checks it here (shape, then meaning: labels declared by the
pack, hosts, threads and mates that exist, hosts that form one tree, screws on
their host, parts inside the device); building a world from it is ``sim/``'s job.
"""
from __future__ import annotations

from pathlib import Path
from typing import Any

from engine.errors import InvalidInputError, Problem
from engine.pack.documents import DEVICE_MODEL, check_document, read_document
from engine.pack.model import Pack
from engine.pack.yaml_source import Document
from engine.scene.sides import sides_in_order
from engine.suggest import did_you_mean

MODELS_DIR = "models"
_TOLERANCE = 1e-9  # metres: rounding slack for containment checks


def check_device_model(document: Document, pack: Pack) -> list[Problem]:
    """Every problem of a device model document: version, shape, then meaning against ``pack``."""
    problems = check_document(document, DEVICE_MODEL)
    return problems or _ModelMeaning(document, pack).run()


def load_device_model_document(file: Path | str, pack: Pack, *, display_name: str | None = None) -> Document:
    """A device model file, validated against the schema and ``pack``; raises with every problem."""
    document, problems = read_document(file, DEVICE_MODEL, display_name=display_name)
    problems = problems or _ModelMeaning(document, pack).run()
    if problems:
        raise InvalidInputError(problems)
    return document


def model_files(pack_dir: Path) -> list[Path]:
    return sorted((pack_dir / MODELS_DIR).glob("*.yaml"))


def _inside(center: list[float], half: list[float], point: list[float], grow: float = 0.0) -> bool:
    return all(abs(p - c) <= h + grow + _TOLERANCE for p, c, h in zip(point, center, half, strict=True))


class _ModelMeaning:
    """The checks a schema cannot express, each problem located in the model file."""

    def __init__(self, document: Document, pack: Pack):
        self.document, self.pack = document, pack
        self.data: dict[str, Any] = document.data
        self.parts: dict[str, dict[str, Any]] = self.data["parts"]
        self.problems: list[Problem] = []

    def error(self, path: tuple[str | int, ...], message: str) -> None:
        self.problems.append(self.document.problem(path, message))

    def run(self) -> list[Problem]:
        if self.data["pack"] != self.pack.name:
            self.error(("pack",), f"model is for pack '{self.data['pack']}' but is checked against pack "
                                  f"'{self.pack.name}'")
        for part_id, part in self.parts.items():
            self.check_label(part_id, part)
            self.check_references(part_id, part)
            self.check_side(part_id, part)
            if "variant" in part:
                self.check_screw_seat(part_id, part)
            else:
                self.check_solid(part_id, part)
        self.check_tree()
        return sorted(self.problems, key=lambda p: (p.line, p.col, p.message))

    def check_label(self, part_id: str, part: dict[str, Any]) -> None:
        label = part["label"]
        if label not in self.pack.labels:
            self.error(("parts", part_id, "label"), f"label '{label}' is not declared by pack "
                                                    f"'{self.pack.name}'{did_you_mean(label, self.pack.labels)}")

    def check_side(self, part_id: str, part: dict[str, Any]) -> None:
        """A part comes off from its label's side: a part mounted on another (not the chassis) is of its
        host's side, and a solid's suction regions include one on the face of its side."""
        label, host_id = part["label"], part.get("host")
        sides = sides_in_order(self.pack)
        if label not in self.pack.labels or host_id not in self.parts or len(sides) != 2:
            return  # no side to compare (reported elsewhere, or the chassis, or a one-sided pack)
        side, host = self.pack.side_of(label), self.parts[host_id]
        path = ("parts", part_id, "label")
        if "host" in host and host["label"] in self.pack.labels and self.pack.side_of(host["label"]) != side:
            self.error(path, f"part '{part_id}' is labelled '{label}', a label of side '{side}', but its host "
                             f"'{host_id}' ('{host['label']}') is of side '{self.pack.side_of(host['label'])}'; a "
                             f"part is mounted on its host from its own side: give it a label of that side")
            return
        face = "top" if side == sides[0] else "bottom"
        faces = sorted({region["face"] for region in part.get("suction", ())})
        if faces and face not in faces:
            self.error(path, f"part '{part_id}' is labelled '{label}', a label of side '{side}', whose parts are "
                             f"picked from the device's {face} face, but its suction faces only {faces[0]}; "
                             f"give it a label of the other side or a suction region on its {face} face")

    def check_references(self, part_id: str, part: dict[str, Any]) -> None:
        connector = part.get("connector", {})
        for path, name in ((("host",), part.get("host")), (("threads_into",), part.get("threads_into")),
                           (("connector", "mates_with"), connector.get("mates_with"))):
            key = path[-1]
            if name is None:
                continue
            if name not in self.parts:
                self.error(("parts", part_id, *path), f"{key} '{name}' is not a part of this model"
                                                      f"{did_you_mean(name, self.parts)}")
            elif name == part_id:
                self.error(("parts", part_id, *path), f"part '{part_id}' cannot be its own {key}")
            elif "variant" in self.parts[name]:
                self.error(("parts", part_id, *path), f"{key} '{name}' is a screw; a part is mounted on, a "
                                                      "screw threads into and a connector mates with a solid part")
        variant = part.get("variant")
        if variant is not None and variant not in self.data["screw_variants"]:
            hint = did_you_mean(variant, self.data["screw_variants"])
            self.error(("parts", part_id, "variant"), f"screw variant '{variant}' is not declared under "
                                                      f"screw_variants{hint}")

    def check_screw_seat(self, part_id: str, part: dict[str, Any]) -> None:
        host = self.parts.get(part["host"])
        variant = self.data["screw_variants"].get(part["variant"])
        if host is None or "variant" in host or variant is None:
            return  # already reported
        center, half = host["center"][:2], [s / 2 for s in host["size"][:2]]
        if not _inside(center, half, part["at"]):
            x_range = f"{center[0] - half[0]:.4f}..{center[0] + half[0]:.4f}"
            y_range = f"{center[1] - half[1]:.4f}..{center[1] + half[1]:.4f}"
            self.error(("parts", part_id, "at"), f"screw at {part['at']} is outside its host "
                                                 f"'{part['host']}' (x {x_range}, y {y_range})")

    def check_solid(self, part_id: str, part: dict[str, Any]) -> None:
        path = ("parts", part_id)
        size, center, shape = part["size"], part["center"], part["shape"]
        if "adhesive" in part and "host" not in part:
            self.error((*path, "adhesive"), f"part '{part_id}' has no host (it sits in the holder), so there is "
                                            "nothing it is glued to; glue a part to its host instead")
        if shape == "disc" and abs(size[0] - size[1]) > _TOLERANCE:
            self.error((*path, "size"), f"a disc's size must have x == y (its diameter); got {size[0]} and {size[1]}")
        tray_keys = [k for k in ("wall", "floor", "hub") if k in part]
        if shape == "tray":
            for key in ("wall", "floor"):
                if key not in part:
                    self.error(path, f"a tray needs '{key}'")
            floor = part.get("floor")
            bottom, top = center[2] - size[2] / 2, center[2] + size[2] / 2
            if floor is not None and not bottom - _TOLERANCE <= floor[0] < floor[1] <= top + _TOLERANCE:
                self.error((*path, "floor"), f"floor {floor} must be [bottom, top] with bottom < top, inside the "
                                             f"tray's height {bottom:.4f}..{top:.4f}")
        elif tray_keys:
            self.error((*path, tray_keys[0]), f"'{tray_keys[0]}' is only for shape 'tray', not '{shape}'")
        envelope = self.data["size"]
        env_center, env_half = [0.0, 0.0, envelope[2] / 2], [s / 2 for s in envelope]
        corners = [[c + sx * s / 2 for c, s, sx in zip(center, size, signs, strict=True)]
                   for signs in ((-1, -1, -1), (1, 1, 1))]
        if not all(_inside(env_center, env_half, corner) for corner in corners):
            self.error((*path, "center"), f"part '{part_id}' (centre {center}, size {size}) sticks out of the "
                                          f"device envelope {envelope}")
        for i, region in enumerate(part.get("suction", ())):
            half = [s / 2 for s in size[:2]]
            corners2 = [[c + sx * s / 2 for c, s, sx in zip(region["center"], region["size"], signs, strict=True)]
                        for signs in ((-1, -1), (1, 1))]
            if not all(_inside([0.0, 0.0], half, corner) for corner in corners2):
                self.error((*path, "suction", i), f"suction region {region['center']} size {region['size']} is "
                                                  f"not inside the part's footprint {size[:2]}")

    def check_tree(self) -> None:
        roots = [p for p, part in self.parts.items() if "host" not in part]
        if len(roots) != 1:
            shown = ", ".join(roots) or "none"
            self.error(("parts",), f"exactly one part must have no host (the chassis that sits in the holder); "
                                   f"found {len(roots)}: {shown}")
        for part_id in self.parts:
            seen, here = [part_id], self.parts[part_id].get("host")
            while here in self.parts and here not in seen:
                seen.append(here)
                here = self.parts[here].get("host")
            if here == part_id:
                self.error(("parts", part_id, "host"), f"hosts form a cycle: {' -> '.join([*seen, part_id])}")
