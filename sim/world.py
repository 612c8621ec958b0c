"""The pybullet world of the paper's testbed: device, holder, bins, two arms, tools, cameras, faults.

Construction connects to nothing; ``setup()`` builds the world (headless, or a
window with ``gui=True``) and ``shutdown()`` tears it down. An executor starts an
action on an arm with ``begin()`` and calls ``step()`` to advance every running
action by one tick of the shared sim clock; ``step()`` returns the actions that
ended in that tick. Every tick in which something moved is checked for contacts
(see sim.collisions); a contact stops both arms and ends each running action
with a collision.
"""
from __future__ import annotations

import math
import time as wallclock
from collections.abc import Generator, Iterable
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Protocol

import numpy as np

from engine.actions import Action, ResolvedStep
from engine.cell import Cell
from engine.errors import EgrapError, UsageError
from engine.executor import FailureReason
from engine.pack_model import RetryPolicy
from engine.primitives import CORE_PRIMITIVES
from engine.roles import Role
from engine.yaml_source import load_document
from sim.build import (
    BENCH_DROP,
    BinBody,
    aabb,
    build_bin,
    build_holder,
    build_part,
    device_pose,
    part_pose,
    part_shapes,
)
from sim.bullet import pb
from sim.cameras import MAX_DEFOCUS_RADIUS, CameraSpec, Frame, Window, camera_pose, camera_specs, render
from sim.collisions import ArmBodies, Box, CollisionMonitor
from sim.events import Contact, SimEvent
from sim.faults import FaultDice, SimFaults
from sim.materials import MATERIALS
from sim.model import DeviceModel, ModelPart, ScrewVariant
from sim.motion import Trapezoid
from sim.poses import Pose, axis_angle, compose, invert, matrix, rotate_about, vec3
from sim.rig import JOINTS, WAYPOINT_SPACING, ArmRig, Timers, down_orientation

Failure = tuple[FailureReason, str]


class RecessLocator(Protocol):
    """Measures fine alignment from a micro-camera frame (perception's, injected from outside ``sim``)."""

    window_side: int | None  # px: the centre square of the frame it reads (None: the whole frame)

    def __call__(self, frame: Frame, tip: np.ndarray, head_z: float) -> np.ndarray | None:
        """The tool ``tip``'s lateral offset (m) from the screw axis seen in ``frame`` (the head's
        top at ``head_z``), or None when no head is found."""
        ...


Task = Generator[None, None, "Failure | None"]
UNREACHABLE = 1e-3  # m of IK error beyond which a target counts as out of reach
FINER = 4  # a move the IK misses is planned again with this many times the waypoints
HOME_TEMPLATE = "home"  # the world's own action that clears an arm out of the way
SCREW_SEARCH = 0.005  # m: for a perceived screw, the threaded screw this near the bit's axis is the one it meets
PART_SEARCH = 0.06    # m: for a perceived part, the part of its label this near the action's target is the one
RECESS_CHECK_SIDE = 120  # px: the centre square of a micro-camera frame whose light shows the recess
LIFT_OFF = 0.01  # m a tool left in contact by a failed action rises straight up before the action ends


class SimError(EgrapError):
    """The world was asked for something it cannot do (not set up, busy arm, unreachable pose...)."""


@dataclass(frozen=True)
class SimSettings:
    """Nominal physical and timing constants of the world (see docs/sim.md for how they were chosen)."""

    tick: float = 1 / 60                 # s per step()
    coarse_error: float = 0.00045        # m, 1 sigma per axis: perception + calibration error of a coarse pose
    measure_noise: float = 0.00005       # m, 1 sigma: micro-camera recess-centre measurement
    align_iteration_s: float = 20.0      # capture, detect, settle per fine-alignment iteration (docs/sim.md)
    align_speed: float = 0.005           # m/s of a fine correction
    button_press_s: float = 0.6          # the servo presses the driver's reverse button, and again to stop
    cup_radius: float = 0.008            # m, the suction cup
    pick_search: float = 0.03            # m a guarded pick or seat may travel past its target looking for contact
    guarded_speed: float = 0.01          # m/s of a guarded descent
    flip_max_deg_per_s: float = 60.0
    hold_tilt_deg: float = 60.0          # the holding arm leans away from the part it holds for
    scan_s: float = 0.5
    min_light: float = 35.0              # mean grey level the recess detector needs at the image centre
    slip_jitter: float = 0.0015          # m: how far a slipped part lands from where it lay
    render_frames: bool = True           # render the frames the run takes (align, scan)
    coarse_only: bool = False            # skip fine alignment: the bit seats at the coarse pose (ablation)


@dataclass
class _Attachment:
    parent: int
    kind: str      # "seat" (rests on), "thread" (screw still in), "grip" (vacuum), "bit" (on the driver bit)
    relative: Pose
    constraint: int


@dataclass
class _Running:
    action: Action
    started: float
    cursor: float                     # sim time the work so far has taken the arm up to
    task: Task = field(init=False)    # set once the run exists: the task works on the run
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    orientation: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    primitive: str | None = None
    engaged: str | None = None        # screw the bit sits in
    grasp: int | None = None          # body under a sealed cup (before the lift takes it)
    leaking: bool = False
    seated: bool = False              # the held drive was set back into the holder
    at_work: bool = False             # tool in intended contact with the device


class SimWorld:
    """The testbed in pybullet; see the module docstring for the protocol."""

    primitives = CORE_PRIMITIVES

    def __init__(self, cell: Cell, model: DeviceModel, *, seed: int = 0, faults: SimFaults | None = None,
                 gui: bool = False, settings: SimSettings | None = None, recess_locator: RecessLocator | None = None):
        """``recess_locator`` measures fine alignment from the micro-camera frame (perception's, built
        outside ``sim``); without one the world measures it from its own truth plus noise."""
        self.cell, self.model, self.seed, self.gui = cell, model, seed, gui
        self.recess_locator = recess_locator
        self.faults = faults or SimFaults()
        self.settings = settings or SimSettings()
        self.client: int | None = None
        self.timers = Timers()

    # --- life cycle -----------------------------------------------------------------------------
    def setup(self) -> None:
        if self.client is not None:
            raise SimError("the world is already set up")
        self.client = pb.connect(pb.GUI if self.gui else pb.DIRECT)
        if self.gui:
            pb.configureDebugVisualizer(pb.COV_ENABLE_GUI, 0, physicsClientId=self.client)
        self.rng = np.random.default_rng(self.seed)
        self.dice = FaultDice(self.faults, self.rng)
        self.tick, self.time = 0, 0.0
        self.first_side_up = True
        self.names: dict[int, str] = {}
        self.attachments: dict[int, _Attachment] = {}
        self.children: dict[int, set[int]] = {}
        self.running: dict[str, _Running] = {}
        self.collisions: list[Contact] = []
        self.bin_of: dict[str, str] = {}
        self.stack: dict[str, float] = {}
        self._moved = True
        self._boxes: dict[int, Box] | None = None
        self.resting: set[str] = set()  # arms whose tool rests on the device between actions (a hold)
        self._build()

    def shutdown(self) -> None:
        """Stop every arm and disconnect; safe to call twice."""
        if self.client is None:
            return
        self.running = {}
        pb.disconnect(physicsClientId=self.client)
        self.client = None

    def __enter__(self) -> SimWorld:
        self.setup()
        return self

    def __exit__(self, *exc: object) -> None:
        self.shutdown()

    def _build(self) -> None:
        c = self._require_setup()
        holder = self.cell.holder
        self.holder = build_holder(c, self.model, holder)
        self.names[self.holder] = "holder"
        self.bins: dict[str, BinBody] = {}
        for name, position in self.cell.bins.items():
            self.bins[name] = build_bin(c, name, position, holder, small=(name == "screws"))
            self.names[self.bins[name].body] = f"bin {name}"
        pose = device_pose(self.model, holder, True)
        self.body_of: dict[str, int] = {}
        self.part_of: dict[int, str] = {}
        self.missing: set[str] = set()
        for part in self.model.parts.values():
            if part.is_screw and self.dice.roll("missing_screw", part.id):
                self.missing.add(part.id)
                continue
            body = build_part(c, part, pose)
            self.body_of[part.id], self.part_of[body] = body, part.id
            self.names[body] = part.id
        for part in self.model.parts.values():
            if part.id in self.missing:
                continue
            parent = self.holder if part.host is None else self.body_of[part.host]
            self._attach(self.body_of[part.id], parent, "thread" if part.is_screw else "seat")
        self.rigs: dict[str, ArmRig] = {}
        for name, arm in self.cell.arms.items():
            rig = ArmRig(c, arm, holder, self.timers)
            self.names[rig.tool] = f"{name} tool"
            self.rigs[name] = rig
            q, error = rig.solve(np.asarray(arm.home), down_orientation())
            if error > UNREACHABLE:
                raise SimError(f"arm '{name}' cannot reach its home {arm.home} ({error * 1000:.1f} mm off)")
            rig.rest = q.copy()
        arm_of = {camera: arm.name for arm in self.cell.arms.values() for camera in arm.cameras}
        raw = load_document(self.cell.source).data.get("cameras", {}) if self.cell.source else {}
        self.cameras: dict[str, CameraSpec] = camera_specs(
            {n: v for n, v in raw.items() if n in arm_of}, arm_of,
            {a.name: a.tool.length for a in self.cell.arms.values()})
        self.monitor = CollisionMonitor(c, self.cell.margin, self.names)
        self.dropout = {body: MATERIALS[self.model.parts[p].material].depth_dropout
                        for body, p in self.part_of.items()}

    # --- bodies and attachments -----------------------------------------------------------------
    def _pose(self, body: int) -> Pose:
        p, q = pb.getBasePositionAndOrientation(body, physicsClientId=self.client)
        return (tuple(p), tuple(q))

    def _set_pose(self, body: int, pose: Pose) -> None:
        pb.resetBasePositionAndOrientation(body, pose[0], pose[1], physicsClientId=self.client)

    def _attach(self, child: int, parent: int, kind: str) -> None:
        relative = compose(invert(self._pose(parent)), self._pose(child))
        constraint = pb.createConstraint(parent, -1, child, -1, pb.JOINT_FIXED, (0, 0, 0), relative[0], (0, 0, 0),
                                         relative[1], physicsClientId=self.client)
        self.attachments[child] = _Attachment(parent, kind, relative, constraint)
        self.children.setdefault(parent, set()).add(child)
        self._boxes = None

    def _detach(self, child: int) -> _Attachment:
        record = self.attachments.pop(child)
        pb.removeConstraint(record.constraint, physicsClientId=self.client)
        self.children[record.parent].discard(child)
        self._boxes = None
        return record

    def _carry(self, parent: int) -> None:
        """Put everything attached under ``parent`` where its attachment says."""
        pending = [parent]
        while pending:
            here = pending.pop()
            pose = self._pose(here)
            for child in self.children.get(here, ()):
                self._set_pose(child, compose(pose, self.attachments[child].relative))
                pending.append(child)

    def _subtree(self, body: int) -> set[int]:
        found, pending = {body}, [body]
        while pending:
            for child in self.children.get(pending.pop(), ()):
                found.add(child)
                pending.append(child)
        return found

    def _root_of(self, body: int) -> int:
        while body in self.attachments:
            body = self.attachments[body].parent
        return body

    # --- queries ----------------------------------------------------------------------------------
    def location(self, part_id: str) -> str:
        """``device``, ``tool:<arm>``, ``bin:<name>``, ``loose`` or ``missing``."""
        if part_id not in self.model.parts:
            raise UsageError(f"no part '{part_id}' in model '{self.model.name}'")
        if part_id in self.missing:
            return "missing"
        if part_id in self.bin_of:
            return f"bin:{self.bin_of[part_id]}"
        root = self._root_of(self.body_of[part_id])
        if root == self.holder:
            return "device"
        for name, rig in self.rigs.items():
            if root == rig.tool:
                return f"tool:{name}"
        return "loose"

    def locations(self) -> dict[str, str]:
        return {p: self.location(p) for p in self.model.parts}

    def part_position(self, part_id: str) -> tuple[float, float, float] | None:
        body = self.body_of.get(part_id)
        return None if body is None else self._pose(body)[0]

    def pose_of(self, part_id: str) -> Pose:
        """The part's body pose now (world frame); SimError for a part this device lacks."""
        body = self.body_of.get(part_id)
        if body is None:
            raise SimError(f"part '{part_id}' is not in this device ({self.location(part_id)})")
        return self._pose(body)

    # --- rebuilding a run's state (a resumed run) ----------------------------------------------
    def put_in_bin(self, part_id: str, bin_name: str | None) -> None:
        """The part leaves the device at once into ``bin_name`` (or falls beside it): a completed
        removal of an earlier run replayed into a fresh world. Only a part in the device moves."""
        self._require_setup()
        where = self.location(part_id)
        if where != "device":
            raise SimError(f"cannot replay the removal of '{part_id}': it is {where}, not in the device")
        if bin_name is not None and bin_name not in self.bins:
            raise SimError(f"cannot replay the removal of '{part_id}': no bin '{bin_name}' in the cell")
        body = self.body_of[part_id]
        self._detach(body)
        self._drop(body, self.bins[bin_name] if bin_name else None)

    def put_on_tool(self, part_id: str, arm: str) -> None:
        """The part rides ``arm``'s tool at once, under its tip: an earlier run's unscrew (or lift)
        that completed before the part was dropped, replayed into a fresh world."""
        self._require_setup()
        where = self.location(part_id)
        if where != "device":
            raise SimError(f"cannot put '{part_id}' on the {arm} tool: it is {where}, not in the device")
        body = self.body_of[part_id]
        self._detach(body)
        tip, _ = self.rigs[arm].tip()
        half = self.model.parts[part_id].size[2] / 2
        self._set_pose(body, ((float(tip[0]), float(tip[1]), float(tip[2]) - half), self._pose(body)[1]))
        self._attach(body, self.rigs[arm].tool, "bit" if self.model.parts[part_id].is_screw else "grip")
        self._moved = True

    def turn_over(self) -> None:
        """Seat the device in the holder the other way up at once: a completed flip replayed."""
        self._require_setup()
        root = self.body_of[self.model.root]
        self._detach(root)
        self.first_side_up = not self.first_side_up
        seated = device_pose(self.model, self.cell.holder, self.first_side_up)
        self._set_pose(root, part_pose(seated, self.model.parts[self.model.root]))
        self._carry(root)
        self._attach(root, self.holder, "seat")
        self._moved = True

    def screw_held(self, part_id: str) -> bool:
        """Whether the screw is still threaded into the device (ground truth)."""
        body = self.body_of.get(part_id)
        return body is not None and body in self.attachments and self.attachments[body].kind == "thread"

    def tool_tip(self, arm: str) -> tuple[float, float, float]:
        return vec3(self.rigs[arm].tip()[0])

    def busy(self, arm: str) -> bool:
        return arm in self.running

    @property
    def side_up(self) -> str:
        return self.model.sides[0] if self.first_side_up else self.model.sides[1]

    # --- the protocol -----------------------------------------------------------------------------
    def _require_setup(self) -> int:
        """The pybullet client of the set-up world; SimError before ``setup()`` or after ``shutdown()``."""
        if self.client is None:
            raise SimError("the world is not set up; call setup() first")
        return self.client

    def begin(self, arm: str, action: Action) -> None:
        """Start ``action`` on ``arm`` at the current sim time; it runs as ``step()`` is called."""
        self._require_setup()
        if arm not in self.rigs:
            raise UsageError(f"no arm '{arm}' in cell '{self.cell.name}' (arms: {', '.join(self.rigs)})")
        if arm in self.running:
            raise SimError(f"arm '{arm}' is busy with {self.running[arm].action.id}")
        unknown = sorted({s.primitive for s in action.steps} - self.primitives)
        if unknown:
            raise SimError(f"the sim cannot run {', '.join(unknown)} (action {action.id})")
        if action.capability not in self.cell.arms[arm].capabilities:
            raise SimError(f"arm '{arm}' lacks capability '{action.capability}' for {action.id}")
        run = _Running(action, self.time, self.time)
        run.orientation = self._orientation_for(arm, action)
        run.task = self._run(arm, run)
        self.running[arm] = run

    def step(self) -> list[SimEvent]:
        """Advance the clock one tick and every running action with it; the actions that ended."""
        self._require_setup()
        started = wallclock.perf_counter()
        render_before, ik_before = self.timers.render, self.timers.ik
        self.tick += 1
        self.time = self.tick * self.settings.tick
        self.timers.ticks += 1
        self.timers.contact_queries = self.monitor.queries
        events = []
        for arm, run in list(self.running.items()):
            try:
                next(run.task)
            except StopIteration as stop:
                del self.running[arm]
                events.append(self._event(arm, run, stop.value))
        if self._moved:
            self._moved = False
            contact = self.monitor.check(self._arm_bodies(), self._device_boxes(), self.time)
            if contact is not None:
                events += self._stop_for(contact)
        spent = wallclock.perf_counter() - started
        self.timers.step += spent - (self.timers.render - render_before) - (self.timers.ik - ik_before)
        return events

    def run(self, arm: str, action: Action, limit: float = 600.0) -> SimEvent:
        """Run one action to its end while nothing else starts (for tests and one-arm scripts)."""
        self.begin(arm, action)
        deadline = self.time + limit
        while self.time < deadline:
            for event in self.step():
                if event.action == action.id:
                    return event
        raise SimError(f"action {action.id} did not end within {limit} s of sim time")

    def stop_all(self, detail: str = "stopped") -> list[SimEvent]:
        """Stop every running action now (Ctrl-C, a safety stop); each ends as stopped, now."""
        events = [self._event(arm, run, (FailureReason.STOPPED, detail), cursor=self.time)
                  for arm, run in self.running.items()]
        for run in self.running.values():
            run.task.close()
        self.running = {}
        return events

    def _stop_for(self, contact: Contact) -> list[SimEvent]:
        self.collisions.append(contact)
        events = [self._event(arm, run, (FailureReason.COLLISION, contact.describe()), cursor=self.time)
                  for arm, run in self.running.items()]
        for run in self.running.values():
            run.task.close()
        self.running = {}
        return events

    def _event(self, arm: str, run: _Running, failure: Failure | None, cursor: float | None = None) -> SimEvent:
        end = self.tool_tip(arm)
        finished = max(cursor if cursor is not None else run.cursor, run.started)
        if failure is None:
            return SimEvent(run.action.id, arm, True, run.started, finished, end)
        return SimEvent(run.action.id, arm, False, run.started, finished, end, failure[0], failure[1], run.primitive)

    def _arm_bodies(self) -> list[ArmBodies]:
        out = []
        for name, rig in self.rigs.items():
            run = self.running.get(name)
            carried = tuple(sorted(self._subtree(rig.tool) - {rig.tool}))
            at_work = bool(run and run.at_work) or name in self.resting
            out.append(ArmBodies(name, rig.body, (-1, *JOINTS), rig.tool, carried, at_work))
        return out

    def _device_boxes(self) -> dict[int, Box]:
        """Boxes of the holder and everything seated in it, recomputed only after the device changed."""
        if self._boxes is None:
            self._boxes = {b: self.monitor.box(b) for b in sorted(self._subtree(self.holder))}
        return self._boxes

    # --- running an action ------------------------------------------------------------------------
    def _orientation_for(self, arm: str, action: Action) -> tuple[float, float, float, float]:
        if action.role is Role.LET_GO or action.template == HOME_TEMPLATE:
            return self.rigs[arm].tip()[1]
        body = self._body_for(action)
        if action.role is Role.TAKE_HOLD and body is not None:
            # lean away from the part being worked on and towards the holding arm's own base
            part = np.asarray(self._pose(body)[0])
            target = np.asarray(action.target)
            away, home = target - part, np.asarray(self.cell.arms[arm].base) - target
            lean = np.zeros(3)
            for v in (away, home):
                v = np.array([v[0], v[1], 0.0])
                n = float(np.linalg.norm(v))
                lean += v / n if n > 1e-6 else 0.0
            norm = float(np.linalg.norm(lean))
            lean = lean / norm if norm > 1e-6 else np.array([1.0, 0.0, 0.0])
            return down_orientation(lean, math.radians(self.settings.hold_tilt_deg))
        return down_orientation()

    def _body_for(self, action: Action) -> int | None:
        """The body of the part ``action`` is for: by the model's id, or for a perceived id the part
        of its label nearest the action's target within ``PART_SEARCH``."""
        if action.part in self.body_of:
            return self.body_of[action.part]
        near = sorted((math.dist(self._pose(body)[0], action.target), body) for p, body in self.body_of.items()
                      if self.model.parts[p].label == action.label and self.location(p) == "device")
        return near[0][1] if near and near[0][0] <= PART_SEARCH else None

    def _run(self, arm: str, run: _Running) -> Task:
        handlers = {"approach": self._approach, "align": self._align, "seat": self._seat, "rotate": self._rotate,
                    "retract": self._retract, "pick": self._pick, "lift": self._lift, "place": self._place,
                    "release": self._release, "flip": self._flip, "scan": self._scan}
        for step in run.action.steps:
            run.primitive = step.primitive
            run.at_work = step.primitive not in ("approach", "scan") and not (
                step.primitive == "place" and step.bin is not None)
            failure = yield from handlers[step.primitive](arm, run, step)
            if failure is not None:
                self._let_go_after_failure(arm, run)
                if run.at_work:  # a tool left on the device (a bit on a screw head) lifts straight off it
                    tip, _ = self.rigs[arm].tip()
                    yield from self._move(arm, run, tip + np.array([0.0, 0.0, LIFT_OFF]), self.settings.guarded_speed)
                    self.resting.discard(arm)  # off the device now: an idle arm like any other
                return failure
        run.at_work = False
        return None

    def _let_go_after_failure(self, arm: str, run: _Running) -> None:
        """A failed action switches the vacuum off and leaves the part where it is."""
        run.grasp = None
        run.engaged = None

    def _speed(self, arm: str, step: ResolvedStep | None, default: float | None = None) -> float:
        limit = self.cell.arms[arm].speed
        speed = float(step.params.get("speed", default or limit)) if step is not None else (default or limit)
        speed = min(speed, limit)
        return min(speed, self.cell.max_speed) if self.cell.max_speed else speed

    def _wait(self, run: _Running, seconds: float) -> Generator[None, None, None]:
        end = run.cursor + max(0.0, seconds)
        while self.time < end:
            yield
        run.cursor = end

    def _move(self, arm: str, run: _Running, tip: np.ndarray, speed: float,
              orientation: tuple[float, float, float, float] | None = None) -> Generator[None, None, None]:
        """Tool tip along a straight line to ``tip`` on a trapezoidal profile, joints from IK."""
        rig = self.rigs[arm]
        orientation = orientation or run.orientation
        path, distance, error = rig.plan(np.asarray(tip, dtype=float), orientation)
        if error > UNREACHABLE:  # a wrist flip on the way can strand the IK: waypoints closer together
            path, distance, error = rig.plan(np.asarray(tip, dtype=float), orientation, WAYPOINT_SPACING / FINER)
        if error > UNREACHABLE:
            raise SimError(f"arm '{arm}' cannot reach {np.round(tip, 4).tolist()} for {run.action.id} "
                           f"({error * 1000:.1f} mm off)")
        turn_equivalent = 0.1 * (path.joints[-1] - path.joints[0]).__abs__().max()  # wrist turns cost time too
        profile = Trapezoid(max(distance, turn_equivalent), speed, self.cell.arms[arm].acceleration)
        start, duration = run.cursor, profile.duration
        while True:
            t = self.time - start
            s = 1.0 if duration <= 0 else profile.position(min(t, duration)) / profile.distance
            rig.set_joints(path.at(s))
            self._carry(rig.tool)
            self._moved = True
            if t >= duration:
                break
            yield
        run.cursor = start + duration

    def _target(self, run: _Running, step: ResolvedStep) -> np.ndarray:
        return np.asarray(step.pose, dtype=float) + run.offset

    # --- primitives -------------------------------------------------------------------------------
    def _approach(self, arm: str, run: _Running, step: ResolvedStep) -> Task:
        if step.pose is None:
            return None
        if step.params.get("upright"):
            yield from self._move(arm, run, np.asarray(step.pose), self._speed(arm, step), down_orientation())
            return None
        if not run.offset.any() and run.action.template != HOME_TEMPLATE:
            sigma = self.settings.coarse_error
            run.offset = np.array([self.rng.normal(0, sigma), self.rng.normal(0, sigma), 0.0])
        yield from self._move(arm, run, self._target(run, step), self._speed(arm, step))
        return None

    def _screw_body(self, arm: str, run: _Running) -> int | None:
        """The screw the action is for: the model's part of that id, or, for an id the model does
        not know (a perceived part), the threaded screw whose axis is nearest the bit within
        ``SCREW_SEARCH`` (what the bit would meet)."""
        part = run.action.part
        if part is None:
            return None
        if part in self.model.parts:
            return self.body_of[part] if part in self.body_of and self.model.parts[part].is_screw else None
        tip = np.asarray(self.rigs[arm].tip()[0])
        near = sorted((float(np.hypot(*(tip[:2] - np.asarray(self._pose(body)[0][:2])))), body)
                      for p, body in self.body_of.items() if self.model.parts[p].is_screw and self.screw_held(p))
        return near[0][1] if near and near[0][0] <= SCREW_SEARCH else None

    def _variant(self, screw: str) -> ScrewVariant:
        """The screw variant of part ``screw``; SimError for a part that is not a screw."""
        variant = self.model.parts[screw].variant
        if variant is None:
            raise SimError(f"part '{screw}' is not a screw: it has no screw variant")
        return variant

    def _align(self, arm: str, run: _Running, step: ResolvedStep) -> Task:
        """Fine alignment: per iteration a micro-camera frame; when the recess is found, correct by the
        measured offset until it is within tolerance. The offset is the ``recess_locator``'s reading of
        the frame when the world has one, else the truth plus ``measure_noise`` (an emulation).
        Coarse-only settings skip it (no frame, no time)."""
        if self.settings.coarse_only:
            return None
        tolerance = float(step.params.get("tolerance", 0.0003))
        camera = str(step.params.get("camera", ""))
        dwell = float(step.params.get("dwell", 0.0))
        dim = self.dice.roll("dim_light", run.action.id)
        screw = self._screw_body(arm, run)
        window = self._align_window(camera)
        for _ in range(int(step.params.get("max_iterations", 3))):
            frame = self._take(camera, light=0.1 if dim else 1.0, window=window) if camera in self.cameras else None
            yield from self._wait(run, dwell + self.settings.align_iteration_s)
            if screw is None or (frame is not None and not self._recess_visible(frame)):
                continue
            measured = self._measure_offset(arm, screw, frame, run.action.target[2])
            if measured is None:
                break  # the locator finds no head from here: the seat goes at the pose it has
            if float(np.hypot(*measured)) <= tolerance:
                break
            tip, _ = self.rigs[arm].tip()
            correction = np.array([-measured[0], -measured[1], 0.0])
            run.offset = run.offset + correction
            yield from self._move(arm, run, tip + correction, self.settings.align_speed)
        return None

    def _align_window(self, camera: str) -> Window | None:
        """What of the alignment frame to render: the centre square the recess locator reads, or,
        without one, the square whose light the world checks (None: the whole frame, or no camera)."""
        if camera not in self.cameras:
            return None
        least = RECESS_CHECK_SIDE + 2 * MAX_DEFOCUS_RADIUS  # the light check's square and its blur
        side = least if self.recess_locator is None else self.recess_locator.window_side
        return None if side is None else Window.centred(self.cameras[camera], max(side, least))

    def _measure_offset(self, arm: str, screw: int, frame: Frame | None, head_z: float) -> np.ndarray | None:
        """The tip's lateral offset from the screw axis as fine alignment measures it: from the frame
        by the recess locator (None: the head was not found, or no frame), else the truth plus noise."""
        if self.recess_locator is None:
            return self._lateral_error(arm, screw) + self.rng.normal(0, self.settings.measure_noise, 2)
        if frame is None:
            return None
        found = self.recess_locator(frame, np.asarray(self.rigs[arm].tip()[0]), head_z)
        return None if found is None else np.asarray(found, dtype=float)[:2]

    def _recess_visible(self, frame: Frame) -> bool:
        """Light enough and not flared at the centre of the frame for the recess to show."""
        h, w = frame.rgb.shape[:2]
        half = RECESS_CHECK_SIDE // 2
        centre = frame.rgb[h // 2 - half:h // 2 + half, w // 2 - half:w // 2 + half].astype(np.float32).mean(axis=2)
        return float(centre.mean()) >= self.settings.min_light and float((centre >= 250).mean()) < 0.3

    def _lateral_error(self, arm: str, screw: int) -> np.ndarray:
        tip, _ = self.rigs[arm].tip()
        return tip[:2] - np.asarray(self._pose(screw)[0][:2])

    def _head_top(self, screw: int) -> float:
        return float(aabb(self._require_setup(), screw)[1][2])

    def _seat(self, arm: str, run: _Running, step: ResolvedStep) -> Task:
        """Guarded axial move: the bit drops into the recess only within the capture tolerance."""
        depth = float(step.params.get("depth", 0.0015))
        speed = self._speed(arm, step, self.settings.guarded_speed)
        tip, _ = self.rigs[arm].tip()
        target = self._target(run, step)
        screw = self._screw_body(arm, run)
        part = None if screw is None else self.part_of[screw]
        if part is None or screw is None or not self.screw_held(part):
            yield from self._move(arm, run, np.array([tip[0], tip[1], target[2]]), speed)
            return (FailureReason.FAILED_ENGAGEMENT, "no screw head under the bit: the seat found no contact")
        variant = self._variant(part)
        off = float(np.hypot(*self._lateral_error(arm, screw)))
        top = self._head_top(screw)
        if off > variant.head_diameter / 2 + 0.002:
            yield from self._move(arm, run, np.array([tip[0], tip[1], target[2]]), speed)
            return (FailureReason.FAILED_ENGAGEMENT, f"no screw head under the bit ({off * 1000:.2f} mm off "
                                                     "its axis): the seat found no contact")
        if off > variant.capture_tolerance:
            yield from self._move(arm, run, np.array([tip[0], tip[1], top]), speed)
            return (FailureReason.FAILED_ENGAGEMENT,
                    f"cam-out: bit {off * 1000:.2f} mm off the screw axis, capture tolerance "
                    f"{variant.capture_tolerance * 1000:.2f} mm")
        yield from self._move(arm, run, np.array([tip[0], tip[1], top - depth]), speed)
        run.engaged = part
        return None

    def _rotate(self, arm: str, run: _Running, step: ResolvedStep) -> Task:
        """Back the screw out: time from its thread length, pitch and the driver's rpm; the bit follows
        the rising head; at the end the freed screw rides the bit."""
        if run.engaged is None:
            return (FailureReason.FAILED_ENGAGEMENT, "rotate without the bit seated in a recess")
        part = self.model.parts[run.engaged]
        variant = self._variant(run.engaged)
        screw = self.body_of[run.engaged]
        rpm = self.cell.arms[arm].tool.rpm or 200.0
        loosen = step.params.get("direction", "loosen") == "loosen"
        stuck = self.dice.roll("screw_not_out", run.engaged) if loosen else False
        rise = variant.shank_length - (variant.thread_pitch if stuck else 0.0)
        yield from self._wait(run, self.settings.button_press_s)
        duration = (rise / variant.thread_pitch) * 60.0 / rpm
        outward = matrix(self._pose(screw)[1])[:, 2] * part.outward
        record = self.attachments[screw]
        seat_relative = record.relative
        tip, _ = self.rigs[arm].tip()
        start = run.cursor
        rig = self.rigs[arm]
        path, _, _ = rig.plan(tip + outward * rise, run.orientation)
        while True:
            f = min(1.0, (self.time - start) / duration)
            lifted = compose(self._pose(record.parent), seat_relative)
            lifted = (vec3(np.asarray(lifted[0]) + outward * rise * f), lifted[1])
            record.relative = compose(invert(self._pose(record.parent)), lifted)
            self._set_pose(screw, lifted)
            self._boxes = None
            rig.set_joints(path.at(f))
            self._moved = True
            if f >= 1.0:
                break
            yield
        run.cursor = start + duration
        yield from self._wait(run, self.settings.button_press_s)
        run.engaged = None
        if not stuck:
            self._detach(screw)
            self._attach(screw, rig.tool, "bit")
        return None

    def _retract(self, arm: str, run: _Running, step: ResolvedStep) -> Task:
        if step.pose is None:
            return None
        yield from self._move(arm, run, self._target(run, step), self._speed(arm, step))
        return None

    def _held(self, arm: str) -> list[int]:
        return sorted(self.children.get(self.rigs[arm].tool, ()))

    def _place(self, arm: str, run: _Running, step: ResolvedStep) -> Task:
        if step.bin is not None:
            if step.pose is None:
                raise SimError(f"{run.action.id}: bin '{step.bin}' has no pose")
            yield from self._move(arm, run, np.asarray(step.pose, dtype=float), self._speed(arm, step))
            return None
        held = self._held(arm)
        root = self.body_of[self.model.root]
        if root in held and step.pose is not None:
            # the drive goes back into the holder, which locates it; the tool keeps its grip
            seated = device_pose(self.model, self.cell.holder, self.first_side_up)
            root_pose = part_pose(seated, self.model.parts[self.model.root])
            flange = compose(root_pose, invert(self.attachments[root].relative))
            axis = matrix(flange[1])[:, 2]
            tip = np.asarray(flange[0]) + axis * self.rigs[arm].length
            yield from self._move(arm, run, tip, self._speed(arm, step), orientation=flange[1])
            run.seated = True
            return None
        if step.pose is not None:
            yield from self._move(arm, run, self._target(run, step), self._speed(arm, step))
        return None

    def _release(self, arm: str, run: _Running, step: ResolvedStep) -> Task:
        yield from self._wait(run, float(step.params.get("dwell", 0.0)))
        tip, _ = self.rigs[arm].tip()
        root = self.body_of[self.model.root]
        for body in self._held(arm):
            self._detach(body)
            if body == root and run.seated:
                self._attach(body, self.holder, "seat")
                continue
            target = next((b for b in self.bins.values() if b.contains(tip)), None)
            self._drop(body, target)
        run.grasp = None
        self.resting.discard(arm)
        return None

    def _drop(self, body: int, into: BinBody | None) -> None:
        """Let a body fall: into a bin it rests on the bin floor (or the pile there), else where it lands."""
        pose = self._pose(body)
        lo, hi = aabb(self._require_setup(), body)
        below = pose[0][2] - lo[2]
        part = self.part_of.get(body)
        if into is not None:
            jitter = self.rng.uniform(-0.5, 0.5, 2) * np.asarray(into.half)
            small = max(hi[0] - lo[0], hi[1] - lo[1]) < 0.012
            base = into.floor_z + (0.0 if small else self.stack.get(into.name, 0.0))
            if not small:
                self.stack[into.name] = self.stack.get(into.name, 0.0) + float(hi[2] - lo[2])
                jitter = jitter * 0.1
            self._set_pose(body, ((into.center[0] + jitter[0], into.center[1] + jitter[1], base + below), pose[1]))
            if part is not None:
                self.bin_of[part] = into.name
        else:
            start = (pose[0][0], pose[0][1], lo[2] - 1e-4)
            hit = pb.rayTest(start, (start[0], start[1], start[2] - 1.0), physicsClientId=self.client)[0]
            floor = hit[3][2] if hit[0] >= 0 else self.cell.holder[2] - 0.02
            self._set_pose(body, ((pose[0][0], pose[0][1], floor + below), pose[1]))
        self._carry(body)
        self._moved = True

    def _pick(self, arm: str, run: _Running, step: ResolvedStep) -> Task:
        """Guarded descent until the cup touches a part; with ``vacuum`` it must seal on a flat region,
        without it the cup only presses (a hold)."""
        rig = self.rigs[arm]
        if step.pose is not None:
            yield from self._move(arm, run, self._target(run, step), self.settings.guarded_speed * 5)
        tip, _ = rig.tip()  # the guarded descent goes straight down, whatever the tool's lean
        body, contact = self._first_below(tip + np.array([0.0, 0.0, 0.002]), 0.002 + self.settings.pick_search)
        reach = tip - np.array([0.0, 0.0, self.settings.pick_search])
        if body not in self.part_of or self.location(self.part_of[body]) != "device":
            what = self.names.get(body, "nothing")
            yield from self._move(arm, run, reach, self.settings.guarded_speed)
            verb = "seal on" if "vacuum" in step.params else "press"
            return (FailureReason.LOST_SUCTION, f"the cup found no part to {verb} within "
                                                f"{self.settings.pick_search * 1000:.0f} mm (touched {what})")
        yield from self._move(arm, run, contact, self.settings.guarded_speed)
        part = self.model.parts[self.part_of[body]]
        if "vacuum" in step.params:
            if not self._seals(part, body, contact):
                return (FailureReason.LOST_SUCTION, f"no seal: the cup is not on a flat region of '{part.id}'")
            run.leaking = self.dice.roll("vacuum_leak", run.action.id)
            run.grasp = body
        self.resting.add(arm)
        yield from self._wait(run, float(step.params.get("dwell", 0.0)))
        return None

    def _first_below(self, start: np.ndarray, depth: float) -> tuple[int, np.ndarray]:
        """The device part whose surface a vertical probe from ``start`` meets first within ``depth``,
        with the contact point ((-1, end) if none); from the parts' own shapes, not a ray cast, so the
        probe never sees the tool it starts in."""
        best, best_z = -1, start[2] - depth
        for body in self._device_boxes():
            part_id = self.part_of.get(body)
            if part_id is None:
                continue
            position, orientation = self._pose(body)
            rotation = matrix(orientation)
            for shape in part_shapes(self.model.parts[part_id]):
                if not shape.collides:
                    continue
                local = rotation.T @ (np.asarray(start) - np.asarray(position)) - np.asarray(shape.offset)
                hx, hy, hz = shape.half
                inside = (local[0] ** 2 + local[1] ** 2 <= hx * hx) if shape.kind == pb.GEOM_CYLINDER \
                    else (abs(local[0]) <= hx and abs(local[1]) <= hy)
                if not inside:
                    continue
                centre_z = (np.asarray(position) + rotation @ np.asarray(shape.offset))[2]
                top = float(centre_z + hz)
                if best_z < top <= start[2] + 1e-9:
                    best, best_z = body, top
        return best, np.array([start[0], start[1], best_z])

    def _seals(self, part: ModelPart, body: int, contact: np.ndarray) -> bool:
        pose = self._pose(body)
        rotation = matrix(pose[1])
        local = rotation.T @ (contact - np.asarray(pose[0]))
        face = "top" if rotation[2, 2] > 0 else "bottom"
        return any(r.face == face and r.holds_cup((float(local[0]), float(local[1])), self.settings.cup_radius)
                   for r in part.suction)

    def _resisting(self, body: int) -> list[str]:
        """Screws still threaded into something that would stay behind if ``body`` were lifted."""
        moving = self._subtree(body)
        found = []
        for b in moving:
            record = self.attachments.get(b)
            if record is None or record.kind != "thread":
                continue
            into = self.model.parts[self.part_of[b]].threads_into
            if into is None or self.body_of.get(into) not in moving:
                found.append(self.part_of[b])
        return sorted(found)

    def _lift(self, arm: str, run: _Running, step: ResolvedStep) -> Task:
        """Guarded lift: stops on resistance while a screw still holds what is lifted; a leaking seal
        lets the part slip back during the lift."""
        if run.grasp is None:
            return (FailureReason.LOST_SUCTION, "lift with no part sealed under the cup")
        body = run.grasp
        tip, _ = self.rigs[arm].tip()
        speed = self._speed(arm, step)
        holding = self._resisting(body)
        if holding:
            yield from self._move(arm, run, tip + np.array([0.0, 0.0, 0.0005]), speed)
            limit = step.params.get("max_resistance")
            return (FailureReason.RESISTANCE_STOP, f"resistance above {limit} N lifting '{self.part_of[body]}': "
                                                   f"held by {', '.join(holding)}")
        seat = self._detach(body)
        self._attach(body, self.rigs[arm].tool, "grip")
        target = np.array([tip[0], tip[1], step.pose[2] + run.offset[2]]) if step.pose is not None else tip
        if run.leaking:
            slip_at = self.rng.uniform(0.3, 0.9)
            yield from self._move(arm, run, tip + (target - tip) * slip_at, speed)
            self._detach(body)
            before = compose(self._pose(seat.parent), seat.relative)
            jitter = self.rng.uniform(-1, 1, 2) * self.settings.slip_jitter
            self._set_pose(body, ((before[0][0] + jitter[0], before[0][1] + jitter[1], before[0][2]), before[1]))
            self._attach(body, seat.parent, "seat")
            self._carry(body)
            run.grasp = None
            return (FailureReason.LOST_SUCTION, f"vacuum seal leaked during the lift: '{self.part_of[body]}' slipped "
                                                "back")
        yield from self._move(arm, run, target, speed)
        return None

    def _flip(self, arm: str, run: _Running, step: ResolvedStep) -> Task:
        """Turn the held drive over about a world axis, in mid-air under the cup; the face that was
        down ends at the cup."""
        held = self._held(arm)
        root = self.body_of[self.model.root]
        if root not in held:
            return (FailureReason.LOST_SUCTION, "flip without the drive held")
        axis = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0)}[str(step.params.get("axis", "x"))]
        angle = math.radians(float(step.params.get("angle", 180.0)))
        tip, _ = self.rigs[arm].tip()
        lo, hi = aabb(self._require_setup(), root)
        pivot = np.array([tip[0], tip[1], (tip[2] + lo[2]) / 2])
        radius = float(np.linalg.norm(np.maximum(np.abs(lo - pivot), np.abs(hi - pivot))))
        rate = min(float(step.params.get("speed", 0.2)) / max(radius, 1e-3),
                   math.radians(self.settings.flip_max_deg_per_s))
        duration = angle / rate
        start_pose = self._pose(root)
        tool = self.rigs[arm].tool
        record = self.attachments[root]
        start = run.cursor
        while True:
            f = min(1.0, (self.time - start) / duration)
            pose = rotate_about(start_pose, pivot, axis_angle(axis, angle * f))
            record.relative = compose(invert(self._pose(tool)), pose)
            self._set_pose(root, pose)
            self._carry(root)
            self._moved = True
            if f >= 1.0:
                break
            yield
        run.cursor = start + duration
        if abs(angle - math.pi) < 1e-6:
            self.first_side_up = not self.first_side_up
        return None

    def _scan(self, arm: str, run: _Running, step: ResolvedStep) -> Task:
        if step.pose is not None:
            yield from self._move(arm, run, np.asarray(step.pose, dtype=float), self._speed(arm, step))
        camera = str(step.params.get("camera", next(iter(self.cameras), "")))
        if camera in self.cameras:
            self._take(camera)
        yield from self._wait(run, self.settings.scan_s)
        return None

    # --- cameras ----------------------------------------------------------------------------------
    def _take(self, camera: str, light: float = 1.0, window: Window | None = None) -> Frame | None:
        """A frame the run itself takes (fine alignment, scans); rendered unless the settings say not."""
        if not self.settings.render_frames:
            return None
        return self.render(camera, light=light, window=window)

    def render(self, camera: str, *, light: float = 1.0, window: Window | None = None) -> Frame:
        """The camera's frame now: RGB (and depth for an RGB-D camera), K and camera-to-world; only
        ``window``'s part of it when given."""
        client = self._require_setup()
        if camera not in self.cameras:
            raise UsageError(f"no camera '{camera}' on an arm of cell '{self.cell.name}' "
                             f"(cameras: {', '.join(self.cameras) or 'none'})")
        spec = self.cameras[camera]
        rig = self.rigs[spec.arm]
        position, orientation = self._pose(rig.tool)
        pose = camera_pose(spec, np.asarray(position), matrix(orientation))
        glare = self.dice.roll("reflections", f"{camera}@{self.time:.2f}")
        started = wallclock.perf_counter()
        frame = render(client, spec, pose, self.time, self.rng, dropout_of=self.dropout, light=light,
                       glare=glare, bench_z=self.cell.holder[2] - BENCH_DROP, window=window)
        self.timers.render += wallclock.perf_counter() - started
        self.timers.frames += 1
        self.timers.by_camera[camera] = self.timers.by_camera.get(camera, 0) + 1
        return frame

    def home_action(self, arm: str) -> Action:
        """An action that takes ``arm``'s tool back to its home pose (to clear the way for the other arm)."""
        spec = self.cell.arms[arm]
        tip = self.tool_tip(arm)
        up = ResolvedStep("approach", (tip[0], tip[1], max(tip[2], spec.home[2])), MappingProxyType({}))
        home = ResolvedStep("approach", spec.home, MappingProxyType({"upright": True}))
        return Action(f"{arm}/home", HOME_TEMPLATE, min(spec.capabilities), (up, home), RetryPolicy(), None,
                      None, None, spec.home)

    def at_home(self, arm: str, tolerance: float = 0.005) -> bool:
        return math.dist(self.tool_tip(arm), self.cell.arms[arm].home) <= tolerance

    def move_tool(self, arm: str, tip: Iterable[float],
                  orientation: tuple[float, float, float, float] | None = None) -> None:
        """Put an idle arm's tool tip at ``tip`` at once (tool straight down, or turned to ``orientation``,
        an x, y, z, w quaternion of the tool frame), e.g. for a camera view."""
        self._require_setup()
        if arm in self.running:
            raise SimError(f"arm '{arm}' is busy")
        _, error = self.rigs[arm].solve(np.asarray(list(tip), dtype=float), orientation or down_orientation())
        if error > UNREACHABLE:
            raise SimError(f"arm '{arm}' cannot reach {list(tip)}")
        self._carry(self.rigs[arm].tool)
        self._moved = True

