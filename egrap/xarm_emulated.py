"""A teardown on emulated controllers, each arm's tool meeting the device's ground truth: the
unmodified SDK on the wire, the emulators at the cell's loopback addresses, served from a process
of their own (``executors.xarm.emulator_process``), as a real cell's controllers are boxes of their
own: in the run's process, a controller's report could wait on the run's work for the
interpreter, which the link monitor rightly calls a stall.

``emulated_surroundings(pack, cell, device)`` is what each arm of the cell meets (the device
model's parts where its ground truth puts them); ``serving(config)`` serves the cell's controllers
with them while a run of ``config`` goes on (nothing for a run that is not the xarm executor on an
emulated cell), which ``egrap teardown`` does around its run, and keeps what they were sent;
``emulated_teardown(config, folder, progress)`` runs the teardown ``config`` names into ``folder``
inside it. ``relocated_cell(cell, addresses, folder)`` writes a copy of a cell file with its
controllers at other loopback addresses (a run beside another emulated cell on the same machine).
"""
from __future__ import annotations

import contextlib
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from egrap.teardown_progress import Progress
from egrap.teardown_run import RunRecord, run_in_folder
from engine.cell.loader import load_cell, locate_cell
from engine.errors import EgrapError
from engine.pack.loader import load_pack
from executors.xarm.emulator import SDK_PORTS, EmulatedCell, Ports, Received, Surroundings
from executors.xarm.emulator.device import device_surroundings
from executors.xarm.emulator_process import EmulatorProcess
from sim.ground_truth import ground_truth_scene
from sim.model import load_device_model


@dataclass
class ServedControllers:
    """The emulated controllers a run is served: its ``arms`` (each at ``ports``), their clocks'
    ``time_scale`` to the wall's; once they are stopped, ``received``: what each was sent."""

    arms: tuple[str, ...]
    time_scale: float
    ports: Mapping[str, Ports]
    received: dict[str, Received] = field(default_factory=dict)


def emulated_surroundings(pack: str, cell: str, device: str) -> Mapping[str, Surroundings]:
    """Per arm of ``cell``, the parts of ``device`` (a model of ``pack``) as its tool meets them."""
    the_pack, the_cell = load_pack(pack), load_cell(cell)
    truth = ground_truth_scene(load_device_model(device, the_pack), the_pack, the_cell).instances
    return device_surroundings(the_cell, truth)


def start_emulators(emulated: EmulatedCell) -> None:
    """Start ``emulated`` at the SDK's own ports (a test without root may start them elsewhere);
    a port this process may not open is a clear error."""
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
def serving(config: dict[str, Any]) -> Iterator[ServedControllers | None]:
    """While inside: the emulated controllers of the run ``config`` names, served from a process
    of their own, when it is the xarm executor on an emulated cell (its ``emulation`` block);
    else nothing is served (None). They are stopped on the way out, however the run ended; what
    they were sent is read off them first (``ServedControllers.received``; left empty where their
    process no longer answers)."""
    if config["executor"] != "xarm" or not load_cell(config["cell"]).emulated:
        yield None
        return
    with EmulatorProcess() as process, \
            process.opened(_emulators, config["pack"], config["cell"], config["device"]) as served:
        try:
            yield served
        finally:
            with contextlib.suppress(EgrapError):  # their process gone: what ended the run says why
                served.received.update(process.call(_received))


@contextlib.contextmanager
def _emulators(pack: str, cell: str, device: str) -> Iterator[tuple[ServedControllers, EmulatedCell]]:
    """In the emulators' process: ``cell``'s controllers, started, feeling ``device``."""
    emulated = EmulatedCell(load_cell(cell), SDK_PORTS, emulated_surroundings(pack, cell, device))
    start_emulators(emulated)
    try:
        yield ServedControllers(tuple(emulated.arms), emulated.time_scale,
                                {name: emulator.ports for name, emulator in emulated.arms.items()}), emulated
    finally:
        emulated.stop()


def _received(emulated: EmulatedCell) -> dict[str, Received]:
    """In the emulators' process: what each controller was sent."""
    return {name: emulator.received() for name, emulator in emulated.arms.items()}


def emulated_teardown(config: dict[str, Any], folder: Path, progress: Progress) -> tuple[RunRecord, ServedControllers]:
    """Run the teardown ``config`` names (executor xarm, an emulated cell) into ``folder`` against
    emulated controllers served from a process of their own; the run folder gets no drawings.

    ``config``: the run (``egrap.teardown_run.new_config``); ``folder``: its run folder;
    ``progress``: its lines. Returns the record and the controllers (``received``: every command
    each was sent)."""
    with serving(config) as served:
        if served is None:
            raise EgrapError(f"cell {config['cell']} with executor {config['executor']}: not a run on emulated "
                             f"controllers (it needs --executor xarm and a cell with an emulation block)")
        record = run_in_folder(config, folder, progress, drawings=False, durable=False)
    return record, served


def relocated_cell(cell: str, addresses: Mapping[str, str], folder: Path) -> Path:
    """A copy of cell file ``cell`` in ``folder`` with arm ``name``'s controller at ``addresses[name]``."""
    source = locate_cell(cell)
    data = yaml.safe_load(source.read_text(encoding="utf-8"))
    for name, address in addresses.items():
        data["arms"][name]["controller"]["ip"] = address
    target = folder / source.name
    target.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return target
