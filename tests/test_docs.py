"""The Python examples in the docs and the README run as written, and a console block that shows
one egrap command and its output prints that output now."""
from __future__ import annotations

import os
import re
import shlex
from pathlib import Path

import pytest

from tests.conftest import egrap

REPO = Path(__file__).resolve().parents[1]
PYTHON_BLOCK = re.compile(r"```python\n(.*?)```", flags=re.S)
NEEDS_ROOT = "# needs root"  # a block that starts so binds a privileged port (the xArm SDK's fixed 502)
# a console block of one egrap command (no shell around it) and, below it, what it prints
EGRAP_BLOCK = re.compile(r"```console\n\$ (?:\.venv/bin/)?egrap ([^\n;|&>]*)\n(.*?)```", flags=re.S)
PAGES = sorted(p for p in [REPO / "README.md", *(REPO / "docs").glob("*.md")] if PYTHON_BLOCK.search(p.read_text()))


def test_the_docs_have_python_examples() -> None:
    assert REPO / "docs" / "rules-api.md" in PAGES  # the rule API's page is made of examples


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_python_examples_run(page: Path) -> None:
    namespace: dict[str, object] = {}
    for number, block in enumerate(PYTHON_BLOCK.findall(page.read_text()), start=1):
        if block.startswith(NEEDS_ROOT) and os.geteuid() != 0:
            pytest.skip(f"{page.name} python block {number} binds a privileged port: run as root to check it")
        exec(compile(block, f"{page.relative_to(REPO)} (python block {number})", "exec"), namespace)


SHOWN = [(page, args, output) for page in sorted([REPO / "README.md", *(REPO / "docs").glob("*.md")])
         for args, output in EGRAP_BLOCK.findall(page.read_text())]


def test_the_docs_show_egrap_commands_with_their_output() -> None:
    assert any(page.name == "pack-format.md" and args == "validate hdd_3_5" for page, args, _ in SHOWN)


@pytest.mark.parametrize(("page", "args", "output"), SHOWN, ids=[f"{p.name}: egrap {a}" for p, a, _ in SHOWN])
def test_a_console_block_shows_what_its_command_prints(page: Path, args: str, output: str) -> None:
    shown = egrap(*shlex.split(args))
    assert shown.stdout + shown.stderr == output, f"{page.name}: egrap {args} prints otherwise now"
