"""The docs cannot drift from the code: the Python examples in the docs and the README run as
written, a console block that shows one egrap command and its output prints that output now, every
egrap command a shell block shows parses as written (each word a command, each option one it takes,
each value one it accepts), every egrap command quoted in the prose names a command and options it
has, and the defaults the docs state are the ones `--help` prints."""
from __future__ import annotations

import os
import re
import shlex
from pathlib import Path
from typing import Any

import pytest
import typer

from egrap.cli import app
from tests.conftest import egrap

REPO = Path(__file__).resolve().parents[1]
PYTHON_BLOCK = re.compile(r"```python\n(.*?)```", flags=re.S)
NEEDS_ROOT = "# needs root"  # a block that starts so binds a privileged port (the xArm SDK's fixed 502)
# a console block of one egrap command (no shell around it) and, below it, what it prints
EGRAP_BLOCK = re.compile(r"```console\n\$ (?:\.venv/bin/)?egrap ([^\n;|&>]*)\n(.*?)```", flags=re.S)
ALL_PAGES = sorted([REPO / "README.md", *(REPO / "docs").glob("*.md")])
PAGES = [p for p in ALL_PAGES if PYTHON_BLOCK.search(p.read_text())]
SHELL_BLOCK = re.compile(r"```(?:bash|console|sh)\n(.*?)```", flags=re.S)
# an egrap command in a shell block's line (or a piece of it between &&), up to a comment or redirection
SHELL_COMMAND = re.compile(r"^(?:\$ )?(?:\S*/)?egrap ([^#;|&>]*)")
INLINE_COMMAND = re.compile(r"`(?:\S*/)?egrap ([^`]+)`")  # an egrap command quoted in the prose
METAVARIABLE = re.compile(r"[][|<>…]|\.\.\.")  # `plan --pack PACK [--json]`: a synopsis, not a command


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


def _shell_commands() -> list[tuple[str, str]]:
    """(page, arguments) of every egrap command a shell block of the docs or the README shows."""
    found = []
    for page in ALL_PAGES:
        for block in SHELL_BLOCK.findall(page.read_text()):
            for line in block.replace("\\\n", " ").splitlines():
                found += [(page.name, m.group(1).strip()) for piece in line.split("&&")
                          if (m := SHELL_COMMAND.match(piece.strip()))]
    return found


def _inline_commands() -> list[tuple[str, str]]:
    """(page, arguments) of every egrap command quoted in the prose, synopses with metavariables too."""
    return [(page.name, args) for page in ALL_PAGES
            for args in INLINE_COMMAND.findall(SHELL_BLOCK.sub("", page.read_text()).replace("\n", " "))]


def _command(words: list[str]) -> tuple[list[str], Any, list[str]]:
    """The egrap command ``words`` start with: the words naming it, it (click's), and the words after."""
    command = typer.main.get_command(app)
    path: list[str] = []
    while words and words[0] in getattr(command, "commands", {}):
        path.append(words[0])
        command, words = command.commands[words[0]], words[1:]  # type: ignore[attr-defined]
    return path, command, words


SHELL = _shell_commands()
INLINE = _inline_commands()


def test_the_docs_show_egrap_commands_in_shell_blocks_and_in_the_prose() -> None:
    assert ("README.md", "teardown --pack hdd_3_5") in SHELL and len(SHELL) > 15
    assert ("real-cell.md", "xarm check --cell xarm_emulated") in INLINE and len(INLINE) > 80


@pytest.mark.parametrize(("page", "args"), SHELL, ids=[f"{p}: egrap {a}" for p, a in SHELL])
def test_a_shell_blocks_egrap_command_parses_as_written(page: str, args: str) -> None:
    path, command, rest = _command(shlex.split(args))
    assert not hasattr(command, "commands"), f"{page}: `egrap {args}`: no such command of egrap {' '.join(path)}"
    try:
        command.make_context(" ".join(["egrap", *path]), rest)
    except typer.Exit:  # --help, --version: parsed and answered
        pass
    except typer.TyperException as error:  # a bad option, argument or value: the message says which
        pytest.fail(f"{page} shows `egrap {args}`, which egrap refuses: {error}")


@pytest.mark.parametrize(("page", "args"), INLINE, ids=[f"{p}: egrap {a}" for p, a in INLINE])
def test_an_egrap_command_in_the_prose_names_a_command_and_its_options(page: str, args: str) -> None:
    path, command, rest = _command(METAVARIABLE.sub(" ", args).split())
    options = {opt for param in command.params for opt in (*param.opts, *param.secondary_opts)} | {"--help"}
    assert path or (rest[:1] and rest[0] in options), f"{page}: `egrap {args}` names no command of egrap"
    unknown = [word.split("=")[0] for word in rest if word.startswith("-") and word.split("=")[0] not in options]
    assert not unknown, f"{page}: `egrap {args}`: egrap {' '.join(path)} has no option {', '.join(unknown)}"


def test_the_thread_default_the_perception_page_states_is_the_one_train_detector_help_prints() -> None:
    shown = egrap("train-detector", "--help")
    default = re.search(r"--threads .*?\[default: (\d+)\]", re.sub(r"[\s│]+", " ", shown.stdout))
    assert default, shown.stdout
    assert f"(`--threads`, {default[1]} by default" in (REPO / "docs" / "perception.md").read_text()
