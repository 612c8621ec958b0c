"""A stand-in for ``xarm.wrapper.XArmAPI`` at the controller boundary, and the world it touches.

FakeXArm answers the methods the xarm executor uses, with the SDK's signatures and its real
return codes (``APIState``, controller error codes from the SDK's tables). It tracks the pose,
honours ``wait=`` (a move or pause with ``wait=True`` takes its time, scaled by ``time_scale``,
and ends early when the arm is stopped), and models what the tools meet: parts are flat
surfaces at their observed height, so a guarded seat feels a rising force, a spinning loosening
driver captures the screw it is seated on, and the vacuum gripper holds what lies under its cup.
Faults are the controller's own: a collision (C31), a joint limit (C23), a lost connection, a
vacuum that never reaches pressure (API code 41), a stuck part, a slipping driver, a stall.

``egrap xarm dry-run`` uses it as the recorder: every call lands in ``FakeWorld.calls``.
Unlike the SDK's own simulation mode (which answers 0 to every GPIO and vacuum call), the tools
here can fail.
"""
from __future__ import annotations

import math
import threading
import time
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

from engine.cell.model import Arm, Cell, IOPoint
from engine.geometry import Footprint, Vec3
from engine.pack.model import Pack
from engine.scene.model import Scene
from engine.scene.sides import split_by_side
from executors.xarm import sdk
from executors.xarm.fake_faults import FAULTS

STIFFNESS = 10_000.0    # N/m: a part pushed on by the tool
STUCK_STIFFNESS = 2_000.0  # N/m: a held part that something still fastens
GRIP_REACH = 0.010      # m: the suction cup's bellows reach this far down to a surface
CRUSH = 0.005           # m pressed into a part: the controller's collision detection trips
BODY_MARGIN = 0.03      # m the device body extends beyond its outermost part
COLLISION_ERROR, JOINT_LIMIT_ERROR = 31, 23


@dataclass
class Surface:
    name: str
    side: str | None  # None: present whichever side is up (the device body)
    footprint: Footprint
    z: float


@dataclass
class Call:
    arm: str
    name: str
    args: tuple[Any, ...]
    kwargs: dict[str, Any]

    def __str__(self) -> str:
        shown = [_show(a) for a in self.args] + [f"{k}={_show(v)}" for k, v in self.kwargs.items()]
        return f"{self.arm}: {self.name}({', '.join(shown)})"


def _show(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.3f}".rstrip("0").rstrip(".") if value != int(value) else str(int(value))
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(_show(v) for v in value) + "]"
    return repr(value)


class FakeWorld:
    """The surfaces both fake arms touch, which side of the device is up, and every call made."""

    def __init__(self, surfaces: Iterable[Surface] = (), side_up: str = "top"):
        self.surfaces = list(surfaces)
        self.side_up = side_up
        self.removed: set[str] = set()
        self.taken: dict[str, tuple[float, float]] = {}  # surface -> where it was picked up
        self.stuck: set[str] = set()
        self.calls: list[Call] = []
        self.lock = threading.RLock()

    @classmethod
    def from_scene(cls, scene: Scene, pack: Pack) -> FakeWorld:
        """Each observed part as a surface at its height, plus the device body under each side."""
        surfaces = []
        for side, parts in split_by_side(pack, scene.instances).items():
            for part in parts:
                surfaces.append(Surface(part.id, side, part.footprint, part.position[2]))
            lo = [min(p.footprint.bbox[i] for p in parts) - BODY_MARGIN for i in (0, 1)]
            hi = [max(p.footprint.bbox[i] for p in parts) + BODY_MARGIN for i in (2, 3)]
            surfaces.append(Surface(f"device_body_{side}", side, Footprint.polygon(
                [(lo[0], lo[1]), (hi[0], lo[1]), (hi[0], hi[1]), (lo[0], hi[1])]),
                min(p.position[2] for p in parts)))
        return cls(surfaces, scene.side or "top")

    def top_at(self, x: float, y: float) -> Surface | None:
        """The highest surface present under (x, y); parts before the body at equal height."""
        with self.lock:
            found = [s for s in self.surfaces if s.side in (None, self.side_up) and s.name not in self.removed
                     and s.name not in self.taken and s.footprint.distance_outside((x, y)) == 0]
        return max(found, key=lambda s: (s.z, not s.name.startswith("device_body")), default=None)

    def take(self, surface: Surface, x: float, y: float) -> None:
        with self.lock:
            self.taken[surface.name] = (x, y)

    def put_down(self, surface: Surface, x: float, y: float, flipped: bool) -> None:
        """Let go of ``surface`` at (x, y): back in place if near where it was picked up, else gone
        (into a bin)."""
        with self.lock:
            picked_at = self.taken.pop(surface.name)
            if math.dist(picked_at, (x, y)) > 0.02:
                self.removed.add(surface.name)
            elif flipped:
                self.side_up = "bottom" if self.side_up == "top" else "top"

    def record(self, arm: str, name: str, args: tuple[Any, ...], kwargs: dict[str, Any]) -> None:
        with self.lock:
            self.calls.append(Call(arm, name, args, kwargs))


@dataclass
class Injection:
    kind: str
    after_moves: int = 0  # fires on the first move command after this many


@dataclass
class _Tools:
    outputs: dict[tuple[str, int], int] = field(default_factory=dict)
    spinning: bool = False
    held: Surface | None = None
    held_from_z: float = 0.0
    turned: float = 0.0  # degrees the held item was turned about x or y


class FakeXArm:
    """One arm's controller: the XArmAPI methods the executor calls, with the SDK's codes."""

    def __init__(self, port: str | None = None, is_radian: bool = False, do_not_open: bool = False, *,
                 world: FakeWorld, arm: Arm, time_scale: float = 0.0, version: str = "v2.5.0"):
        self.port, self.is_radian = port, is_radian
        self.world, self.arm, self.time_scale, self.version = world, arm, time_scale, version
        self._connected = False
        self.error_code = self.warn_code = 0
        self.state, self.mode, self.enabled = 4, 0, False
        x, y, z = self._to_arm_mm(arm.home)
        orientation = arm.controller.tool_orientation if arm.controller else (180.0, 0.0, 0.0)
        self.pose = [x, y, z, *orientation]
        self.tools = _Tools()
        self.injections: list[Injection] = []
        self.moves = 0
        self._zero = 0.0
        self._slipped = False
        self.reduced, self.reduced_speed = False, 0.0
        if not do_not_open:
            self.connect()

    # -- faults ----------------------------------------------------------------------------------
    def inject(self, kind: str, after_moves: int = 0) -> None:
        if kind not in FAULTS:
            raise ValueError(f"unknown fault '{kind}' (faults: {', '.join(FAULTS)})")
        if kind == "stuck":
            raise ValueError("a stuck part is the world's: add its name to FakeWorld.stuck")
        self.injections.append(Injection(kind, after_moves))

    def _due(self, kind: str) -> bool:
        for injection in self.injections:
            if injection.kind == kind and self.moves > injection.after_moves:
                self.injections.remove(injection)
                return True
        return False

    # -- frames and physics (the fake's own, independent of the executor's) ----------------------
    def _to_arm_mm(self, p: Vec3) -> Vec3:
        yaw = math.radians(self.arm.controller.base_yaw if self.arm.controller else 0.0)
        d = [p[i] - self.arm.base[i] for i in range(3)]
        return (1000 * (math.cos(yaw) * d[0] + math.sin(yaw) * d[1]),
                1000 * (-math.sin(yaw) * d[0] + math.cos(yaw) * d[1]), 1000 * d[2])

    def tip(self) -> Vec3:
        """The tool centre point in the world frame (m)."""
        yaw = math.radians(self.arm.controller.base_yaw if self.arm.controller else 0.0)
        x, y, z = (v / 1000 for v in self.pose[:3])
        return (self.arm.base[0] + math.cos(yaw) * x - math.sin(yaw) * y,
                self.arm.base[1] + math.sin(yaw) * x + math.cos(yaw) * y, self.arm.base[2] + z)

    def _push(self) -> float:
        """Axial force on the tool now (N)."""
        x, y, z = self.tip()
        held = self.tools.held
        if held is not None:
            stuck = held.name in self.world.stuck
            return STUCK_STIFFNESS * max(0.0, z - self.tools.held_from_z) if stuck else 0.0
        under = self.world.top_at(x, y)
        return STIFFNESS * max(0.0, under.z - z) if under else 0.0

    def _sleep(self, seconds: float) -> bool:
        """Wait ``seconds`` (scaled); False if the arm was stopped meanwhile."""
        end = time.monotonic() + seconds * self.time_scale
        while time.monotonic() < end:
            if self.state == 4 or not self._connected:
                return False
            time.sleep(min(0.002, max(0.0, end - time.monotonic())))
        return self.state != 4

    def _log(self, name: str, *args: Any, **kwargs: Any) -> None:
        self.world.record(self.arm.name, name, args, kwargs)

    def _gate(self, ready: bool = False) -> int:
        if not self._connected:
            return sdk.APIState.NOT_CONNECTED
        if self.error_code:
            return sdk.APIState.HAS_ERROR
        if ready and (self.state == 4 or not self.enabled):
            return sdk.APIState.NOT_READY
        return 0

    def _fault(self, error: int) -> int:
        self.error_code, self.state = error, 4
        self.tools.spinning = False
        return sdk.APIState.HAS_ERROR

    # -- connection and state --------------------------------------------------------------------
    @property
    def connected(self) -> bool:
        return self._connected

    def connect(self, port: str | None = None, baudrate: Any = None, timeout: Any = None, axis: Any = None,
                **kwargs: Any) -> None:
        self._log("connect")
        self._connected = True

    def disconnect(self) -> None:
        self._log("disconnect")
        self._connected = False

    def get_version(self) -> tuple[int, str]:
        self._log("get_version")
        return (self._gate(), self.version)

    def get_state(self) -> tuple[int, int]:
        self._log("get_state")
        code = sdk.APIState.NOT_CONNECTED if not self._connected else 0
        return (code, self.state)

    def get_err_warn_code(self, show: bool = False, lang: str = "en") -> tuple[int, list[int]]:
        self._log("get_err_warn_code")
        return (sdk.APIState.NOT_CONNECTED if not self._connected else 0, [self.error_code, self.warn_code])

    def clean_error(self) -> int:
        self._log("clean_error")
        if not self._connected:
            return sdk.APIState.NOT_CONNECTED
        self.error_code = 0
        return 0

    def clean_warn(self) -> int:
        self._log("clean_warn")
        if not self._connected:
            return sdk.APIState.NOT_CONNECTED
        self.warn_code = 0
        return 0

    def motion_enable(self, enable: bool = True, servo_id: int | None = None) -> int:
        self._log("motion_enable", enable=enable)
        code = self._gate()
        if code == 0:
            self.enabled = bool(enable)
        return code

    def set_mode(self, mode: int = 0, detection_param: int = 0) -> int:
        self._log("set_mode", mode)
        code = self._gate()
        if code == 0:
            self.mode = mode
        return code

    def set_state(self, state: int = 0) -> int:
        self._log("set_state", state)
        code = self._gate() if state == 0 else (0 if self._connected else sdk.APIState.NOT_CONNECTED)
        if code == 0:
            self.state = 2 if state == 0 else state  # 2: ready, waiting for a command
            if state == 4:
                self.tools.spinning = False
        return code

    def emergency_stop(self) -> None:
        self._log("emergency_stop")
        if self._connected:
            self.state = 4
            self.tools.spinning = False

    # -- settings --------------------------------------------------------------------------------
    def set_tcp_offset(self, offset: list[float], is_radian: bool | None = None, wait: bool = True,
                       **kwargs: Any) -> int:
        self._log("set_tcp_offset", list(offset), is_radian=is_radian, wait=wait)
        return self._gate()

    def set_tcp_load(self, weight: float, center_of_gravity: list[float], wait: bool = False, **kwargs: Any) -> int:
        self._log("set_tcp_load", weight, list(center_of_gravity), wait=wait)
        return self._gate()

    def set_collision_sensitivity(self, value: int, wait: bool = True) -> int:
        self._log("set_collision_sensitivity", value)
        return self._gate() if 0 <= value <= 5 else sdk.APIState.PARAM_ERROR

    def set_reduced_max_tcp_speed(self, speed: float) -> int:
        self._log("set_reduced_max_tcp_speed", speed)
        self.reduced_speed = speed
        return self._gate()

    def set_reduced_mode(self, on: bool) -> int:
        self._log("set_reduced_mode", on)
        self.reduced = bool(on)
        return self._gate()

    def set_ft_sensor_enable(self, on_off: int) -> int:
        self._log("set_ft_sensor_enable", on_off)
        return self._gate()

    def set_ft_sensor_zero(self) -> int:
        self._log("set_ft_sensor_zero")
        self._zero = self._push()
        return self._gate()

    def get_ft_sensor_data(self, is_raw: bool = False) -> tuple[int, list[float]]:
        self._log("get_ft_sensor_data")
        return (self._gate(), [0.0, 0.0, self._push() - self._zero, 0.0, 0.0, 0.0])

    @property
    def currents(self) -> list[float]:
        """Joint currents (A): a resting 0.4 A per joint plus the tool force's share."""
        force = self._push()
        scale = (self.arm.controller.force.amps_per_newton or 0.0) if self.arm.controller else 0.0
        dof = 6
        return [0.4 + scale * force / dof] * dof

    # -- motion ----------------------------------------------------------------------------------
    def get_position(self, is_radian: bool | None = None) -> tuple[int, list[float]]:
        self._log("get_position")
        return (0 if self._connected else sdk.APIState.NOT_CONNECTED, list(self.pose))

    def set_position(self, x: float | None = None, y: float | None = None, z: float | None = None,
                     roll: float | None = None, pitch: float | None = None, yaw: float | None = None,
                     radius: float | None = None, speed: float | None = None, mvacc: float | None = None,
                     mvtime: float | None = None, relative: bool = False, is_radian: bool | None = None,
                     wait: bool = False, timeout: float | None = None, **kwargs: Any) -> int:
        self._log("set_position", *(round(v, 3) if v is not None else None for v in (x, y, z, roll, pitch, yaw)),
                  speed=speed, mvacc=mvacc, wait=wait)
        code = self._gate(ready=True)
        if code:
            return code
        self.moves += 1
        if self._due("lost_connection"):
            self._connected = False
            return sdk.APIState.NOT_CONNECTED
        if self._due("joint_limit"):
            return self._fault(JOINT_LIMIT_ERROR)
        if self._due("stall"):
            while self.state != 4 and self._connected:
                time.sleep(0.005)
            return sdk.APIState.EMERGENCY_STOP
        target = [v if v is not None else self.pose[i] for i, v in enumerate((x, y, z, roll, pitch, yaw))]
        start = list(self.pose)
        distance = math.dist(start[:3], target[:3])
        mm_s = min(speed or 100.0, self.reduced_speed if self.reduced else math.inf)
        seconds = distance / mm_s + (mm_s / mvacc if mvacc else 0.0) if distance else 0.1
        if self._due("collision"):
            self.pose[:3] = [(a + b) / 2 for a, b in zip(start[:3], target[:3], strict=True)]
            self._sleep(seconds / 2)
            return self._fault(COLLISION_ERROR)
        if self.tools.held is not None:
            turn = abs(target[3] - start[3]) + abs(target[4] - start[4])
            self.tools.turned += min(turn, 360 - turn)
        if wait and not self._sleep(seconds):
            self.pose[:3] = [(a + b) / 2 for a, b in zip(start[:3], target[:3], strict=True)]
            return sdk.APIState.EMERGENCY_STOP
        self.pose = target
        if self._push() > STIFFNESS * CRUSH and self.tools.held is None:
            return self._fault(COLLISION_ERROR)
        return 0

    def set_pause_time(self, sltime: float, wait: bool = False) -> int:
        self._log("set_pause_time", sltime, wait=wait)
        code = self._gate()
        if code == 0 and wait and not self._sleep(sltime):
            return sdk.APIState.EMERGENCY_STOP
        return code

    # -- I/O and tools ---------------------------------------------------------------------------
    def set_tgpio_digital(self, ionum: int, value: int, delay_sec: float | None = None, sync: bool = True) -> int:
        self._log("set_tgpio_digital", ionum, value)
        return self._write("tool", ionum, value)

    def set_cgpio_digital(self, ionum: int, value: int, delay_sec: float | None = None, sync: bool = True) -> int:
        self._log("set_cgpio_digital", ionum, value)
        return self._write("controller", ionum, value)

    def get_tgpio_digital(self, ionum: int | None = None) -> tuple[int, Any]:
        self._log("get_tgpio_digital", ionum)
        return (self._gate(), self._input("tool", ionum))

    def get_cgpio_digital(self, ionum: int | None = None) -> tuple[int, Any]:
        self._log("get_cgpio_digital", ionum)
        return (self._gate(), self._input("controller", ionum))

    def _input(self, bus: str, ionum: int | None) -> int:
        driver = self.arm.controller.screwdriver if self.arm.controller else None
        alarm = driver is not None and driver.alarm == IOPoint(bus, ionum if ionum is not None else -1)
        return int(alarm and self._slipped)

    def _write(self, bus: str, ionum: int, value: int) -> int:
        code = self._gate()
        if code:
            return code
        self.tools.outputs[(bus, ionum)] = value
        driver = self.arm.controller.screwdriver if self.arm.controller else None
        if driver is None:
            return 0
        line = IOPoint(bus, ionum)
        if line == driver.run:
            if value:
                self.tools.spinning = True
                self._slipped = self._due("slip")
            elif self.tools.spinning:
                self.tools.spinning = False
                loosening = self.tools.outputs.get((driver.reverse.bus, driver.reverse.ionum), 0) == 1
                x, y, z = self.tip()
                under = self.world.top_at(x, y)
                if loosening and not self._slipped and under is not None and z < under.z:
                    self._hold(under)  # the screw comes out, captured at the bit
        elif line == driver.release and value and self.tools.held is not None:
            self._let_go()
        return 0

    def _hold(self, surface: Surface) -> None:
        self.world.take(surface, *self.tip()[:2])
        self.tools.held, self.tools.held_from_z, self.tools.turned = surface, self.tip()[2], 0.0

    def _let_go(self) -> None:
        held, self.tools.held = self.tools.held, None
        if held is not None:
            x, y, _ = self.tip()
            self.world.put_down(held, x, y, flipped=abs(self.tools.turned % 360 - 180) < 1)

    def set_vacuum_gripper(self, on: bool, wait: bool = False, timeout: float = 3, delay_sec: float | None = None,
                           sync: bool = True, hardware_version: int = 1) -> int:
        self._log("set_vacuum_gripper", on, wait=wait, timeout=timeout, hardware_version=hardware_version)
        code = self._gate()
        if code:
            return code
        first, second = (0, 1) if hardware_version == 1 else (3, 4)
        self.tools.outputs[("tool", first)], self.tools.outputs[("tool", second)] = (1, 0) if on else (0, 1)
        if not on:
            self._let_go()
            return 0
        x, y, z = self.tip()
        under = self.world.top_at(x, y)
        if not self._due("no_vacuum") and under is not None and 0 <= z - under.z <= GRIP_REACH \
                and self.tools.held is None:
            self._hold(under)
            return 0
        if wait:
            self._sleep(timeout)
            return sdk.APIState.SUCTION_CUP_TOUT
        return 0

    def get_vacuum_gripper(self, hardware_version: int = 1) -> tuple[int, int]:
        self._log("get_vacuum_gripper", hardware_version=hardware_version)
        first = 0 if hardware_version == 1 else 3
        if self.tools.outputs.get(("tool", first), 0) != 1:
            return (self._gate(), -1)
        return (self._gate(), 1 if self.tools.held is not None else 0)


def fake_cell(cell: Cell, world: FakeWorld, time_scale: float = 0.0) -> dict[str, FakeXArm]:
    """One unconnected FakeXArm per arm of ``cell``, all touching ``world``."""
    return {name: FakeXArm(arm.controller.ip if arm.controller else None, do_not_open=True, world=world, arm=arm,
                           time_scale=time_scale) for name, arm in cell.arms.items()}
