"""The format-2 and format-3 examples of docs/pack-format.md, merged into the laptop pack, validate as they say."""
from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import pytest

from engine.pack.loader import validate_pack_file
from engine.pack.yaml_source import PACK_LIMITS, parse_document

REPO = Path(__file__).resolve().parents[1]
GUIDE = (REPO / "docs" / "pack-format.md").read_text()
EXAMPLES = re.findall(r"```yaml\n# example: (.*?)\n# expect: (.*?)\n(.*?)```", GUIDE, flags=re.S)
LAPTOP = REPO / "device_packs" / "laptop_14" / "pack.yaml"


def merged(fragment: dict[str, Any]) -> dict[str, Any]:
    """The laptop pack with the fragment's entries in: map entries replace, rules replace by name."""
    pack = parse_document(LAPTOP.read_text(), str(LAPTOP), PACK_LIMITS).data
    for key, value in fragment.items():
        if key == "rules":
            names = [rule["name"] for rule in pack["rules"]]
            for rule in value:
                if rule["name"] in names:
                    pack["rules"][names.index(rule["name"])] = rule
                else:
                    pack["rules"].append(rule)
        elif isinstance(value, dict):
            pack.setdefault(key, {}).update(value)
        else:
            pack[key] = value
    return pack


def test_the_guide_has_an_example_per_feature() -> None:
    assert len(EXAMPLES) >= 10


@pytest.mark.parametrize("title, expect, text", EXAMPLES, ids=[e[0][:40] for e in EXAMPLES])
def test_a_guide_example_validates_as_it_says(tmp_path: Path, title: str, expect: str, text: str) -> None:
    fragment = parse_document(text, title, PACK_LIMITS).data
    file = tmp_path / "pack.yaml"
    file.write_text(json.dumps(merged(fragment)))  # JSON is YAML
    errors = [p.message for p in validate_pack_file(file).errors]
    if expect == "valid":
        assert errors == []
    else:
        assert len(errors) == 1 and expect in errors[0], errors
