"""A teardown on emulated controllers served in this process, each arm's tool meeting the device's
ground truth: the unmodified SDK on the wire, the emulators at the cell's loopback addresses.

``emulated_surroundings(pack, cell, device)`` is what each arm of the cell meets (the device
model's parts where its ground truth puts them); ``serving(config)`` serves the cell's controllers
with them while a run of ``config`` goes on (nothing for a run that is not the xarm executor on an
emulated cell), which ``egrap teardown`` does around its run; ``emulated_teardown(config, folder,
progress)`` runs the teardown ``config`` names into ``folder`` inside it. ``relocated_cell(cell,
addresses, folder)`` writes a copy of a cell file with its controllers at other loopback addresses
(a run beside another emulated cell on the same machine).
"""
from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator, Mapping
from pathlib import Path
from typing import Any

import yaml

from egrap.teardown_progress import Progress
from egrap.teardown_run import RunRecord, run_in_folder
from engine.cell.loader import load_cell, locate_cell
from engine.errors import EgrapError
from engine.pack.loader import load_pack
from executors.xarm.emulator import SDK_PORTS, EmulatedCell, Ports, Surroundings
from executors.xarm.emulator.device import device_surroundings
from sim.ground_truth import ground_truth_scene
from sim.model import load_device_model


def emulated_surroundings(pack: str, cell: str, device: str) -> Mapping[str, Surroundings]:
    """Per arm of ``cell``, the parts of ``device`` (a model of ``pack``) as its tool meets them."""
    the_pack, the_cell = load_pack(pack), load_cell(cell)
    truth = ground_truth_scene(load_device_model(device, the_pack), the_pack, the_cell).instances
    return device_surroundings(the_cell, truth)


def start_emulators(emulated: EmulatedCell) -> None:
    """Start ``emulated`` at the SDK's own ports (what ``serving`` does unless told otherwise; a
    test without root may start them elsewhere); a port this process may not open is a clear error."""
    try:
        emulated.start()
    except PermissionError as exc:
        raise EgrapError(f"the emulated controllers cannot listen at the SDK's ports ({exc}): port 502 needs "
                         f"root or a lowered net.ipv4.ip_unprivileged_port_start") from None
    except OSError as exc:
        raise EgrapError(f"the emulated controllers cannot listen at the cell's addresses ({exc}); is "
                         f"`egrap xarm emulate` already serving this cell? Then stop it, or run without "
                         f"starting emulators here") from None


@contextlib.contextmanager
def serving(config: dict[str, Any], ports: Ports = SDK_PORTS,
            start: Callable[[EmulatedCell], object] | None = None) -> Iterator[EmulatedCell | None]:
    """While inside: the emulated controllers of the run ``config`` names, served here, when it
    is the xarm executor on an emulated cell (its ``emulation`` block); else nothing is served
    (None). ``ports``: where they listen; ``start``: starts them (default ``start_emulators``).
    They are stopped on the way out, however the run ended."""
    if config["executor"] != "xarm" or not load_cell(config["cell"]).emulated:
        yield None
        return
    emulated = EmulatedCell(load_cell(config["cell"]), ports,
                            emulated_surroundings(config["pack"], config["cell"], config["device"]))
    (start or start_emulators)(emulated)
    try:
        yield emulated
    finally:
        emulated.stop()


def emulated_teardown(config: dict[str, Any], folder: Path, progress: Progress, ports: Ports = SDK_PORTS,
                      start: Callable[[EmulatedCell], object] | None = None) -> tuple[RunRecord, EmulatedCell]:
    """Run the teardown ``config`` names (executor xarm, an emulated cell) into ``folder`` against
    emulated controllers served here; the run folder gets no drawings.

    ``config``: the run (``egrap.teardown_run.new_config``); ``folder``: its run folder;
    ``progress``: its lines; ``ports``, ``start``: as for ``serving``. Returns the record and the
    stopped emulators (their journals hold every command they received)."""
    with serving(config, ports, start) as emulated:
        if emulated is None:
            raise EgrapError(f"cell {config['cell']} with executor {config['executor']}: not a run on emulated "
                             f"controllers (it needs --executor xarm and a cell with an emulation block)")
        record = run_in_folder(config, folder, progress, drawings=False, durable=False)
    return record, emulated


def relocated_cell(cell: str, addresses: Mapping[str, str], folder: Path) -> Path:
    """A copy of cell file ``cell`` in ``folder`` with arm ``name``'s controller at ``addresses[name]``."""
    source = locate_cell(cell)
    data = yaml.safe_load(source.read_text(encoding="utf-8"))
    for name, address in addresses.items():
        data["arms"][name]["controller"]["ip"] = address
    target = folder / source.name
    target.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return target
