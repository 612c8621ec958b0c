"""A perceived Scene written as a scene file (docs/scene-format.md), whole or not at all."""
from __future__ import annotations

import os
from pathlib import Path

import yaml

from engine.atomic_file import write_text_atomic
from engine.scene.model import Scene

SCHEMA = Path(__file__).resolve().parents[2] / "device_packs" / "schema" / "scene.schema.json"


def scene_text(scene: Scene, pack: str, schema: str) -> str:
    data = {"egrap_scene": 1, "pack": pack, "description": scene.source, "side": scene.side,
            "start": [round(v, 4) for v in scene.start],
            "instances": [{"id": p.id, "label": p.label, "position": [round(v, 5) for v in p.position],
                           "footprint": {"extent": [round(p.footprint.bbox[2] - p.footprint.bbox[0], 4),
                                                    round(p.footprint.bbox[3] - p.footprint.bbox[1], 4)]},
                           "confidence": round(p.confidence, 3)} for p in scene.instances]}
    return f"# yaml-language-server: $schema={schema}\n" + yaml.safe_dump(data, sort_keys=False, width=200,
                                                                          default_flow_style=None)


def write_scene(scene: Scene, pack: str, out: Path) -> None:
    schema = os.path.relpath(SCHEMA, Path(out).resolve().parent)
    write_text_atomic(out, scene_text(scene, pack, schema))
