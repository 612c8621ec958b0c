"""Every command's help: each option and argument says what it is for, `--help` of every command
shows each of them, `egrap --version` is the installed package's, and typer's shell completion
answers through egrap's own entry point."""
from __future__ import annotations

import re
from collections.abc import Iterator
from importlib.metadata import version
from typing import Any

import pytest
import typer

from egrap.cli import COMPLETE_VAR, app
from tests.conftest import REPO, egrap


def _commands(command: Any = None, path: tuple[str, ...] = ()) -> Iterator[tuple[tuple[str, ...], Any]]:
    """Every command of egrap, groups too, with the words that call it."""
    command = command or typer.main.get_command(app)
    yield path, command
    for name, sub in sorted(getattr(command, "commands", {}).items()):
        yield from _commands(sub, (*path, name))


COMMANDS = list(_commands())


def test_the_walk_reaches_every_command() -> None:
    names = {" ".join(path) for path, _ in COMMANDS}
    assert {"", "teardown", "show", "plan", "train-detector", "scan", "xarm", "xarm emulate"} <= names


@pytest.mark.parametrize(("path", "command"), COMMANDS, ids=[" ".join(path) or "egrap" for path, _ in COMMANDS])
def test_every_option_and_argument_says_what_it_is_for(path: tuple[str, ...], command: Any) -> None:
    assert (command.help or "").strip(), f"egrap {' '.join(path)} has no help text"
    bare = [param.opts for param in command.params if not (getattr(param, "help", None) or "").strip()]
    assert not bare, f"egrap {' '.join(path)}: {bare} have no help text"
    shown = egrap(*path, "--help")
    assert shown.returncode == 0, shown.stderr
    words = re.sub(r"[\s│╭╮╰╯─]+", " ", shown.stdout)
    for param in command.params:
        flag = param.opts[0] if param.param_type_name == "option" else param.name
        assert flag in words, f"egrap {' '.join(path)} --help does not show {flag}"


def test_version_is_the_installed_packages() -> None:
    shown = egrap("--version")
    assert (shown.returncode, shown.stdout) == (0, f"egrap {version('egrap')}\n")
    pyproject = (REPO / "pyproject.toml").read_text()
    assert f'\nversion = "{version("egrap")}"\n' in pyproject  # the metadata is pyproject's


def test_shell_completion_answers_through_egraps_entry_point(monkeypatch: pytest.MonkeyPatch) -> None:
    # typer names the shell from the processes above this one, which a job runner may not show: bash, here
    monkeypatch.setattr("typer.completion._get_shell_name", lambda: "bash")
    script = egrap("--show-completion")
    assert script.returncode == 0 and f"{COMPLETE_VAR}=complete_bash" in script.stdout
    monkeypatch.setenv(COMPLETE_VAR, "complete_bash")
    monkeypatch.setenv("COMP_WORDS", "egrap sh")
    monkeypatch.setenv("COMP_CWORD", "1")
    assert (egrap().returncode, egrap().stdout) == (0, "show\n")
    monkeypatch.setenv("COMP_WORDS", "egrap teardown --r")
    monkeypatch.setenv("COMP_CWORD", "2")
    assert sorted(egrap().stdout.split()) == ["--record", "--rehearse", "--resume", "--run-dir"]
