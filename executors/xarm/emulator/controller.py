"""One emulated xArm controller's state machine: states, errors, the command queue, the motion.

States are the controller's: 1 moving (working through its queue), 2 ready with nothing to do,
3 paused (the queue and the motion in flight hold where they are), 4 stopped (the queue is
cleared and the arm halts where it is). The controller starts stopped with its motors off, as a
control box does after power-up: ``motion_enable``, ``set_mode(0)`` and ``set_state(0)`` make it
ready. An error (injected, a collision, the TCP boundary) stops the arm and switches its motors
off; ``clean_error`` clears the code, and the arm must be enabled and set ready again.

Moves, the controller's pause instruction, the tool payload and GPIO writes sent with ``sync``
are queued and run in order; what the SDK asked to hear about (its feedback type when the
command came) is reported when a command is reached or finished. A move beyond the arm's reach
is refused with warning 14 ("no solution"); with reduced mode or the fence on, a move leaving
the TCP boundary stops with error 35 where it crosses, and reduced mode caps the speeds. The
simulation mode (``set_simulation_robot``) is kept and reported, and changes nothing else.
"""
from __future__ import annotations

import math
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol

from executors.xarm.emulator.motion import JointMove, LinearMove, Pose, exit_fraction, profile_fraction
from executors.xarm.emulator.protocol import FeedbackKind, Request, Status, feedback
from executors.xarm.emulator.tooling import Tooling

MOVING, READY, PAUSED, STOPPED = 1, 2, 3, 4
NO_SOLUTION_WARNING = 14
COLLISION_ERROR, BOUNDARY_ERROR, EMERGENCY_STOP_ERROR = 31, 35, 1
MAX_TCP_SPEED = 1000.0  # mm/s
FeedbackSink = Callable[[bytes], None]


@dataclass(frozen=True)
class ArmModel:
    """What an emulated arm is: its reach (mm, from the base), its axes, its pose at power-up."""

    reach: float = 700.0
    axis: int = 6
    arm_type: int = 6
    pose: Pose = (300.0, 0.0, 300.0, math.pi, 0.0, 0.0)
    firmware: str = "2.5.0"


@dataclass
class Task:
    """A queued command: what it does, and whom to tell when it is reached or done."""

    request: Request
    feedback: int
    sink: FeedbackSink | None
    linear: tuple[Pose, float, float] | None = None       # target, speed, acceleration
    joints: tuple[tuple[float, ...], float, float] | None = None
    seconds: float = 0.0                                  # the pause instruction
    action: Callable[[], None] | None = None              # an instant command (GPIO, payload)
    begun: bool = False
    elapsed: float = 0.0
    move: LinearMove | JointMove | None = None
    leaves_at: float | None = None                        # fraction where the boundary is crossed

    def tell(self, kind: FeedbackKind) -> None:
        if self.sink is not None and self.feedback & kind:
            self.sink(feedback(self.request, kind))


class Surroundings(Protocol):
    """What the tool meets: the F/T sensor's reading and the vacuum cup's catch at a TCP pose."""

    def force(self, pose: Pose) -> tuple[float, ...]:
        """Force (N) and torque (N·m) on the sensor, x y z then about x y z."""
        ...

    def under_cup(self, pose: Pose) -> bool:
        """Whether an object lies under the suction cup."""
        ...


@dataclass
class FreeSpace:
    """Surroundings that touch nothing: a constant reading (settable), and a cup that catches
    whatever ``catches`` says."""

    reading: tuple[float, ...] = (0.0,) * 6
    catches: bool = True

    def force(self, pose: Pose) -> tuple[float, ...]:
        return self.reading

    def under_cup(self, pose: Pose) -> bool:
        return self.catches


@dataclass
class Limits:
    """Reduced mode, the TCP boundary and the fence."""

    reduced: bool = False
    fence: bool = False
    tcp_speed: float = 250.0                      # mm/s in reduced mode
    joint_speed: float = math.radians(60.0)       # rad/s in reduced mode
    boundary: tuple[float, ...] = (1000.0, -1000.0, 1000.0, -1000.0, 1000.0, -1000.0)  # mm: x max, x min, y.., z..

    def box(self) -> tuple[tuple[float, float, float], tuple[float, float, float]] | None:
        if not (self.reduced or self.fence):
            return None
        b = self.boundary
        return (b[1], b[3], b[5]), (b[0], b[2], b[4])


@dataclass
class Controller:
    model: ArmModel = field(default_factory=ArmModel)
    lock: threading.RLock = field(default_factory=threading.RLock)
    state: int = STOPPED
    mode: int = 0
    error: int = 0
    warning: int = 0
    enabled: bool = False
    collision_sensitivity: int = 3
    teach_sensitivity: int = 3
    tcp_offset: tuple[float, ...] = (0.0,) * 6
    tcp_load: tuple[float, ...] = (0.0,) * 4
    ft_enabled: bool = False
    surroundings: Surroundings = field(default_factory=FreeSpace)
    force_zero: tuple[float, ...] = (0.0,) * 6   # the F/T reading taken as zero
    feedback_type: int = 0
    limits: Limits = field(default_factory=Limits)
    tooling: Tooling = field(default_factory=Tooling)
    queue: deque[Task] = field(default_factory=deque)
    events: list[tuple[float, Callable[[], None]]] = field(default_factory=list)
    log: list[str] = field(default_factory=list)
    pose: Pose = (0.0,) * 6
    joints: tuple[float, ...] = (0.0,) * 7
    speed: float = 0.0  # mm/s of the tool point now
    clock: float = 0.0  # s on the controller's own clock since power-up (faster than the wall's when time-scaled)
    carrying: bool = False  # the vacuum cup holds what it caught, until its pump stops
    simulation: bool = False  # the controller's simulation mode (set_simulation_robot): reported, nothing else
    estop_pressed: bool = False  # the control box's emergency stop button held in: error C1 that clean_error keeps

    def __post_init__(self) -> None:
        self.pose = self.model.pose

    def ft_reading(self) -> tuple[float, ...]:
        """The F/T sensor's reading now, less its zero."""
        felt = self.surroundings.force(self.pose)
        return tuple(f - z for f, z in zip(felt, self.force_zero, strict=True))

    def cup_holds(self) -> bool:
        """Whether the vacuum cup holds an object: the pump runs and it caught one (under the cup
        while the pump ran); what it caught stays held wherever the arm goes, until the pump stops."""
        if not self.tooling.pump_since:
            self.carrying = False
        elif not self.carrying:
            self.carrying = self.surroundings.under_cup(self.pose)
        return self.carrying

    def write_tool(self, word: int) -> None:
        """A write to the tool's outputs; a pump switched off lets go of what the cup held."""
        self.tooling.write_tool(word, self.clock)
        if not self.tooling.pump_since:
            self.carrying = False

    # -- what every reply says -------------------------------------------------------------------
    def status(self) -> Status:
        status = Status.OK
        if self.error:
            status |= Status.ERROR
        if self.warning:
            status |= Status.WARNING
        if not self.enabled or self.state >= STOPPED:
            status |= Status.NOT_READY
        return status

    @property
    def ready(self) -> bool:
        return self.enabled and not self.error and self.state in (MOVING, READY, PAUSED)

    # -- states ----------------------------------------------------------------------------------
    def set_state(self, state: int) -> None:
        if state == 0 and self.enabled and not self.error:
            self.state = MOVING if self.queue else READY
        elif state == PAUSED and self.state in (MOVING, READY):
            self.state = PAUSED
        elif state == STOPPED:
            self.stop()

    def stop(self) -> None:
        """Halt where the arm is and drop the queue (nothing queued is reported as done)."""
        self.queue.clear()
        self.state = STOPPED
        self.speed = 0.0

    def enable(self, on: bool) -> None:
        self.enabled = on
        if not on:
            self.stop()

    def fault(self, code: int) -> None:
        """Raise controller error ``code``: the arm stops and its motors switch off."""
        self.error = code
        self.log.append(f"error C{code}")
        self.enable(False)

    def clean_error(self) -> None:
        """Clear the error code, but for C1 while the emergency stop button is held in."""
        self.error = EMERGENCY_STOP_ERROR if self.estop_pressed else 0

    def collide(self) -> None:
        """A collision: error C31, unless collision detection is off (sensitivity 0)."""
        if self.collision_sensitivity:
            self.fault(COLLISION_ERROR)
        else:
            self.log.append("collision not detected: sensitivity 0")

    # -- the queue -------------------------------------------------------------------------------
    def enqueue(self, task: Task) -> None:
        """Queue ``task`` if the arm may take commands (the reply's flags say when it may not)."""
        if not self.ready:
            return
        if task.linear is not None:
            target = task.linear[0]
            if math.dist((0.0, 0.0, 0.0), target[:3]) > self.model.reach:
                self.warning = NO_SOLUTION_WARNING
                self.log.append(f"no solution for {tuple(round(v, 1) for v in target[:3])} mm")
                return
        self.queue.append(task)
        if self.state == READY:
            self.state = MOVING

    def planned_pose(self) -> Pose:
        """Where the queued linear moves leave the tool (where the next move starts)."""
        for task in reversed(self.queue):
            if task.linear is not None:
                return task.linear[0]
        return self.pose

    def linear_speed(self, speed: float) -> float:
        cap = min(MAX_TCP_SPEED, self.limits.tcp_speed) if self.limits.reduced else MAX_TCP_SPEED
        return min(speed, cap)

    def joint_speed(self, speed: float) -> float:
        return min(speed, self.limits.joint_speed) if self.limits.reduced else speed

    # -- time ------------------------------------------------------------------------------------
    def at(self, due: float, action: Callable[[], None]) -> None:
        """Run ``action`` (under the lock) once the clock passes ``due``."""
        self.events.append((due, action))

    def advance(self, now: float, dt: float) -> None:
        """Fire what is due (``now``: the wall clock) and run the queue for ``dt`` seconds of the
        controller's clock."""
        self.clock += dt
        for event in [e for e in self.events if e[0] <= now]:
            self.events.remove(event)
            event[1]()
        while self.state == MOVING and self.queue and dt >= 0:
            dt = self._work(self.queue[0], dt)
        if self.state == MOVING and not self.queue:
            self.state = READY
            self.speed = 0.0

    def _work(self, task: Task, dt: float) -> float:
        """Spend up to ``dt`` on ``task``; what is left of ``dt`` once it is done, else -1."""
        if not task.begun:
            self._begin(task)
        duration = task.move.duration if task.move is not None else task.seconds
        task.elapsed += dt
        fraction = profile_fraction(task.elapsed, duration)
        if isinstance(task.move, LinearMove):
            if task.leaves_at is not None and fraction >= task.leaves_at:
                self.pose = task.move.at(task.leaves_at)
                self.fault(BOUNDARY_ERROR)
                return -1.0
            previous = self.pose
            self.pose = task.move.at(fraction)
            self.speed = math.dist(previous[:3], self.pose[:3]) / dt if dt > 0 else self.speed
        elif isinstance(task.move, JointMove):
            self.joints = task.move.at(fraction)
        if task.elapsed < duration:
            return -1.0
        self.queue.popleft()
        task.tell(FeedbackKind.FINISHED)
        return task.elapsed - duration

    def _begin(self, task: Task) -> None:
        task.begun = True
        task.tell(FeedbackKind.STARTED)
        task.tell(FeedbackKind.TRIGGERED)
        if task.action is not None:
            task.action()
        if task.linear is not None:
            target, speed, acceleration = task.linear
            task.move = LinearMove(self.pose, target, self.linear_speed(speed), acceleration)
            box = self.limits.box()
            task.leaves_at = exit_fraction(task.move, *box) if box is not None else None
        elif task.joints is not None:
            target_joints, speed, acceleration = task.joints
            task.move = JointMove(self.joints, target_joints, self.joint_speed(speed), acceleration)
