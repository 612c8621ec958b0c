"""``egrap teardown --resume``: the run's options are its journal's, so an option given with
``--resume`` that contradicts the journal is a usage error naming the journal's value (one that
agrees with it is taken, as are the options that only show the run: ``--live``, ``--json``)."""
from __future__ import annotations

import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any

from egrap.perception_cli import comma_names
from engine.errors import UsageError

# option (typer's parameter name) -> the config key it sets, and how its value is written there
RECORDED: Mapping[str, tuple[str, Callable[[Any], Any]]] = {
    "pack": ("pack", str), "device": ("device", str), "seed": ("seed", int), "cell": ("cell", str),
    "executor": ("executor", str), "fault": ("faults", list), "gui": ("gui", bool), "scanner": ("scanner", str),
    "detector": ("detector", str), "weights": ("weights", str), "labels": ("labels", comma_names),
    "align": ("align", str), "coarse_only": ("coarse_only", bool),
    "record": ("record", lambda folder: str(Path(folder).resolve())),
    "speed_scale": ("speed_scale", float), "step": ("step", bool), "rehearse": ("rehearse", bool),
}
SHOWING_ONLY = frozenset({"live", "resume", "json_out"})


def _flag(name: str) -> str:
    return "--" + name.replace("_", "-")


def check_resume_options(given: Mapping[str, Any], config: Mapping[str, Any], folder: Path, journal: Path) -> None:
    """Refuse each option in ``given`` (the ones on the command line, by parameter name) that the
    journal at ``journal`` (of the run in ``folder``) records otherwise."""
    for name, value in given.items():
        if name in SHOWING_ONLY:
            continue
        if name == "run_dir":
            if os.path.realpath(value) != os.path.realpath(folder):
                raise UsageError(f"--run-dir {value}: --resume {folder} goes on in the run's own folder; "
                                 f"leave --run-dir out")
            continue
        key, written = RECORDED[name]
        recorded = config.get(key)
        if written(value) != recorded:
            shown = "not set" if recorded is None else repr(recorded)
            raise UsageError(f"{_given(_flag(name), value)}: the run in {folder} was started with {key} {shown} "
                             f"({journal}:1); --resume takes the run's options from its journal: leave "
                             f"{_flag(name)} out")


def _given(flag: str, value: Any) -> str:
    """The option as it was given: ``--gui``, ``--seed 9``, ``--fault a=0.1 --fault b=0.2``."""
    if isinstance(value, bool):
        return flag
    values = value if isinstance(value, list) else [value]
    return " ".join(f"{flag} {v}" for v in values)
