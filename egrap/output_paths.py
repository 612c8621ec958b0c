"""The files a command will write, checked before it does any work.

A run that takes minutes must not fail at its end because an output cannot be written, and
an output must never replace an input. Every problem here is a usage error (exit 2).
"""
from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

from engine.errors import UsageError
from engine.pack.yaml_source import display_path


def _same_file(a: Path, b: Path) -> bool:
    """True for one file reached by two paths: symlinks resolved, hard links compared by inode."""
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist yet
        return False


def _unwritable(path: Path) -> str | None:
    """Why ``path`` cannot be written whole (a new file in its folder, renamed onto it), or None."""
    target = Path(os.path.realpath(path))
    if target.is_dir():
        return "is a folder; give a file name"
    if target.exists() and not target.is_file():
        return "is not a regular file (a device, a pipe or a socket); give a file name"
    folder = target.parent
    if not folder.exists():
        return f"folder '{display_path(folder)}' does not exist"
    if not folder.is_dir():
        return f"'{display_path(folder)}' is not a folder"
    if not os.access(folder, os.W_OK | os.X_OK):
        return f"folder '{display_path(folder)}' is not writable"
    return None


def check_outputs(outputs: Mapping[str, Path | None], inputs: Mapping[str, Path],
                  protected: Mapping[str, Path] | None = None) -> None:
    """Refuse outputs (option -> path) that cannot be written, that name one file twice, that
    would replace an input (what -> path) or a file inside a protected folder (what -> folder)."""
    given = [(option, path) for option, path in outputs.items() if path is not None]
    for i, (option, path) in enumerate(given):
        reason = _unwritable(path)
        if reason:
            raise UsageError(f"{option} {path}: {reason}")
        for other, other_path in given[:i]:
            if _same_file(path, other_path):
                raise UsageError(f"{other} and {option} both write {path}; give each output its own file")
        for what, source in inputs.items():
            if _same_file(path, source):
                raise UsageError(f"{option} {path} would overwrite the {what} file; "
                                 f"write the output somewhere else")
        for what, folder in (protected or {}).items():
            target = Path(os.path.realpath(path))
            if target.exists() and target.is_relative_to(os.path.realpath(folder)):
                raise UsageError(f"{option} {path} would overwrite a file of {what} "
                                 f"('{display_path(Path(folder))}'); write the output somewhere else")


def check_new_folder(option: str, folder: Path, inputs: Mapping[str, Path] | None = None) -> None:
    """Refuse an output folder that is not a folder, not empty (a command never mixes its files with
    another's, nor replaces a folder that holds something), or that would hold an input (what -> path)."""
    target = Path(os.path.realpath(folder))
    if target.exists() and not target.is_dir():
        kind = "a file" if target.is_file() else "not a folder (a device, a pipe or a socket)"
        raise UsageError(f"{option} {folder}: is {kind}; give a folder that is new or empty")
    if target.is_dir() and any(target.iterdir()):
        raise UsageError(f"{option} {folder}: is not empty; give a folder that is new or empty")
    for what, source in (inputs or {}).items():
        if Path(os.path.realpath(source)).is_relative_to(target):
            raise UsageError(f"{option} {folder} would hold the {what} ('{display_path(source)}'); "
                             f"write the output somewhere else")


def pack_folders(pack_file: Path) -> dict[str, Path]:
    """The folders of a pack that no output may write over (what -> folder), for ``check_outputs``."""
    from engine.validation.device_model_check import MODELS_DIR
    from engine.validation.folder_check import SCENES_DIR

    return {"the pack's scenes": pack_file.parent / SCENES_DIR, "the pack's tests": pack_file.parent / "tests",
            "the pack's device models": pack_file.parent / MODELS_DIR}
