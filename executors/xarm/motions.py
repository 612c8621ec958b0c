"""The primitives on one xArm: each step of an action as checked controller calls.

Units: the cell and the actions are in metres and seconds; ``set_position`` takes millimetres,
mm/s and degrees. Every move is checked before it is sent (the tool point within the arm's
reach, the tool point and the flange inside the cell's safety box all along the move:
``executors/xarm/frames.py``) and confirmed after it by reading the pose back: a move the
controller answered as done whose pose is more than ``POSE_TOLERANCE`` (or ``TURN_TOLERANCE``)
off its target did not happen, a fault that stops the cell. Moves into contact (pick, align,
seat) go at the step's own speed or, where the pack gives none, the cell's
``safety.contact_speed``, never the travel speed. While the vacuum cup holds a part the
controller's payload is the tool's plus ``io.vacuum.carried_mass`` at the tool point; the tool's
alone again once it lets go. Guarded moves (seat, lift) go in steps of ``controller.force.step``
(the lift in steps eight times longer) and read the axial force after each step, from the
six-axis F/T sensor or from the rise of the summed joint currents.

A first run on a real cell (``FirstRun``) may scale every motion's speed and acceleration by
``speed_scale`` (at most 1: never above the cell's limits), ask a ``Stepper`` before each step that
moves the arm (the operator's answer ``stop`` raises ``OperatorStop``), and rehearse: every target
raised to at least ``rehearsal_z`` (world z), no contact (a seat does not descend, guarded moves
read no force), no vacuum and no driver output written; each rehearsed step says so in a note.

Perception is not part of this executor: ``align`` moves to the perceived pose without camera
feedback (the seat's engagement check then catches a miss), and ``scan`` is a move to the view
pose. Each says so in the outcome's detail.

A step's tool orientation (relative to the part, resolved to the world frame by the action
factory) turns the cell's ``tool_orientation`` by that rotation, expressed in the arm's frame.
``pull`` is a guarded move along its axis like a lift, and so is ``cut`` (the blade's, holding no
part). ``heat`` switches the controller's ``io.heater`` output on for its seconds, then off (a stop
switches it off as it does the driver); a cell without one is refused at validate time
(``egrap validate --cell``) and by the step itself. ``pry``, ``grasp`` and ``tool_change``
need tools the SDK does not drive here (a lever, a gripper, a tool changer), so the executor
does not declare them and refuses such an action before it starts.
"""
from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from engine.actions.factory import ResolvedStep
from engine.cell.model import Arm, Cell, IOPoint
from engine.errors import EgrapError
from engine.geometry import Quat, Vec3, quat_from_rpy, quat_mul, rpy_of
from engine.records import FailureReason
from executors.xarm.codes import Fault, warning_message
from executors.xarm.frames import MM, check_move, to_arm_mm, to_world
from executors.xarm.link import ControllerFault, Link
from executors.xarm.step_prompt import Stepper

CONTACT_PRIMITIVES = frozenset({"pick", "align", "seat"})  # moves that end touching a part
STILL_PRIMITIVES = frozenset({"rotate", "release"})  # steps that move no arm (the step mode does not ask)
POSE_TOLERANCE = 0.001  # m between a move's target and the tool point read back after it
TURN_TOLERANCE = 1.0  # degrees between a move's orientation and the one read back after it
LIFT_STEP_FACTOR = 8
MOVE_TIMEOUT_MARGIN = 5.0  # s added to every move's timeout
MAX_TURN_DEG = 90.0  # a flip is sent in turns no larger than this, so the path is unambiguous


@dataclass(frozen=True)
class FirstRun:
    """How carefully a run goes (the defaults: a normal run): every motion's speed and acceleration
    times ``speed_scale``; ``stepper`` asked before each moving step; ``rehearsal_z`` (world, m):
    rehearse, every target at least this high, no contact, no vacuum."""

    speed_scale: float = 1.0
    stepper: Stepper | None = None
    rehearsal_z: float | None = None


class OperatorStop(EgrapError):
    """The operator answered ``stop`` at the step prompt."""


class StepFailed(EgrapError):
    """A process failure the scheduler may retry (no contact, slip, lost suction, resistance)."""

    def __init__(self, reason: FailureReason, detail: str):
        self.reason, self.detail = reason, detail
        super().__init__(detail)


def tool_rpy(arm: Arm, default: Vec3, rotation: Quat) -> list[float]:
    """The [roll, pitch, yaw] (degrees, arm frame) of the tool turned by a world-frame ``rotation``
    from its ``default`` orientation."""
    yaw = arm.controller.base_yaw if arm.controller else 0.0
    in_arm = quat_mul(quat_mul(quat_from_rpy(0.0, 0.0, -yaw), rotation), quat_from_rpy(0.0, 0.0, yaw))
    return list(rpy_of(quat_mul(in_arm, quat_from_rpy(*default))))


def write_call(point: IOPoint) -> str:
    """The SDK's call that writes the digital output ``point``."""
    return "set_tgpio_digital" if point.bus == "tool" else "set_cgpio_digital"


def _wrap(deg: float) -> float:
    return (deg + 180.0) % 360.0 - 180.0 if abs(deg) > 180.0 else deg


class Motions:
    """Runs steps on one arm, tracking where its tool is and what it holds."""

    def __init__(self, cell: Cell, arm: Arm, link: Link, reached: tuple[Vec3, Vec3], pause_scale: float = 1.0,
                 first_run: FirstRun | None = None):
        if arm.controller is None:
            raise EgrapError(f"arm '{arm.name}' has no controller")
        self.cell, self.arm, self.link, self.config = cell, arm, link, arm.controller
        self.pause_scale = pause_scale  # wall seconds per second of a controller's pause
        self.reached = reached  # the tool point (world, m) and orientation (arm frame, deg) read back last
        self.pose = reached[0]
        self.orientation = list(self.config.tool_orientation)
        self.notes: list[str] = []
        self.first_run = first_run or FirstRun()

    @property
    def rehearsing(self) -> bool:
        return self.first_run.rehearsal_z is not None

    # -- one step --------------------------------------------------------------------------------
    def run(self, step: ResolvedStep) -> None:
        handler: Callable[[ResolvedStep], None] = getattr(self, f"_{step.primitive}", None)  # type: ignore[assignment]
        if handler is None:
            raise EgrapError(f"the xarm executor has no primitive '{step.primitive}'")
        if step.orientation is not None:
            self.orientation = tool_rpy(self.arm, self.config.tool_orientation, step.orientation)
        elif step.primitive == "approach":
            self.orientation = list(self.config.tool_orientation)
        self._ask(step)
        if self.rehearsing and step.primitive in ("seat", "rotate", "release", "pick", "lift", "pull", "heat", "cut"):
            self._rehearse(step)
            return
        handler(step)
        dwell = float(step.params.get("dwell", 0.0))
        if dwell > 0:
            self._pause(dwell)

    def _ask(self, step: ResolvedStep) -> None:
        """In step mode, ask the operator before a step that moves the arm."""
        stepper = self.first_run.stepper
        if stepper is None or step.primitive in STILL_PRIMITIVES:
            return
        where = self._raised(step.pose) if step.pose is not None else self.pose
        motion = (f"{step.primitive} to ({', '.join(f'{v:.3f}' for v in where)}) m at "
                  f"{self._speed(step) * MM:.0f} mm/s" + (" (rehearsal)" if self.rehearsing else ""))
        if stepper.ask(self.arm.name, motion) == "stop":
            raise OperatorStop(f"arm '{self.arm.name}': stopped by the operator at the step prompt before "
                               f"{step.primitive}")

    def _rehearse(self, step: ResolvedStep) -> None:
        """A step that touches, grips or drives, rehearsed: its motion only, at the safe height
        (a seat and the tool's own steps move nothing)."""
        if step.primitive == "lift":
            self._move((self.pose[0], self.pose[1], self.pose[2] + float(step.params["height"])), self._speed(step))
        elif step.primitive in ("pick", "pull", "heat", "cut") and step.pose is not None:
            self._move(step.pose, self._speed(step))
        self.notes.append(f"{step.primitive}: rehearsed at {self.first_run.rehearsal_z:.3f} m or higher: "
                          f"no contact, no vacuum, no driver, no heater")

    def _approach(self, step: ResolvedStep) -> None:
        self._move(self._target(step), self._speed(step))

    def _retract(self, step: ResolvedStep) -> None:
        self._move(self._target(step), self._speed(step))

    def _align(self, step: ResolvedStep) -> None:
        self._move(self._target(step), self._speed(step))
        self.notes.append("align: open loop, no camera feedback in this executor")

    def _scan(self, step: ResolvedStep) -> None:
        if step.pose is not None:
            self._move(step.pose, self._speed(step))
        self.notes.append(f"scan: moved to the view pose; perception is not part of this executor "
                          f"(camera {step.params.get('camera')})")

    def _seat(self, step: ResolvedStep) -> None:
        """Guarded descent: contact within the travel limit, then on to the preload or the depth."""
        params = step.params
        check = params.get("engagement_check") or {}
        depth = float(params["depth"])
        preload = float(params.get("force", 0.0))
        contact_force = float(check.get("min_force", preload))
        if contact_force <= 0:
            raise EgrapError(f"arm '{self.arm.name}': a seat needs 'force' or engagement_check.min_force "
                             f"to sense contact on a real arm")
        search = float(check.get("max_travel", depth))
        step_m = self.config.force.step
        start = self.pose
        self._zero_force()
        contact, travel, force = None, 0.0, 0.0
        while True:
            travel = min(travel + step_m, search + depth if contact is None else contact + depth)
            self._move((start[0], start[1], start[2] - travel), self._speed(step))
            force = self._force()
            if contact is None and force >= contact_force:
                contact = travel
            if contact is None and travel >= search - 1e-9:
                raise StepFailed(FailureReason.FAILED_ENGAGEMENT,
                                 f"seat: no contact within {search * MM:.2f} mm of travel "
                                 f"({force:.1f} N < {contact_force:g} N)")
            if contact is not None and ((preload and force >= preload) or travel - contact >= depth - 1e-9):
                self.notes.append(f"seat: contact after {contact * MM:.2f} mm, stopped at "
                                  f"{travel * MM:.2f} mm with {force:.1f} N")
                return

    def _rotate(self, step: ResolvedStep) -> None:
        driver = self.config.screwdriver
        if driver is None:
            raise EgrapError(f"arm '{self.arm.name}' cannot rotate: no io.screwdriver wired in cell "
                             f"'{self.cell.name}'")
        params = step.params
        rpm = self.arm.tool.rpm
        if "duration" in params:
            seconds = float(params["duration"])
        elif rpm:
            seconds = float(params["turns"]) * 60.0 / rpm
        else:
            raise EgrapError(f"arm '{self.arm.name}': a rotation in turns needs tool.rpm in cell '{self.cell.name}'")
        self._write(driver.reverse, 1 if params["direction"] == "loosen" else 0)
        self._write(driver.run, 1)
        try:
            self._pause(seconds)
        finally:
            if not self.link.stopped:
                self._write(driver.run, 0)
        if driver.alarm is not None and self._read(driver.alarm):
            raise StepFailed(FailureReason.SLIP, f"rotate: the driver's alarm input "
                                                 f"({driver.alarm.bus} {driver.alarm.ionum}) is on")

    def _pick(self, step: ResolvedStep) -> None:
        vacuum = self._vacuum()
        self._move(self._target(step), self._speed(step))
        try:
            self.link.call("set_vacuum_gripper", True, wait=True, timeout=vacuum.timeout,
                           hardware_version=vacuum.hardware_version)
        except ControllerFault as fault:
            if fault.fault.fatal:
                raise
            self._vacuum_off()
            raise StepFailed(FailureReason.LOST_SUCTION, f"pick: no object at the cup within "
                                                         f"{vacuum.timeout:g} s ({fault.fault.message})") from None
        self._check_held("pick")
        self._carry(True)

    def _carry(self, holding: bool) -> None:
        """The controller's payload: the tool's, plus the carried part's at the tool point while the
        cup holds one."""
        mass, center = self.config.payload_mass, self.config.payload_center
        carried = self._vacuum().carried_mass if holding else 0.0
        if carried:
            tcp = self.config.tcp_offset[:3]
            center = tuple((mass * center[i] + carried * tcp[i]) / (mass + carried) for i in range(3))  # type: ignore[assignment]
        self.link.call("set_tcp_load", mass + carried, [v * MM for v in center], wait=True)

    def _lift(self, step: ResolvedStep) -> None:
        """Guarded lift holding the part; a resistance stop puts it back and lets go."""
        start = self.pose
        target = (start[0], start[1], start[2] + float(step.params["height"]))
        self._guarded(step, target, float(step.params.get("max_resistance", math.inf)), "lift")

    def _pull(self, step: ResolvedStep) -> None:
        """Guarded pull along the step's axis holding the part; above the force limit the part is
        put back and let go (resistance_stop)."""
        if step.pose is None:
            raise EgrapError(f"arm '{self.arm.name}': a pull has no target")
        self._guarded(step, step.pose, float(step.params["force"]), "pull")

    def _cut(self, step: ResolvedStep) -> None:
        """Guarded cut: the blade drawn along the step's axis over its length; above the force limit
        (hard adhesive) it goes back to where it started (resistance_stop)."""
        if step.pose is None:
            raise EgrapError(f"arm '{self.arm.name}': a cut has no target")
        self._guarded(step, step.pose, float(step.params["force"]), "cut", holding=False)

    def _heat(self, step: ResolvedStep) -> None:
        """The heater on the part: to the step's pose, the heater's output on for the step's seconds,
        then off (also when the wait is cut short, unless a stop already switched it off)."""
        heater = self.config.heater
        if heater is None:
            raise EgrapError(f"arm '{self.arm.name}' cannot heat: no io.heater wired in cell '{self.cell.name}'")
        if step.pose is not None:
            self._move(step.pose, self._speed(step))
        self._write(heater.output, 1)
        try:
            self._pause(float(step.params["seconds"]))
        finally:
            if not self.link.stopped:
                self._write(heater.output, 0)

    def _guarded(self, step: ResolvedStep, target: Vec3, limit: float, what: str, holding: bool = True) -> None:
        """A move to ``target`` in short pieces reading the force after each (and, ``holding`` a part,
        the vacuum); above ``limit`` back to the start (letting go of the part) with resistance_stop."""
        start = self.pose
        length = math.dist(start, target)
        step_m = self.config.force.step * LIFT_STEP_FACTOR
        self._zero_force()
        moved = 0.0
        while moved < length - 1e-9:
            moved = min(length, moved + step_m)
            k = moved / length
            self._move(tuple(start[i] + k * (target[i] - start[i]) for i in range(3)),  # type: ignore[arg-type]
                       self._speed(step))
            if holding:
                self._check_held(what)
            force = self._force()
            if force > limit:
                self._move(start, self._speed(step))
                if holding:
                    self._vacuum_off()
                raise StepFailed(FailureReason.RESISTANCE_STOP,
                                 f"{what}: resistance {force:.1f} N > {limit:g} N after {moved * MM:.1f} mm; "
                                 + ("the part was put back and let go" if holding else "the tool went back"))

    def _place(self, step: ResolvedStep) -> None:
        if step.pose is None:
            raise EgrapError(f"arm '{self.arm.name}': place has no target (bin "
                             f"'{step.params.get('bin')}' has no pose in cell '{self.cell.name}')")
        if self.config.vacuum is not None:
            self._check_held("place")
        self._move(step.pose, self._speed(step))
        if self.config.vacuum is not None:
            self._check_held("place")

    def _release(self, step: ResolvedStep) -> None:
        driver = self.config.screwdriver
        if self.config.vacuum is not None:
            self._vacuum_off()
        elif driver is not None and driver.release is not None:
            self._write(driver.release, 1)
            self._pause(driver.release_pulse)
            self._write(driver.release, 0)
        else:
            raise EgrapError(f"arm '{self.arm.name}' cannot release: cell '{self.cell.name}' wires neither "
                             f"io.vacuum nor io.screwdriver.release for it")

    def _flip(self, step: ResolvedStep) -> None:
        self._check_held("flip")
        axis = 0 if step.params["axis"] == "x" else 1
        remaining = float(step.params.get("angle", 180.0))
        while remaining > 1e-9:
            turn = min(MAX_TURN_DEG, remaining)
            self.orientation[axis] = _wrap(self.orientation[axis] + turn)
            self._move(self.pose, self._speed(step))
            remaining -= turn
        self._check_held("flip")

    # -- helpers ---------------------------------------------------------------------------------
    def _target(self, step: ResolvedStep) -> Vec3:
        return step.pose if step.pose is not None else self.pose

    def _speed(self, step: ResolvedStep) -> float:
        """m/s: the step's speed (a move into contact without one: the cell's contact speed),
        capped by the arm's and the cell's limits."""
        default = self.cell.contact_speed if step.primitive in CONTACT_PRIMITIVES else self.arm.speed
        speed = min(float(step.params.get("speed", default)), self.arm.speed)
        speed = min(speed, self.cell.max_speed) if self.cell.max_speed else speed
        return speed * self.first_run.speed_scale

    @property
    def acceleration(self) -> float:
        """m/s²: the arm's, scaled as its speeds are."""
        return self.arm.acceleration * self.first_run.speed_scale

    def _raised(self, target: Vec3) -> Vec3:
        """``target``, at least at the rehearsal height when rehearsing."""
        floor = self.first_run.rehearsal_z
        return target if floor is None else (target[0], target[1], max(target[2], floor))

    def _move(self, target: Vec3, speed: float) -> None:
        target = self._raised(target)
        goal: tuple[Vec3, Vec3] = (target, (self.orientation[0], self.orientation[1], self.orientation[2]))
        check_move(self.cell, self.arm, self.reached, goal)
        x, y, z = to_arm_mm(self.arm, target)
        roll, pitch, yaw = self.orientation
        self.link.call("set_position", x=x, y=y, z=z, roll=roll, pitch=pitch, yaw=yaw, speed=speed * MM,
                       mvacc=self.acceleration * MM, is_radian=False, wait=True,
                       timeout=self._move_timeout(target, speed))
        self._confirm(goal)
        self.pose = target

    def _confirm(self, goal: tuple[Vec3, Vec3]) -> None:
        """Read the pose back after a move: one that did not reach ``goal`` is a fault (the
        controller answers 0 for a move it dropped with a warning, "no solution" among them)."""
        position = self.link.call("get_position", is_radian=False)
        reached: tuple[Vec3, Vec3] = (to_world(self.arm, (position[0], position[1], position[2])),
                                      (position[3], position[4], position[5]))
        self.reached = reached
        off = math.dist(reached[0], goal[0])
        turned = max(abs(_wrap(a - b)) for a, b in zip(reached[1], goal[1], strict=True))
        if off <= POSE_TOLERANCE and turned <= TURN_TOLERANCE:
            return
        _, warning = self.link.error_codes()
        why = f"; the controller warns {warning_message(warning)}" if warning else ""
        raise ControllerFault(self.arm.name, "set_position", Fault(FailureReason.STOPPED, (
            f"the move was answered as done, but the pose read back is {off * MM:.1f} mm and {turned:.1f} deg "
            f"from its target ({', '.join(f'{v:.4f}' for v in goal[0])}) m{why}: the move did not happen"), True))

    def _move_timeout(self, target: Vec3, speed: float) -> float:
        """Seconds to wait for a move: three times its time at the speed the controller will
        really use (the reduced mode's cap, when set, is lower than what is asked), plus a margin."""
        if self.config.reduced_speed is not None:
            speed = min(speed, self.config.reduced_speed)
        seconds = math.dist(self.pose, target) / speed + speed / self.acceleration
        return 3 * seconds + MOVE_TIMEOUT_MARGIN

    def _pause(self, seconds: float) -> None:
        """The controller's pause instruction (it holds the motion queue ``seconds``), waited out
        here, not in the SDK (whose wait is a sleep no stop can end): ``seconds`` times the
        executor's ``pause_scale`` on the wall clock (1 on a real cell), ended at once by a stop."""
        self.link.call("set_pause_time", seconds, wait=False)
        self.link.wait(seconds * self.pause_scale)

    def _zero_force(self) -> None:
        if self.config.force.source == "ft_sensor":
            self.link.call("set_ft_sensor_zero")
        else:
            self._baseline = self._current_sum()

    def _force(self) -> float:
        """Axial force on the tool (N), from the F/T sensor or the rise of the joint currents."""
        if self.config.force.source == "ft_sensor":
            data = self.link.call("get_ft_sensor_data")
            return abs(float(data[2]))
        return max(0.0, self._current_sum() - self._baseline) / float(self.config.force.amps_per_newton)  # type: ignore[arg-type]

    def _current_sum(self) -> float:
        return sum(abs(float(c)) for c in self.link.controller.currents)

    def _vacuum(self) -> Any:
        if self.config.vacuum is None:
            raise EgrapError(f"arm '{self.arm.name}' has no io.vacuum wired in cell '{self.cell.name}'")
        return self.config.vacuum

    def _vacuum_off(self) -> None:
        vacuum = self._vacuum()
        self.link.call("set_vacuum_gripper", False, wait=False, hardware_version=vacuum.hardware_version)
        self._carry(False)

    def _check_held(self, what: str) -> None:
        if self.rehearsing:  # nothing is held in a rehearsal
            return
        vacuum = self._vacuum()
        state = self.link.call("get_vacuum_gripper", hardware_version=vacuum.hardware_version)
        if state != 1:
            raise StepFailed(FailureReason.LOST_SUCTION, f"{what}: the vacuum gripper holds nothing "
                                                         f"(state {state})")

    def _write(self, point: IOPoint, value: int) -> None:
        self.link.call(write_call(point), point.ionum, value)

    def _read(self, point: IOPoint) -> int:
        name = "get_tgpio_digital" if point.bus == "tool" else "get_cgpio_digital"
        return int(self.link.call(name, point.ionum))
