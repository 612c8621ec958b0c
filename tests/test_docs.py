"""The docs cannot drift from the code: the Python examples in the docs and the README run as
written, a console block that shows one egrap command and its output prints that output now, every
egrap command a shell block shows parses as written (each word a command, each option one it takes,
each value one it accepts), every egrap command quoted in the prose names a command and options it
has, and the defaults the docs state are the ones `--help` prints."""
from __future__ import annotations

import os
import re
import shlex
import subprocess
from pathlib import Path
from typing import Any

import pytest
import typer

from egrap.cli import app
from tests.conftest import egrap

REPO = Path(__file__).resolve().parents[1]
PYTHON_BLOCK = re.compile(r"```python\n(.*?)```", flags=re.S)
NEEDS_ROOT = "# needs root"  # a block that starts so binds a privileged port (the xArm SDK's fixed 502)
CONSOLE_BLOCK = re.compile(r"```console\n(.*?)```", flags=re.S)
# a console block's egrap command (no shell around it, but for an echo of its exit code)
EGRAP_COMMAND = re.compile(r'(?:\.venv/bin/)?egrap ([^;|&>]*?)(; echo "exit \$\?")?')
SHELL_TOOLS = ("mkdir", "sed", "cp")  # what else a console block may run: it makes the files egrap reads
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


def _sessions() -> list[tuple[str, int, list[tuple[str, str]]]]:
    """(page, block number, [(command, what it prints)]) of every console block that shows commands
    (``$ ...``, a trailing backslash going on to the next line) with their output under each."""
    found = []
    for page in ALL_PAGES:
        for number, block in enumerate(CONSOLE_BLOCK.findall(page.read_text()), start=1):
            if not block.startswith("$ "):
                continue  # output alone, no command to run
            steps: list[tuple[str, str]] = []
            for line in block.replace("\\\n", " ").splitlines(keepends=True):
                if line.startswith("$ "):
                    steps.append((line[2:].rstrip("\n"), ""))
                else:
                    steps[-1] = (steps[-1][0], steps[-1][1] + line)
            found.append((page.name, number, steps))
    return found


SESSIONS = _sessions()


def test_the_docs_show_egrap_commands_with_their_output() -> None:
    shown = {(page, command) for page, _, steps in SESSIONS for command, _ in steps}
    assert ("pack-format.md", "egrap validate hdd_3_5") in shown
    assert ("pack-format.md", 'egrap validate broken; echo "exit $?"') in shown


def _prints(command: str, cwd: Path) -> str:
    """What ``command`` of a console block prints, run in ``cwd``: an egrap command in this process
    (``; echo "exit $?"`` after it adds its exit code), a file-making one of SHELL_TOOLS by bash."""
    egrap_command = EGRAP_COMMAND.fullmatch(command)
    if egrap_command:
        shown = egrap(*shlex.split(egrap_command[1]), cwd=cwd)
        return shown.stdout + shown.stderr + (f"exit {shown.returncode}\n" if egrap_command[2] else "")
    assert command.split()[0] in SHELL_TOOLS, f"the docs test runs egrap and {SHELL_TOOLS}, not `{command}`"
    ran = subprocess.run(["bash", "-c", command], cwd=cwd, capture_output=True, text=True, timeout=30, check=False)
    return ran.stdout + ran.stderr


@pytest.mark.parametrize(("page", "number", "steps"), SESSIONS, ids=[f"{p} console block {n}" for p, n, _ in SESSIONS])
def test_a_console_block_prints_what_it_shows(page: str, number: int, steps: list[tuple[str, str]],
                                             tmp_path: Path) -> None:
    """A block of egrap commands alone runs in the repository; one that makes files, in a folder of
    its own that sees the repository's tests/ and device_packs/."""
    cwd = REPO
    if any(not EGRAP_COMMAND.fullmatch(command) for command, _ in steps):
        cwd = tmp_path
        for name in ("tests", "device_packs"):
            (tmp_path / name).symlink_to(REPO / name)
    for command, output in steps:
        assert _prints(command, cwd) == output, f"{page}: `{command}` prints otherwise now"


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
