"""What is in the pybullet world of the paper's testbed, and its clock: device, holder, bins, two
arms, tools, cameras, faults, the bodies and what each is attached to, and queries on them.

Construction connects to nothing; ``setup()`` builds the world (headless, or a
window with ``gui=True``) and ``shutdown()`` tears it down. ``step()`` advances
every running action by one tick of the shared sim clock and returns the actions
that ended in that tick. Every tick in which something moved is checked for
contacts (see sim.collisions); a contact stops both arms and ends each running
action with a collision. How the primitives act on the world is ``sim.primitives``;
``sim.testbed.SimWorld`` starts actions on it.
"""
from __future__ import annotations

import math
import time as wallclock
from collections.abc import Generator, Iterable
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Protocol, Self

import numpy as np

from engine.actions.factory import Action, ResolvedStep
from engine.cell.arm_reach import REACHED
from engine.cell.model import Cell
from engine.errors import EgrapError, UsageError
from engine.pack.model import RetryPolicy
from engine.pack.yaml_source import load_document
from engine.records import FailureReason
from sim.adhesive import GlueJoint
from sim.build import (
    BENCH_DROP,
    BinBody,
    aabb,
    build_bin,
    build_holder,
    build_part,
    device_pose,
    part_pose,
)
from sim.bullet import pb
from sim.cameras import CameraSpec, Frame, Window, camera_pose, camera_specs, render
from sim.collisions import ArmBodies, Box, CollisionMonitor
from sim.events import Contact, SimEvent
from sim.faults import FaultDice, SimFaults
from sim.materials import MATERIALS
from sim.model import DeviceModel
from sim.poses import Pose, compose, invert, matrix, vec3
from sim.rig import ArmRig, Timers, down_orientation

Failure = tuple[FailureReason, str]


class RecessLocator(Protocol):
    """Measures fine alignment from a micro-camera frame (perception's, injected from outside ``sim``)."""

    window_side: int | None  # px: the centre square of the frame it reads (None: the whole frame)

    def __call__(self, frame: Frame, tip: np.ndarray, head_z: float) -> np.ndarray | None:
        """The tool ``tip``'s lateral offset (m) from the screw axis seen in ``frame`` (the head's
        top at ``head_z``), or None when no head is found."""
        ...


Task = Generator[None, None, "Failure | None"]
UNREACHABLE = REACHED  # m of IK miss beyond which a target counts as out of reach (as egrap validate counts it)
HOME_TEMPLATE = "home"  # the world's own action that clears an arm out of the way


class SimError(EgrapError):
    """The world was asked for something it cannot do (not set up, busy arm, unreachable pose...)."""


class Unreachable(SimError):
    """An arm's joints cannot give a pose a move asks for; a running action ends ``unreachable``."""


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
class Attachment:
    parent: int
    kind: str      # "seat" (rests on), "thread" (screw still in), "grip" (vacuum), "bit" (on the driver bit)
    relative: Pose
    constraint: int


@dataclass
class Running:
    action: Action
    started: float
    cursor: float                     # sim time the work so far has taken the arm up to
    task: Task = field(init=False)    # set once the run exists: the task works on the run (sim.testbed)
    offset: np.ndarray = field(default_factory=lambda: np.zeros(3))
    orientation: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)
    primitive: str | None = None
    engaged: str | None = None        # screw the bit sits in
    grasp: int | None = None          # body under a sealed cup (before the lift takes it)
    leaking: bool = False
    seated: bool = False              # the held drive was set back into the holder
    at_work: bool = False             # tool in intended contact with the device
    step_starts: list[tuple[str, float]] = field(default_factory=list)  # (primitive, cursor) as each step began
    frames: int = 0                   # micro-camera frames its fine alignment took


class World:
    """The testbed's bodies, state and clock in pybullet; see the module docstring for the protocol."""

    def __init__(self, cell: Cell, model: DeviceModel, *, seed: int = 0, faults: SimFaults | None = None,
                 gui: bool = False, settings: SimSettings | None = None, recess_locator: RecessLocator | None = None):
        """The ``cell`` with the device of ``model`` in its holder; ``seed`` seeds every draw (faults,
        pose errors, noise), ``faults`` their rates (None: none), ``gui``: a window instead of headless,
        ``settings`` the physical and timing constants (None: the nominal ones). ``recess_locator``
        measures fine alignment from the micro-camera frame (perception's, built outside ``sim``);
        without one the world measures it from its own truth plus noise."""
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
        self.attachments: dict[int, Attachment] = {}
        self.children: dict[int, set[int]] = {}
        self.running: dict[str, Running] = {}
        self.collisions: list[Contact] = []
        self.bin_of: dict[str, str] = {}
        self.stack: dict[str, float] = {}
        self.moved = True  # something moved since the last contact check: the next step() checks
        self._boxes: dict[int, Box] | None = None
        self.resting: set[str] = set()  # arms whose tool rests on the device between actions (a hold)
        self.glue = {part: GlueJoint(adhesive) for part, adhesive in self.model.glued().items()}  # glued parts
        self.lifted_from: dict[int, Attachment] = {}  # the seat each part a lift or pull took off had
        self.hold_lifted: set[int] = set()  # parts an active hold has lifted by their edge, until its let-go
        self._build()

    def shutdown(self) -> None:
        """Stop every arm and disconnect; safe to call twice."""
        if self.client is None:
            return
        self.running = {}
        pb.disconnect(physicsClientId=self.client)
        self.client = None

    def __enter__(self) -> Self:
        self.setup()
        return self

    def __exit__(self, *exc: object) -> None:
        self.shutdown()

    def _build(self) -> None:
        c = self.require_setup()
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
            self.attach(self.body_of[part.id], parent, "thread" if part.is_screw else "seat")
        self.rigs: dict[str, ArmRig] = {}
        for name, arm in self.cell.arms.items():
            rig = ArmRig(c, arm, holder, self.timers)
            self.names[rig.tool] = f"{name} tool"
            self.rigs[name] = rig
            q, error = rig.solve(np.asarray(arm.home), down_orientation())
            if error > UNREACHABLE:
                raise SimError(f"arm '{name}' ({rig.model.name}) cannot reach its home {arm.home} with the tool "
                               f"straight down ({error * 1000:.1f} mm off)")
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
    def body_pose(self, body: int) -> Pose:
        """Where ``body`` is now, in the world frame."""
        p, q = pb.getBasePositionAndOrientation(body, physicsClientId=self.client)
        return (tuple(p), tuple(q))

    def set_body_pose(self, body: int, pose: Pose) -> None:
        """Put ``body`` at ``pose`` at once; what is attached under it follows at ``carry``."""
        pb.resetBasePositionAndOrientation(body, pose[0], pose[1], physicsClientId=self.client)

    def attach(self, child: int, parent: int, kind: str) -> None:
        """Fix ``child`` to ``parent`` where it is now, as ``kind`` (see ``Attachment``)."""
        relative = compose(invert(self.body_pose(parent)), self.body_pose(child))
        constraint = pb.createConstraint(parent, -1, child, -1, pb.JOINT_FIXED, (0, 0, 0), relative[0], (0, 0, 0),
                                         relative[1], physicsClientId=self.client)
        self.attachments[child] = Attachment(parent, kind, relative, constraint)
        self.children.setdefault(parent, set()).add(child)
        self._boxes = None

    def detach(self, child: int) -> Attachment:
        """Free ``child`` from its parent; the attachment it had."""
        record = self.attachments.pop(child)
        pb.removeConstraint(record.constraint, physicsClientId=self.client)
        self.children[record.parent].discard(child)
        self._boxes = None
        return record

    def set_back(self, body: int) -> None:
        """Put ``body`` back on the seat a lift took it off, where it sat (an active hold's let-go)."""
        seat = self.lifted_from.pop(body)
        self.hold_lifted.discard(body)
        self.set_body_pose(body, compose(self.body_pose(seat.parent), seat.relative))
        self.attach(body, seat.parent, seat.kind)
        self.carry(body)
        self.moved = True

    def carry(self, parent: int) -> None:
        """Put everything attached under ``parent`` where its attachment says."""
        pending = [parent]
        while pending:
            here = pending.pop()
            pose = self.body_pose(here)
            for child in self.children.get(here, ()):
                self.set_body_pose(child, compose(pose, self.attachments[child].relative))
                pending.append(child)

    def subtree(self, body: int) -> set[int]:
        """``body`` and everything attached under it."""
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

    def drop(self, body: int, into: BinBody | None) -> None:
        """Let a body fall: into a bin it rests on the bin floor (or the pile there), else where it lands."""
        self.lifted_from.pop(body, None)
        self.hold_lifted.discard(body)
        pose = self.body_pose(body)
        lo, hi = aabb(self.require_setup(), body)
        below = pose[0][2] - lo[2]
        part = self.part_of.get(body)
        if into is not None:
            jitter = self.rng.uniform(-0.5, 0.5, 2) * np.asarray(into.half)
            small = max(hi[0] - lo[0], hi[1] - lo[1]) < 0.012
            base = into.floor_z + (0.0 if small else self.stack.get(into.name, 0.0))
            if not small:
                self.stack[into.name] = self.stack.get(into.name, 0.0) + float(hi[2] - lo[2])
                jitter = jitter * 0.1
            self.set_body_pose(body, ((into.center[0] + jitter[0], into.center[1] + jitter[1], base + below), pose[1]))
            if part is not None:
                self.bin_of[part] = into.name
        else:
            start = (pose[0][0], pose[0][1], lo[2] - 1e-4)
            hit = pb.rayTest(start, (start[0], start[1], start[2] - 1.0), physicsClientId=self.client)[0]
            floor = hit[3][2] if hit[0] >= 0 else self.cell.holder[2] - 0.02
            self.set_body_pose(body, ((pose[0][0], pose[0][1], floor + below), pose[1]))
        self.carry(body)
        self.moved = True

    # --- queries ----------------------------------------------------------------------------------
    def held(self, arm: str) -> list[int]:
        """The bodies on ``arm``'s tool: what its bit or cup holds."""
        return sorted(self.children.get(self.rigs[arm].tool, ()))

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
        return None if body is None else self.body_pose(body)[0]

    def pose_of(self, part_id: str) -> Pose:
        """The part's body pose now (world frame); SimError for a part this device lacks."""
        body = self.body_of.get(part_id)
        if body is None:
            raise SimError(f"part '{part_id}' is not in this device ({self.location(part_id)})")
        return self.body_pose(body)

    # --- rebuilding a run's state (a resumed run) ----------------------------------------------
    def put_in_bin(self, part_id: str, bin_name: str | None) -> None:
        """The part leaves the device at once into ``bin_name`` (or falls beside it): a completed
        removal of an earlier run replayed into a fresh world. Only a part in the device moves."""
        self.require_setup()
        where = self.location(part_id)
        if where != "device":
            raise SimError(f"cannot replay the removal of '{part_id}': it is {where}, not in the device")
        if bin_name is not None and bin_name not in self.bins:
            raise SimError(f"cannot replay the removal of '{part_id}': no bin '{bin_name}' in the cell")
        body = self.body_of[part_id]
        self.detach(body)
        self.drop(body, self.bins[bin_name] if bin_name else None)

    def put_on_tool(self, part_id: str, arm: str) -> None:
        """The part rides ``arm``'s tool at once, under its tip: an earlier run's unscrew (or lift)
        that completed before the part was dropped, replayed into a fresh world."""
        self.require_setup()
        where = self.location(part_id)
        if where != "device":
            raise SimError(f"cannot put '{part_id}' on the {arm} tool: it is {where}, not in the device")
        body = self.body_of[part_id]
        self.detach(body)
        tip, _ = self.rigs[arm].tip()
        half = self.model.parts[part_id].size[2] / 2
        self.set_body_pose(body, ((float(tip[0]), float(tip[1]), float(tip[2]) - half), self.body_pose(body)[1]))
        self.attach(body, self.rigs[arm].tool, "bit" if self.model.parts[part_id].is_screw else "grip")
        self.moved = True

    def turn_over(self) -> None:
        """Seat the device in the holder the other way up at once: a completed flip replayed."""
        self.require_setup()
        root = self.body_of[self.model.root]
        self.detach(root)
        self.first_side_up = not self.first_side_up
        seated = device_pose(self.model, self.cell.holder, self.first_side_up)
        self.set_body_pose(root, part_pose(seated, self.model.parts[self.model.root]))
        self.carry(root)
        self.attach(root, self.holder, "seat")
        self.moved = True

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

    # --- stepping ---------------------------------------------------------------------------------
    def require_setup(self) -> int:
        """The pybullet client of the set-up world; SimError before ``setup()`` or after ``shutdown()``."""
        if self.client is None:
            raise SimError("the world is not set up; call setup() first")
        return self.client

    def step(self) -> list[SimEvent]:
        """Advance the clock one tick and every running action with it; the actions that ended."""
        self.require_setup()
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
        if self.moved:
            self.moved = False
            contact = self.monitor.check(self._arm_bodies(), self._checked_device(), self.time)
            if contact is not None:
                events += self._stop_for(contact)
        spent = wallclock.perf_counter() - started
        self.timers.step += spent - (self.timers.render - render_before) - (self.timers.ik - ik_before)
        return events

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

    def _event(self, arm: str, run: Running, failure: Failure | None, cursor: float | None = None) -> SimEvent:
        end = self.tool_tip(arm)
        finished = max(cursor if cursor is not None else run.cursor, run.started)
        steps = _step_times(run.step_starts, finished)
        if failure is None:
            return SimEvent(run.action.id, arm, True, run.started, finished, end, steps=steps, frames=run.frames)
        return SimEvent(run.action.id, arm, False, run.started, finished, end, failure[0], failure[1], run.primitive,
                        steps, run.frames)

    def _arm_bodies(self) -> list[ArmBodies]:
        out = []
        for name, rig in self.rigs.items():
            run = self.running.get(name)
            carried = tuple(sorted(self.subtree(rig.tool) - {rig.tool} - self.hold_lifted))
            at_work = bool(run and run.at_work) or name in self.resting
            out.append(ArmBodies(name, rig.body, (-1, *rig.joint_ids), rig.tool, carried, at_work,
                                 rig.joints.tobytes()))
        return out

    def _checked_device(self) -> dict[int, Box]:
        """What the contact checks take for the device: the holder and what is seated in it, and a
        part an active hold has lifted (still the device's to the other arm: a tool at work on it
        may touch it, the holding arm carries it off nowhere)."""
        boxes = self.device_boxes()
        if not self.hold_lifted:
            return boxes
        return {**boxes, **{b: self.monitor.box(b) for b in sorted(self.hold_lifted)}}

    def device_changed(self) -> None:
        """A body of the device moved against the others: its boxes are recomputed at the next check."""
        self._boxes = None

    def device_boxes(self) -> dict[int, Box]:
        """Boxes of the holder and everything seated in it, recomputed only after the device changed."""
        if self._boxes is None:
            self._boxes = {b: self.monitor.box(b) for b in sorted(self.subtree(self.holder))}
        return self._boxes

    # --- cameras ----------------------------------------------------------------------------------
    def take(self, camera: str, light: float = 1.0, window: Window | None = None) -> Frame | None:
        """A frame the run itself takes (fine alignment, scans); rendered unless the settings say not."""
        if not self.settings.render_frames:
            return None
        return self.render(camera, light=light, window=window)

    def render(self, camera: str, *, light: float = 1.0, window: Window | None = None) -> Frame:
        """The camera's frame now: RGB (and depth for an RGB-D camera), K and camera-to-world; only
        ``window``'s part of it when given."""
        client = self.require_setup()
        if camera not in self.cameras:
            raise UsageError(f"no camera '{camera}' on an arm of cell '{self.cell.name}' "
                             f"(cameras: {', '.join(self.cameras) or 'none'})")
        spec = self.cameras[camera]
        rig = self.rigs[spec.arm]
        position, orientation = self.body_pose(rig.tool)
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
        self.require_setup()
        if arm in self.running:
            raise SimError(f"arm '{arm}' is busy")
        _, error = self.rigs[arm].solve(np.asarray(list(tip), dtype=float), orientation or down_orientation())
        if error > UNREACHABLE:
            raise SimError(f"arm '{arm}' cannot reach {list(tip)}")
        self.carry(self.rigs[arm].tool)
        self.moved = True


def _step_times(starts: list[tuple[str, float]], finished: float) -> tuple[tuple[str, float], ...]:
    """(primitive, seconds) of each step begun, from when it began to when the next did (the last
    to ``finished``: a failed step's lift-off is its own time)."""
    ends = [at for _, at in starts[1:]] + [finished]
    return tuple((primitive, max(0.0, end - at)) for (primitive, at), end in zip(starts, ends, strict=True))
