"""docs/architecture.md's table of engine/'s rooms is the layout: every room and every module in it
is named there, and each room imports only the rooms its row allows."""
from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
ENGINE = REPO / "engine"
DOC = (REPO / "docs" / "architecture.md").read_text()
TICKED = re.compile(r"`([^`]+)`")


def _rows() -> dict[str, tuple[str, str]]:
    """room (``pack``, ``errors``) -> (what its row says it holds, what it may import)."""
    table = DOC.split("## The rooms of engine/", 1)[1].split("\n## ", 1)[0]
    rows = {}
    for line in table.splitlines():
        cells = [cell.strip() for cell in line.strip().strip("|").split("|")]
        if len(cells) == 3 and cells[0].startswith("`engine/"):
            rows[cells[0].strip("`").removeprefix("engine/").removesuffix("/").removesuffix(".py")] = \
                (cells[1], cells[2])
    return rows


ROWS = _rows()
_SAID = re.search(r"the foundations are (.*?)\)", DOC, flags=re.S)
FOUNDATIONS = set(TICKED.findall(_SAID.group(1))) if _SAID else set()


def _rooms() -> dict[str, list[Path]]:
    """Each room of engine/ and its files: a top-level module is a room, so is each package."""
    rooms = {p.stem: [p] for p in ENGINE.glob("*.py") if p.name != "__init__.py"}
    rooms.update({d.name: sorted(d.rglob("*.py")) for d in ENGINE.iterdir() if (d / "__init__.py").exists()})
    return rooms


def _imported_rooms(files: list[Path]) -> set[str]:
    found: set[str] = set()
    for file in files:
        for node in ast.walk(ast.parse(file.read_text())):
            names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                [node.module] if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module else []
            found.update(name.split(".")[1] for name in names if name.startswith("engine."))
    return found


def test_every_room_of_engine_has_its_row_and_every_row_a_room() -> None:
    assert sorted(ROWS) == sorted(_rooms())


def test_the_foundations_are_rooms_of_the_table() -> None:
    assert FOUNDATIONS
    assert set(ROWS) >= FOUNDATIONS


@pytest.mark.parametrize("room", sorted(ROWS))
def test_a_packages_row_names_each_of_its_modules(room: str) -> None:
    files = _rooms()[room]
    if files[0].parent == ENGINE:
        return  # a module: its row is the module
    holds = set(TICKED.findall(ROWS[room][0]))
    missing = {f.stem for f in files if f.name != "__init__.py"} - holds
    assert not missing, f"docs/architecture.md's row of engine/{room}/ does not name {sorted(missing)}"


@pytest.mark.parametrize("room", sorted(ROWS))
def test_a_room_imports_only_what_its_row_allows(room: str) -> None:
    may = ROWS[room][1]
    allowed = set(TICKED.findall(may)) | (FOUNDATIONS if "foundations" in may else set()) | {room}
    used = _imported_rooms(_rooms()[room])
    assert used <= allowed, f"engine/{room} imports {sorted(used - allowed)}, which its row does not allow"
