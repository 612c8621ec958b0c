"""Cell files: found by path or bundled name, checked (shape, controllers, tool rack), calibrated
and frozen; a pack checked against a cell."""
from __future__ import annotations

import ipaddress
from collections.abc import Mapping, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

from engine.cell.arm_models import arm_models, model_names
from engine.cell.calibration import calibrated_arm, read_cell_calibration
from engine.cell.model import (
    Arm,
    Cell,
    Controller,
    ForceSensing,
    HeaterIO,
    IOPoint,
    RackTool,
    SafetyBox,
    ScrewdriverIO,
    Tool,
    ToolRack,
    VacuumIO,
)
from engine.defaults import DEFAULT_CELL
from engine.errors import InvalidInputError, Problem, UsageError
from engine.geometry import Vec3
from engine.pack.documents import CELL, load_checked
from engine.pack.model import Fallback, Pack, Template, frozen_map
from engine.pack.yaml_source import Document, JsonPath, display_path
from engine.suggest import did_you_mean


def bundled_cells_root() -> Path:
    return Path(str(resources.files("device_packs"))) / "cells"


def locate_cell(path_or_name: str | Path) -> Path:
    candidate = Path(path_or_name)
    if candidate.is_file():
        return candidate
    bundled = bundled_cells_root() / f"{path_or_name}.yaml"
    if bundled.is_file():
        return bundled
    names = sorted(p.stem for p in bundled_cells_root().glob("*.yaml"))
    raise UsageError(f"no such cell file or bundled cell '{path_or_name}'"
                     f"{did_you_mean(str(path_or_name), names)} (bundled cells: {', '.join(names)})")


def _cell_problems(document: Document) -> list[Problem]:
    """Meaning problems of a cell document whose version and shape are right."""
    problems: list[Problem] = []
    data = document.data
    cameras = data.get("cameras", {})
    for name, arm in data["arms"].items():
        for i, camera in enumerate(arm.get("cameras", ())):
            if camera not in cameras:
                problems.append(document.problem(("arms", name, "cameras", i), f"undeclared camera "
                                                 f"'{camera}'{did_you_mean(camera, cameras)}"))
    problems += _model_problems(document)
    problems += _controller_problems(document)
    problems += _rack_problems(document)
    return problems


def _model_problems(document: Document) -> list[Problem]:
    """Each arm's ``model`` is one of the arm models (``engine.cell.arm_models``), with its ``dof``
    where the cell gives one."""
    problems: list[Problem] = []
    models = arm_models()
    for name, arm in document.data["arms"].items():
        model = models.get(str(arm["model"]).lower())
        if model is None:
            names = model_names()
            problems.append(document.problem(("arms", name, "model"), f"no arm model '{arm['model']}'"
                                             f"{did_you_mean(str(arm['model']), names)} (models: {', '.join(names)}; "
                                             f"device_packs/arms/)"))
        elif "dof" in arm and arm["dof"] != model.dof:
            problems.append(document.problem(("arms", name, "dof"), f"the {model.name} has {model.dof} joints, "
                                             f"not {arm['dof']}: give dof {model.dof} or leave it out"))
    return problems


def _rack_problems(document: Document) -> list[Problem]:
    """Rack tools go on declared arms; an arm's mounted tool is one it can mount."""
    data = document.data
    problems: list[Problem] = []
    tools = data.get("tool_rack", {}).get("tools", {})
    for name, tool in tools.items():
        for i, arm in enumerate(tool["arms"]):
            if arm not in data["arms"]:
                problems.append(document.problem(("tool_rack", "tools", name, "arms", i), f"undeclared arm "
                                                 f"'{arm}'{did_you_mean(arm, data['arms'])}"))
    for name, arm in data["arms"].items():
        mounted = arm.get("mounted_tool")
        if mounted is None:
            continue
        if mounted not in tools:
            problems.append(document.problem(("arms", name, "mounted_tool"), f"'{mounted}' is not a tool of "
                                             f"the tool_rack{did_you_mean(mounted, tools)} (tools: "
                                             f"{', '.join(tools) or 'none'})"))
        elif name not in tools[mounted]["arms"]:
            problems.append(document.problem(("arms", name, "mounted_tool"), f"tool '{mounted}' does not go "
                                             f"on arm '{name}' (tool_rack.tools.{mounted}.arms: "
                                             f"{', '.join(tools[mounted]['arms'])})"))
    return problems


_TOOL_IONUMS = range(5)  # end-effector GPIO lines; the control box has 0..15


def _controller_problems(document: Document) -> list[Problem]:
    """Meaning checks of the arms' controllers and the safety box (shape is the schema's)."""
    data = document.data
    problems: list[Problem] = []
    owners: dict[str, str] = {}
    for name, arm in data["arms"].items():
        controller = arm.get("controller")
        if controller is None:
            continue
        where = ("arms", name, "controller")
        try:
            ip = str(ipaddress.IPv4Address(controller["ip"]))
        except ValueError:
            problems.append(document.problem((*where, "ip"), f"'{controller['ip']}' is not an IPv4 "
                                             f"address (four numbers 0..255, e.g. 192.168.1.10)"))
        else:
            if ip in owners:
                problems.append(document.problem((*where, "ip"), f"arm '{owners[ip]}' already uses "
                                                 f"controller {ip}; each arm has its own control box"))
            owners.setdefault(ip, name)
        force = controller.get("force", {})
        if force.get("source") == "joint_current" and "amps_per_newton" not in force:
            problems.append(document.problem((*where, "force"), "force source joint_current needs "
                                             "amps_per_newton (A/N, from a calibration)"))
        screwdriver = controller.get("io", {}).get("screwdriver", {})
        lines: dict[tuple[str, int], str] = {}
        for role, point in screwdriver.items():
            if not isinstance(point, dict):
                continue
            if point["bus"] == "tool" and point["ionum"] not in _TOOL_IONUMS:
                problems.append(document.problem((*where, "io", "screwdriver", role, "ionum"),
                                                 f"tool GPIO has lines 0..4, not {point['ionum']}"))
            line = (point["bus"], point["ionum"])
            if line in lines and role != "alarm" and lines[line] != "alarm":
                problems.append(document.problem((*where, "io", "screwdriver", role), f"{point['bus']} "
                                                 f"line {point['ionum']} is already the '{lines[line]}' output"))
            lines.setdefault(line, role)
        heater = controller.get("io", {}).get("heater", {}).get("output")
        if heater is not None and heater["bus"] == "tool" and heater["ionum"] not in _TOOL_IONUMS:
            problems.append(document.problem((*where, "io", "heater", "output", "ionum"),
                                             f"tool GPIO has lines 0..4, not {heater['ionum']}"))
    problems += _emulation_problems(document)
    box = data["safety"].get("box")
    if box is not None:
        lo, hi = box["min"], box["max"]
        if not all(lo[i] < hi[i] for i in range(3)):
            problems.append(document.problem(("safety", "box"), f"min {lo} must be below max {hi} "
                                             f"on every axis"))
            return problems
        inside = SafetyBox(tuple(lo), tuple(hi))
        places: list[tuple[JsonPath, str, Any]] = [
            (("arms", n, "home"), f"home of arm '{n}'", a["home"]) for n, a in data["arms"].items()]
        places += [(("bins", n, "position"), f"bin '{n}'", b["position"]) for n, b in data["bins"].items()]
        for path, what, point in places:
            if not inside.contains(tuple(point)):
                problems.append(document.problem(path, f"{what} {point} lies outside the safety box "
                                                 f"{lo}..{hi}"))
    return problems


def _emulation_problems(document: Document) -> list[Problem]:
    """An ``emulation`` block is for emulated controllers: every arm's controller at a loopback address."""
    if "emulation" not in document.data:
        return []
    remote = [f"{name} ({arm['controller']['ip']})" if "controller" in arm else f"{name} (no controller)"
              for name, arm in document.data["arms"].items()
              if "controller" not in arm or not _is_loopback(str(arm["controller"]["ip"]))]
    if not remote:
        return []
    return [document.problem(("emulation",), f"emulation is for a cell of emulated controllers, every one at a "
                                             f"loopback address (127.0.0.0/8); not so: {', '.join(remote)}")]


def _is_loopback(address: str) -> bool:
    try:
        return ipaddress.IPv4Address(address).is_loopback
    except ValueError:
        return False


def _io_point(raw: Mapping[str, Any] | None) -> IOPoint | None:
    return None if raw is None else IOPoint(raw["bus"], raw["ionum"])


def _controller(raw: Mapping[str, Any] | None) -> Controller | None:
    """The typed controller of one arm's (validated) cell entry."""
    if raw is None:
        return None
    io = raw.get("io", {})
    driver = io.get("screwdriver")
    screwdriver = None if driver is None else ScrewdriverIO(
        _io_point(driver["run"]), _io_point(driver["reverse"]), _io_point(driver.get("alarm")),  # type: ignore[arg-type]
        _io_point(driver.get("release")), driver.get("release_pulse", 0.3))
    vacuum = None if "vacuum" not in io else VacuumIO(io["vacuum"].get("hardware_version", 1),
                                                     io["vacuum"].get("timeout", 3.0),
                                                     io["vacuum"].get("carried_mass", 0.7))
    heater = None if "heater" not in io else HeaterIO(_io_point(io["heater"]["output"]),  # type: ignore[arg-type]
                                                       io["heater"]["max_temperature"])
    force = raw.get("force", {"source": "ft_sensor"})
    return Controller(
        ip=raw["ip"], tcp_offset=tuple(raw["tcp_offset"]),
        payload_mass=raw["payload"]["mass"], payload_center=tuple(raw["payload"]["center"]),
        base_yaw=raw.get("base_yaw", 0.0),
        tool_orientation=tuple(raw.get("tool_orientation", (180.0, 0.0, 0.0))),
        collision_sensitivity=raw.get("collision_sensitivity", 3), reduced_speed=raw.get("reduced_speed"),
        force=ForceSensing(force["source"], force.get("amps_per_newton"), force.get("step", 0.00025)),
        screwdriver=screwdriver, vacuum=vacuum, heater=heater)


def load_cell(path_or_name: str | Path = DEFAULT_CELL, *, display_name: str | None = None) -> Cell:
    """A validated cell file (by path, or the name of a bundled cell)."""
    file = locate_cell(path_or_name)
    document = load_checked(file, CELL, display_name=display_name or display_path(file))
    problems = _cell_problems(document)
    calibration, calibration_problems = read_cell_calibration(document, file)
    problems += calibration_problems
    if problems:
        raise InvalidInputError(problems)
    data = document.data
    arms = {}
    for name, raw in data["arms"].items():
        tool = raw["tool"]
        arms[name] = calibrated_arm(Arm(name, raw["model"], frozenset(raw["capabilities"]), tuple(raw["base"]),
                         raw["reach"], raw["speed"], raw["acceleration"], tuple(raw["home"]),
                         Tool(tool["name"], tool["radius"], tool["length"], tool.get("rpm")),
                         tuple(raw.get("cameras", ())), _controller(raw.get("controller")),
                         raw.get("mounted_tool")), calibration)
    rack = data.get("tool_rack")
    return Cell(
        name=data["name"],
        arms=frozen_map(arms),
        bins=frozen_map({k: tuple(v["position"]) for k, v in data["bins"].items()}),
        cameras=frozen_map({k: v["kind"] for k, v in data.get("cameras", {}).items()}),
        margin=data["safety"]["margin"],
        max_speed=data["safety"].get("max_speed"),
        holder=tuple(data.get("device_holder", {}).get("position", (0.0, 0.0, 0.0))),
        source=document.file,
        box=None if "box" not in data["safety"] else SafetyBox(tuple(data["safety"]["box"]["min"]),
                                                               tuple(data["safety"]["box"]["max"])),
        watchdog=data["safety"].get("watchdog", 30.0),
        tool_rack=None if rack is None else ToolRack(rack["change_time"], frozen_map({
            name: RackTool(name, tuple(tool["position"]), frozenset(tool["arms"]))
            for name, tool in rack["tools"].items()})),
        calibration=calibration.file if calibration else None,
        time_scale=data.get("emulation", {}).get("time_scale", 1.0),
        emulated="emulation" in data,
        contact_speed=data["safety"].get("contact_speed", 0.02),
        rehearsal_height=data["safety"].get("rehearsal_height"),
    )


def check_pack_against_cell(pack: Pack, cell: Cell) -> list[tuple[JsonPath, str]]:
    """What the pack asks of a cell that this cell cannot give, located in the pack (empty: they fit)."""
    found: list[tuple[JsonPath, str]] = []
    arms = ", ".join(f"{a.name} [{', '.join(sorted(a.capabilities))}]" for a in cell.arms.values())
    for template in pack.templates.values():
        path: JsonPath = ("templates", template.name)
        if not cell.arms_with(template.capability):
            found.append(((*path, "capability"), f"template '{template.name}' needs capability "
                          f"'{template.capability}', which no arm of cell '{cell.name}' has (arms: {arms})"))
        if template.hold:
            holders = {a.name for a in cell.arms_with(template.hold.capability)}
            operators = {a.name for a in cell.arms_with(template.capability)}
            if not any(h != o for h in holders for o in operators):
                found.append(((*path, "hold"), f"template '{template.name}' needs a second arm with "
                              f"'{template.hold.capability}' to hold while another operates; cell "
                              f"'{cell.name}' has none (arms: {arms})"))
        found += _tool_misfits(template, cell, path, arms)
        found += _heater_misfits(template, cell, path)
        found += _fallback_misfits(pack, cell, (*path, "fallbacks"), template.name, template.fallbacks, arms)
        for i, step in enumerate(template.steps):
            camera = step.params.get("camera")
            if camera and not any(camera in a.cameras for a in cell.arms_with(template.capability)):
                found.append(((*path, "steps", i, "camera"), f"template '{template.name}' uses camera "
                              f"'{camera}', which no arm with '{template.capability}' carries in cell "
                              f"'{cell.name}'"))
    for label in pack.labels.values():
        for name, listed in label.fallbacks.items():
            found += _fallback_misfits(pack, cell, ("labels", label.name, "fallbacks", name), name, listed, arms)
    for name in pack.bins:
        if name not in cell.bins:
            found.append((("bins", name), missing_bin(name, cell.name, cell.bins)))
    return found


def _fallback_misfits(pack: Pack, cell: Cell, path: JsonPath, owner: str, fallbacks: Sequence[Fallback],
                      arms: str) -> list[tuple[JsonPath, str]]:
    """Each fallback (of the list at ``path``, for template ``owner``) whose template's capability no arm has."""
    found: list[tuple[JsonPath, str]] = []
    for i, fallback in enumerate(fallbacks):
        needed = pack.templates[fallback.use].capability
        if not cell.arms_with(needed):
            found.append(((*path, i, "use"), f"fallback '{fallback.use}' of template '{owner}' needs capability "
                          f"'{needed}', which no arm of cell '{cell.name}' has (arms: {arms})"))
    return found


def missing_bin(name: str, cell_name: str | None, bins: Mapping[str, Vec3]) -> str:
    """The one sentence for a pack bin the cell gives no pose, listing the bins it has."""
    where = f"cell '{cell_name}'" if cell_name else "the cell"
    return (f"bin '{name}' has no pose in {where}{did_you_mean(name, bins)} "
            f"(its bins: {', '.join(sorted(bins)) or 'none'})")


def _heater_misfits(template: Template, cell: Cell, path: JsonPath) -> list[tuple[JsonPath, str]]:
    """On a cell of real controllers, every ``heat`` step has an arm with the template's capability
    and a heater wired (``io.heater``) that reaches the step's temperature."""
    real = [a for a in cell.arms_with(template.capability) if a.controller is not None]
    if not real:
        return []  # a simulated cell: the sim and the kinematic executor heat without wiring
    heaters = [a.controller.heater for a in real if a.controller is not None and a.controller.heater is not None]
    found = []
    for i, step in enumerate(template.steps):
        if step.primitive != "heat":
            continue
        names = ", ".join(a.name for a in real)
        if not heaters:
            found.append(((*path, "steps", i, "primitive"), f"template '{template.name}' heats, but no arm with "
                          f"'{template.capability}' in cell '{cell.name}' ({names}) has a heater wired; give its "
                          f"controller one (io: {{heater: {{output: {{bus: tool, ionum: 2}}, max_temperature: "
                          f"150}}}}) or leave the heat step out: the xarm executor does not heat without one"))
            continue
        hottest = max(h.max_temperature for h in heaters)
        if float(step.params["temperature"]) > hottest:
            found.append(((*path, "steps", i, "temperature"), f"template '{template.name}' heats to "
                          f"{step.params['temperature']:g} °C, but the hottest heater of an arm with "
                          f"'{template.capability}' in cell '{cell.name}' reaches {hottest:g} °C; heat to at most "
                          f"{hottest:g} °C"))
    return found


def _tool_misfits(template: Template, cell: Cell, path: JsonPath, arms: str) -> list[tuple[JsonPath, str]]:
    """Every tool a template needs or changes to is in the rack, for an arm with its capability (a
    hold's tool, for an arm with the hold's capability)."""
    wanted: list[tuple[JsonPath, str, str]] = []
    if template.tool:
        wanted.append(((*path, "tool"), template.tool, template.capability))
    wanted += [((*path, "steps", i, "tool"), step.params["tool"], template.capability)
               for i, step in enumerate(template.steps) if step.primitive == "tool_change"]
    if template.hold is not None and template.hold.tool is not None:
        wanted.append(((*path, "hold", "tool"), template.hold.tool, template.hold.capability))
    rack = cell.tool_rack
    found = []
    for where, tool, capability in wanted:
        if rack is None or tool not in rack.tools:
            tools = ", ".join(rack.tools) if rack else "none: it has no tool_rack"
            found.append((where, f"template '{template.name}' needs tool '{tool}', which is not in the tool "
                          f"rack of cell '{cell.name}'{did_you_mean(tool, rack.tools if rack else ())} "
                          f"(tools: {tools})"))
        elif not any(cell.can_mount(a.name, tool) for a in cell.arms_with(capability)):
            found.append((where, f"template '{template.name}' needs tool '{tool}' on an arm with "
                          f"'{capability}', but cell '{cell.name}' mounts it only on "
                          f"{', '.join(sorted(rack.tools[tool].arms))} (arms: {arms})"))
    return found
