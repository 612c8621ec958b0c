"""What a fault campaign reads off emulated controllers after one run, from their own records
only (``journal``: what each received; ``wire``: what each sent or held back; both on the
emulators' clock): when the injected fault became observable to the SDK, when each arm received
its stop, what it received after that, and whether any motion left the cell's safety box.

When a fault is observable: an error code or a collision, at the first reply or report that
carries the error; a pause, at the first report or ``get_state`` reply that says state 3; a dropped
link, at the drop (the emulator closes every socket at once); a stalled link, when the first
report it holds back was due; a slow link, when the first report it delays was due. An arm's
stop is the first ``set_state(4)`` it received (``emergency_stop`` sends it too); after it,
anything but a repeated ``set_state(4)`` counts as sent after the stop. An arm behind a dropped
or stalled link cannot be reached: no stop is expected there (``UNREACHABLE``).

Every linear move an arm received is checked along the path the emulator drives it (from where
the previous move left the tool, or its power-up pose; ``LinearMove.at``), every ``SAMPLE_MM``
of travel and ``SAMPLE_DEG`` of turn: the tool point and the flange (the tool point less the
controller's ``tcp_offset``, turned with the tool) inside the cell's safety box. The flange is
computed here with rotation matrices, not with the executor's own check
(``executors/xarm/frames.py``), so that one stands checked by another. A joint move cannot be
checked this way and is reported as such.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass

from engine.cell.model import Arm, Cell
from executors.xarm.emulator import ControllerEmulator
from executors.xarm.emulator.motion import LinearMove, Pose
from executors.xarm.frames import MM, to_world

KINDS = ("error_code", "collision", "pause", "dropped_link", "stalled_link", "slow_link")
UNREACHABLE = frozenset({"dropped_link", "stalled_link"})  # the faulted arm's link carries no stop
STOP = ("set_state", bytes([4]))
STOP_CALLS = frozenset({STOP, ("get_state", b"")})  # what a stop itself sends (see the module docstring)
SAMPLE_MM, SAMPLE_DEG = 2.0, 2.0
Matrix = tuple[tuple[float, ...], ...]


@dataclass(frozen=True)
class ArmStop:
    """One arm's stop: ``latency`` (s from the fault being observable to its first
    ``set_state(4)``; None: none received), whether a stop could reach it, and what it received
    after its stop."""

    arm: str
    latency: float | None  # negative: stopped before the fault was observable (a false stop)
    reachable: bool
    after: tuple[str, ...]
    stopped: float | None = None  # time.monotonic of the stop; None: none received

    def early(self, observable: float | None) -> bool:
        """Whether this arm was stopped before a fault observable at ``observable`` (None: never
        observable, as when a stop ended the run before the fault could fire) showed: a false stop."""
        return self.stopped is not None and (observable is None or self.stopped < observable)


@dataclass(frozen=True)
class RunMeasure:
    """One run's figures: the fault, when it was observable, each arm's stop, the motions."""

    kind: str
    arm: str
    observable: float | None  # time.monotonic; None: the fault never showed on the wire
    stops: dict[str, ArmStop]
    motions: int
    outside: tuple[str, ...]  # the motions that left the safety box, said where


def fault_time(emulator: ControllerEmulator) -> float | None:
    """When the fault injected into ``emulator`` fired (None: it did not)."""
    return next((entry.time for entry in emulator.journal if entry.what.startswith("fault: ")), None)


def observable_time(emulator: ControllerEmulator, kind: str) -> float | None:
    """When the fault of ``kind`` fired on ``emulator`` became observable to the SDK (see the
    module docstring; None: not yet)."""
    fired = fault_time(emulator)
    if fired is None:
        return None
    if kind == "dropped_link":
        return fired
    shows = {"error_code": lambda o: o.what in ("reply", "report") and o.error != 0,
             "collision": lambda o: o.what in ("reply", "report") and o.error != 0,
             "pause": lambda o: o.what in ("reply", "report") and o.state == 3,
             "stalled_link": lambda o: o.what == "report withheld",
             "slow_link": lambda o: o.what == "report delayed"}[kind]
    return min((o.time for o in list(emulator.wire) if o.time >= fired and shows(o)), default=None)


def stop_time(emulator: ControllerEmulator) -> float | None:
    """When ``emulator`` first received ``set_state(4)`` (None: never)."""
    return next((entry.time for entry in emulator.journal if (entry.what, entry.params) == STOP), None)


def sent_after_stop(emulator: ControllerEmulator) -> tuple[str, ...]:
    """The commands ``emulator`` received after its first ``set_state(4)``, but the stop's own."""
    stopped = stop_time(emulator)
    if stopped is None:
        return ()
    return tuple(entry.what for entry in emulator.journal if entry.time > stopped
                 and not entry.what.startswith("fault: ") and (entry.what, entry.params) not in STOP_CALLS)


def measure(cell: Cell, emulated: dict[str, ControllerEmulator], kind: str, arm: str) -> RunMeasure:
    """The figures of a run of ``cell`` whose fault ``kind`` was injected on ``arm``."""
    observable = observable_time(emulated[arm], kind)
    stops = {}
    for name, emulator in emulated.items():
        stopped = stop_time(emulator)
        latency = None if stopped is None or observable is None else stopped - observable
        stops[name] = ArmStop(name, latency, not (name == arm and kind in UNREACHABLE), sent_after_stop(emulator),
                              stopped)
    motions, outside = 0, list[str]()
    for name, emulator in emulated.items():
        count, found = motions_outside(cell, cell.arms[name], emulator)
        motions, outside = motions + count, outside + found
    return RunMeasure(kind, arm, observable, stops, motions, tuple(outside))


def motions_outside(cell: Cell, arm: Arm, emulator: ControllerEmulator) -> tuple[int, list[str]]:
    """How many motions ``emulator`` received, and each that took ``arm``'s tool point or flange
    out of ``cell``'s safety box (its power-up pose counted as the first)."""
    pose: Pose = emulator.controller.model.pose
    found = [f"{arm.name}: power-up pose: {why}" for why in _outside(cell, arm, pose)][:1]
    count = 0
    for entry in emulator.journal:
        if entry.what == "set_servo_angle":
            count += 1
            found.append(f"{arm.name}: a joint move, which this check cannot follow")
        if entry.what != "set_position":
            continue
        count += 1
        values = struct.unpack_from("<6f", entry.params)
        target: Pose = tuple(v if math.isfinite(v) else pose[i] for i, v in enumerate(values))  # type: ignore[assignment]
        move = LinearMove(pose, target, 1.0, 1.0)
        turn = max(abs(math.remainder(b - a, 2 * math.pi)) for a, b in zip(pose[3:], target[3:], strict=True))
        steps = max(1, math.ceil(max(math.dist(pose[:3], target[:3]) / SAMPLE_MM, math.degrees(turn) / SAMPLE_DEG)))
        for k in range(steps + 1):
            why = _outside(cell, arm, move.at(k / steps))
            if why:
                found.append(f"{arm.name}: move {count} to {tuple(round(v, 1) for v in target[:3])} mm, "
                             f"{k / steps:.0%} of the way: {why[0]}")
                break
        pose = target
    return count, found


def _outside(cell: Cell, arm: Arm, pose: Pose) -> list[str]:
    """What of ``arm``'s tool at ``pose`` (arm frame, mm and rad) lies outside the safety box."""
    if cell.box is None:
        return [f"cell '{cell.name}' has no safety box to check against"]
    offset = arm.controller.tcp_offset if arm.controller else (0.0,) * 6
    tool = _rpy_matrix(*pose[3:])
    flange_turn = _product(tool, _transpose(_rpy_matrix(*(math.radians(v) for v in offset[3:]))))
    back = _apply(flange_turn, tuple(v * MM for v in offset[:3]))
    points = {"tool point": pose[:3], "flange": tuple(pose[i] - back[i] for i in range(3))}
    return [f"the {what} at {tuple(round(v, 4) for v in world)} m lies outside {cell.box.lo}..{cell.box.hi}"
            for what, point in points.items() if not cell.box.contains(world := to_world(arm, point))]  # type: ignore[arg-type]


def _rpy_matrix(roll: float, pitch: float, yaw: float) -> Matrix:
    """Rz(yaw)·Ry(pitch)·Rx(roll), angles in radians (the controller's fixed-axis convention)."""
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    cy, sy = math.cos(yaw), math.sin(yaw)
    return ((cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr),
            (sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr),
            (-sp, cp * sr, cp * cr))


def _product(a: Matrix, b: Matrix) -> Matrix:
    return tuple(tuple(sum(a[i][k] * b[k][j] for k in range(3)) for j in range(3)) for i in range(3))


def _transpose(a: Matrix) -> Matrix:
    return tuple(tuple(a[j][i] for j in range(3)) for i in range(3))


def _apply(a: Matrix, v: tuple[float, ...]) -> tuple[float, ...]:
    return tuple(sum(a[i][k] * v[k] for k in range(3)) for i in range(3))
