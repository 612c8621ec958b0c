"""The Python examples in the docs and the README run as written."""
from __future__ import annotations

import os
import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
PYTHON_BLOCK = re.compile(r"```python\n(.*?)```", flags=re.S)
NEEDS_ROOT = "# needs root"  # a block that starts so binds a privileged port (the xArm SDK's fixed 502)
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
