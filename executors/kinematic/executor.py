"""Durations from the templates and the cell; outcomes from seeded, configurable fault rates.

Travel takes a trapezoidal velocity profile (the step's speed, capped by the
arm's and the cell's limits, and the arm's acceleration); each primitive adds
its own time (rotation, visual-servo iterations, flip, the lever of a pry, a
gripper closing, a tool change at the rack, turning the tool to a new
orientation) and its dwell. Every number this executor reports is simulated,
never measured.

The device it is given (``load_device``, with a device model's relations where
there is one) is its ground truth: lifting a part (a ``lift``, or a ``place`` of
a picked part) that a fastener still in place holds ends in a resistance stop,
as on the real cell (see ``device``); so does prying it open or pulling it while
one holds it. An action that carries its part to a bin takes it out; one that
does not may undo a fastener in place (a screw loosened, a connector unplugged),
which stays, in its new state, and holds nothing more. A glued part's adhesive resists a lift, pry
or pull of it as a fastener does, until a ``cut`` while the glue is soft from a ``heat`` lets it go
(a cut of hard glue ends in a resistance stop at the cut) or a ``pull`` draws its pull tabs out.
"""
from __future__ import annotations

import math
import random
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING, Any

from engine.actions.factory import Action, ResolvedStep
from engine.actions.travel import move_time, step_speed
from engine.cell.model import Arm, Cell
from engine.errors import EgrapError
from engine.fault_rates import parse_rates
from engine.geometry import IDENTITY, Vec3, angle_between
from engine.loop.verdict import DeviceTruth, PartLeft
from engine.pack.model import Pack
from engine.pack.primitives import CORE_PRIMITIVES
from engine.protocols.executor import DiscreteEventExecutor
from engine.protocols.plugins import check_options
from engine.records import FailureReason, Outcome
from engine.scene.model import PartInstance
from executors.kinematic.device import Fastening, KinematicDevice
from sim.adhesive import GlueJoint

if TYPE_CHECKING:  # a journal is replayed into it; building one needs neither the journal nor the scheduler
    from engine.loop.journal import JournalState

TRUTH = "the simulator's ground truth: the kinematic executor's device (simulated, not perception)"
# which primitive a failure reason can strike
_FAULT_SITES: dict[str, FailureReason] = {
    "seat": FailureReason.FAILED_ENGAGEMENT,
    "rotate": FailureReason.SLIP,
    "pick": FailureReason.LOST_SUCTION,
    "lift": FailureReason.RESISTANCE_STOP,
    "pry": FailureReason.RESISTANCE_STOP,
    "pull": FailureReason.RESISTANCE_STOP,
    "grasp": FailureReason.SLIP,
}
_MOVES_THE_PART = ("lift", "pry", "pull")  # steps that meet a fastener still holding the part


@dataclass(frozen=True)
class FaultRates:
    """Probability that one execution of the named primitive fails with the matching reason."""

    failed_engagement: float = 0.0  # at seat
    slip: float = 0.0               # at rotate and grasp
    lost_suction: float = 0.0       # at pick
    resistance_stop: float = 0.0    # at lift, pry and pull

    def rate(self, reason: FailureReason) -> float:
        return float(getattr(self, reason.value, 0.0))


@dataclass(frozen=True)
class KinematicSettings:
    seed: int = 0
    faults: FaultRates = FaultRates()
    # scripted faults for what-if runs and tests: "part/template" -> outcome of each run of that
    # action, first run first (None = success); runs beyond the script succeed
    scripted: Mapping[str, Sequence[str | None]] = field(default_factory=dict)
    # parts the camera first sees when an action succeeds: "part/template" -> instances
    reveals: Mapping[str, Sequence[PartInstance]] = field(default_factory=dict)
    # labels of these pack categories are the fasteners whose presence makes a lift meet resistance
    fastener_categories: frozenset[str] = frozenset({"fastener"})
    include_travel: bool = True        # False: durations independent of where the arm comes from
    align_iteration_s: float = 0.25    # one visual-servo iteration (capture, detect, correct)
    flip_deg_per_s: float = 90.0
    scan_s: float = 0.5
    default_rpm: float = 200.0
    turn_deg_per_s: float = 90.0       # turning the tool to a step's orientation
    lever_deg_per_s: float = 30.0      # a pry's lever swing, through its angle
    insert_m_per_s: float = 0.01       # a pry's tip going in under the edge
    gripper_m_per_s: float = 0.05      # a gripper closing from its opening width
    grip_settle_s: float = 0.3         # a gripper's force building up
    default_change_s: float = 5.0      # a tool change in a cell whose rack gives no time
    cut_m_per_s: float = 0.01          # a blade drawn through an adhesive joint (the sim's guarded speed)


def parse_fault_rates(items: Sequence[str]) -> FaultRates:
    """``["failed_engagement=0.1", ...]`` -> FaultRates; a usage error names the valid faults."""
    return FaultRates(**parse_rates(items, [f.name for f in fields(FaultRates)]))


def _work_glue(glue: GlueJoint, step: ResolvedStep, starts: float, ends: float) -> bool:
    """Tell a glued part's joint of a step on the part (a heat, a cut, a pull on its tabs); False
    when a cut met hard glue."""
    if step.primitive == "heat":
        glue.heat(float(step.params["temperature"]), float(step.params["seconds"]), ends)
    elif step.primitive == "cut":
        return glue.cut(starts, ends)
    elif step.primitive == "pull":
        glue.pull_tabs(starts)
    return True


class KinematicExecutor(DiscreteEventExecutor):
    name = "kinematic"
    primitives = CORE_PRIMITIVES
    simulated = True
    options = ("seed", "faults")

    def __init__(self, settings: KinematicSettings | None = None):
        super().__init__()
        self.settings = settings or KinematicSettings()
        self._runs: dict[str, int] = {}
        self._device: KinematicDevice | None = None

    def setup(self, cell: Cell) -> None:
        super().setup(cell)
        self._runs = {}

    def load_device(self, pack: Pack, parts: Sequence[PartInstance], fastening: Fastening | None = None) -> None:
        """The parts as ground truth, with those the settings will reveal (there all along); what holds
        what by ``fastening`` (a device model's relations), else by geometry (see ``device``)."""
        super().load_device(pack, parts)
        hidden = [part for revealed in self.settings.reveals.values() for part in revealed]
        self._device = KinematicDevice(pack, [*parts, *hidden], self.settings.fastener_categories, fastening)
        self._runs = {}

    @property
    def kinematic_device(self) -> KinematicDevice | None:
        """The device as this executor holds it: its parts and which are gone."""
        return self._device

    def device_truth(self) -> DeviceTruth:
        """Every part of the device it was given (the hidden ones too) that no removal took out."""
        if self._device is None:
            raise EgrapError("executor 'kinematic' has no device to tell the truth of")
        device, now = self._device, self.clock()
        left = tuple(PartLeft(p.id, p.label, "in the device") for p in device.parts.values()
                     if not device.gone_by(p.id, now))
        return DeviceTruth(TRUTH, len(device.parts), left, tuple(device.parts.values()))

    def replay(self, state: JournalState) -> None:
        """Rebuild to a journal: every part whose removal completed (or whose drop into a bin is on
        record) is gone from the start, or undone in place where that is what its removal was."""
        if self._device is None:
            raise EgrapError("executor 'kinematic' has no device to replay a journal into")
        dropped = [p for p in state.underway_on() if p in state.bins]  # in its bin, removal not on record
        for part_id in [*state.removed, *dropped]:
            self._device.require(part_id, "replaying the journal", self.clock())
            self._device.settle(part_id, self.clock() - 1.0)

    @classmethod
    def from_options(cls, options: Mapping[str, Any]) -> KinematicExecutor:
        """Options ``seed`` (int) and ``faults`` (``["reason=rate", ...]``)."""
        check_options("executor", cls.name, cls.options, options)
        return cls(KinematicSettings(seed=int(options.get("seed") or 0),
                                     faults=parse_fault_rates(options.get("faults") or ())))

    def step_time(self, arm: Arm, step: ResolvedStep, here: Vec3, travel: bool) -> float:
        """Seconds ``step`` (one resolved step of an action) takes on ``arm`` from ``here``: its dwell
        and its primitive's own work, and with ``travel`` the move onto its pose as well."""
        seconds = float(step.params.get("dwell", 0.0))
        if step.pose is not None and travel:
            seconds += move_time(math.dist(here, step.pose), step_speed(self.cell, arm, step), arm.acceleration)
        params = step.params
        if step.primitive == "rotate":
            rpm = arm.tool.rpm or self.settings.default_rpm
            seconds += float(params["duration"]) if "duration" in params else float(params["turns"]) * 60 / rpm
        elif step.primitive == "align":
            seconds += math.ceil(int(params.get("max_iterations", 2)) / 2) * self.settings.align_iteration_s
        elif step.primitive == "flip":
            seconds += float(params.get("angle", 180)) / self.settings.flip_deg_per_s
        elif step.primitive == "scan":
            seconds += self.settings.scan_s
        elif step.primitive == "pry":
            seconds += float(params["depth"]) / self.settings.insert_m_per_s
            seconds += float(params["angle"]) / self.settings.lever_deg_per_s
        elif step.primitive == "grasp":
            seconds += float(params["width"]) / self.settings.gripper_m_per_s + self.settings.grip_settle_s
        elif step.primitive == "tool_change":
            rack = self.cell.tool_rack if self.cell else None
            seconds += rack.change_time if rack else self.settings.default_change_s
        elif step.primitive == "heat":
            seconds += float(params["seconds"])
        elif step.primitive == "cut":
            seconds += float(params["length"]) / self.settings.cut_m_per_s
        return seconds

    def turn_time(self, before: tuple[float, float, float, float] | None,
                  after: tuple[float, float, float, float] | None) -> float:
        """Seconds to turn the tool from one orientation to the next (None: the default pose)."""
        if before == after:
            return 0.0
        return angle_between(before or IDENTITY, after or IDENTITY) / self.settings.turn_deg_per_s

    def _fault(self, action: Action, step: ResolvedStep, rng: random.Random, run: int) -> FailureReason | None:
        if action.base_id in self.settings.scripted:
            script = self.settings.scripted[action.base_id]
            scripted = script[run] if run < len(script) else None
            site = _FAULT_SITES.get(step.primitive)
            return FailureReason(scripted) if scripted and site == FailureReason(scripted) else None
        reason = _FAULT_SITES.get(step.primitive)
        if reason is not None and rng.random() < self.settings.faults.rate(reason):
            return reason
        return None

    def _simulate(self, arm: Arm, action: Action, start_pose: Vec3, start_time: float) -> Outcome:
        device = self._device
        if device is None:  # Executor.start has checked that one was loaded
            raise EgrapError("executor 'kinematic' has no device; call load_device(pack, parts) first")
        part = None if action.part is None else device.require(action.part, action.id, start_time)
        run = self._runs[action.base_id] = self._runs.get(action.base_id, -1) + 1
        seed = zlib.crc32(f"{self.settings.seed}:{action.id}:{run}".encode())
        rng = random.Random(seed)
        here, elapsed, turned = start_pose, 0.0, None
        first, picked, lifted = True, False, False
        steps: list[tuple[str, float]] = []
        for step in action.steps:
            travel = self.settings.include_travel or not first
            step_starts = start_time + elapsed
            seconds = self.step_time(arm, step, here, travel) + self.turn_time(turned, step.orientation)
            elapsed += seconds
            steps.append((step.primitive, seconds))
            turned = step.orientation
            if step.pose is not None:
                here = step.pose
                first = False
            picked = picked or step.primitive in ("pick", "grasp")
            glue = None if part is None else device.glue.get(part.id)
            if glue is not None and not _work_glue(glue, step, step_starts, start_time + elapsed):
                return Outcome(action.id, arm.name, False, elapsed, here, FailureReason.RESISTANCE_STOP,
                               f"simulated resistance_stop at cut: the adhesive under {action.part} is hard "
                               f"({glue.why_hard(step_starts)})", started_at=start_time, steps=tuple(steps))
            tabs = glue is not None and step.primitive == "pull" and glue.adhesive.pull_tabs
            moves = (step.primitive in _MOVES_THE_PART and not tabs) or (picked and step.primitive == "place")
            if part is not None and moves and not lifted:
                lifted = True
                holders = device.holding(part, step_starts)  # felt as the part starts to move
                if glue is not None and glue.holds(step_starts):
                    holders.append(f"adhesive ({glue.adhesive.strength_n:g} N)")
                if holders:
                    return Outcome(action.id, arm.name, False, elapsed, here, FailureReason.RESISTANCE_STOP,
                                   f"simulated resistance_stop at {step.primitive}: {', '.join(holders)} "
                                   f"still hold{'s' * (len(holders) == 1)} {part.id}", started_at=start_time,
                                   steps=tuple(steps))
            reason = self._fault(action, step, rng, run)
            if reason is not None:
                return Outcome(action.id, arm.name, False, elapsed, here, reason,
                               f"simulated {reason.value} at {step.primitive}", started_at=start_time,
                               steps=tuple(steps))
        if part is not None and any(step.bin for step in action.steps):
            device.remove(part.id, start_time + elapsed)
        elif part is not None:
            device.undo(part.id, [step.primitive for step in action.steps], start_time + elapsed)
        revealed = tuple(self.settings.reveals.get(action.base_id, ()))
        return Outcome(action.id, arm.name, True, elapsed, here, observations=revealed, started_at=start_time,
                       steps=tuple(steps))
