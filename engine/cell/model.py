"""The robot cell as frozen, typed objects: arms, capabilities, tools, controllers, bins, cameras
and safety margins."""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from engine.geometry import Vec3


@dataclass(frozen=True, slots=True)
class Tool:
    name: str
    radius: float
    length: float
    rpm: float | None = None


@dataclass(frozen=True, slots=True)
class IOPoint:
    """One digital line: ``tool`` (end-effector GPIO) or ``controller`` (control-box GPIO)."""

    bus: str
    ionum: int


@dataclass(frozen=True, slots=True)
class ScrewdriverIO:
    run: IOPoint
    reverse: IOPoint                # 1 loosens, 0 tightens
    alarm: IOPoint | None = None    # input: 1 when the driver slips or faults
    release: IOPoint | None = None  # output pulsed to let go of a captured screw
    release_pulse: float = 0.3


@dataclass(frozen=True, slots=True)
class VacuumIO:
    hardware_version: int = 1
    timeout: float = 3.0
    carried_mass: float = 0.7  # kg added to the payload while the cup holds a part (a 3.5-inch drive)


@dataclass(frozen=True, slots=True)
class HeaterIO:
    """A heater on the tool (a hot-air nozzle or a heated pad): on while ``output`` is 1; it brings a
    part to at most ``max_temperature`` (°C)."""

    output: IOPoint
    max_temperature: float


@dataclass(frozen=True, slots=True)
class ForceSensing:
    source: str                        # "ft_sensor" | "joint_current"
    amps_per_newton: float | None = None
    step: float = 0.00025              # m between two readings in a guarded move


@dataclass(frozen=True, slots=True)
class Controller:
    """An arm's xArm control box (metres and degrees; the executor converts to millimetres)."""

    ip: str
    tcp_offset: tuple[float, float, float, float, float, float]
    payload_mass: float
    payload_center: Vec3
    base_yaw: float = 0.0
    tool_orientation: Vec3 = (180.0, 0.0, 0.0)
    collision_sensitivity: int = 3
    reduced_speed: float | None = None
    force: ForceSensing = ForceSensing("ft_sensor")
    screwdriver: ScrewdriverIO | None = None
    vacuum: VacuumIO | None = None
    heater: HeaterIO | None = None


@dataclass(frozen=True, slots=True)
class SafetyBox:
    lo: Vec3
    hi: Vec3

    def contains(self, p: Vec3) -> bool:
        return all(self.lo[i] <= p[i] <= self.hi[i] for i in range(3))


@dataclass(frozen=True, slots=True)
class Arm:
    name: str
    model: str
    capabilities: frozenset[str]
    base: Vec3
    reach: float
    speed: float
    acceleration: float
    home: Vec3
    tool: Tool
    cameras: tuple[str, ...] = ()
    controller: Controller | None = None
    mounted_tool: str | None = None  # the rack tool on the arm when a run starts


@dataclass(frozen=True, slots=True)
class RackTool:
    name: str
    position: Vec3
    arms: frozenset[str]


@dataclass(frozen=True)
class ToolRack:
    """Tools an arm can swap; ``change_time`` is spent at the rack, the travel comes on top."""

    change_time: float
    tools: Mapping[str, RackTool]

    def slots(self) -> dict[str, Vec3]:
        return {name: tool.position for name, tool in self.tools.items()}


@dataclass(frozen=True)
class Cell:
    name: str
    arms: Mapping[str, Arm]
    bins: Mapping[str, Vec3]
    cameras: Mapping[str, str]  # camera name -> kind
    margin: float
    max_speed: float | None
    holder: Vec3
    source: str = ""
    box: SafetyBox | None = None  # every real-arm target must lie in it
    watchdog: float = 30.0        # s without progress before a real-arm run stops
    tool_rack: ToolRack | None = None
    calibration: str | None = None  # the calibration file the arm bases come from
    time_scale: float = 1.0  # emulated controllers only: their clocks run this many times faster than the wall's
    emulated: bool = False  # an ``emulation`` block: every controller is an emulator at a loopback address
    contact_speed: float = 0.02  # m/s of a real arm's move into contact whose step gives no speed
    rehearsal_height: float | None = None  # m above the holder every rehearsed motion stays (--rehearse)

    def tool_slots(self) -> dict[str, Vec3]:
        """Each rack tool's slot (empty without a rack)."""
        return self.tool_rack.slots() if self.tool_rack else {}

    def can_mount(self, arm: str, tool: str) -> bool:
        rack = self.tool_rack
        return rack is not None and tool in rack.tools and arm in rack.tools[tool].arms

    def arms_with(self, capability: str) -> list[Arm]:
        return [arm for arm in self.arms.values() if capability in arm.capabilities]

    @property
    def capabilities(self) -> frozenset[str]:
        return frozenset().union(*(arm.capabilities for arm in self.arms.values()))
