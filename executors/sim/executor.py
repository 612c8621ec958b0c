"""The pybullet executor: the concurrent Executor protocol on ``sim.testbed.SimWorld``.

Both arms advance together on the world's one clock: ``start`` begins an action in the
world and ``wait_next`` steps the world tick by tick until an action ends. The world is
built from a device model of the pack (``--device seagate``) when the device is loaded,
and the parts the scheduler was given are checked against it: a part the model does not
have is an error, never a silent no-op.

An arm stays where its action leaves it: the scheduler reserves where an idle arm stands and
sends it home (a ``retreat`` action, run like any other) when it is in the other arm's way, so
the timeline shows every move and the audit checks it. A collision stops both arms (the world
ends every running action with it) and nothing starts after it.
Every time this executor reports is simulated.
"""
from __future__ import annotations

import math
from collections import deque
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

from engine.actions.factory import Action
from engine.cell.model import Arm, Cell
from engine.errors import EgrapError
from engine.geometry import Vec3
from engine.loop.verdict import DeviceTruth, PartLeft
from engine.pack.model import Pack
from engine.protocols.executor import Executor
from engine.protocols.plugins import check_options
from engine.records import FailureReason, Outcome
from engine.scene.model import PartInstance
from sim.defaults import ACTED_OUT, DEFAULT_DEVICE

if TYPE_CHECKING:  # the sim's modules (numpy, pybullet on first use) load when the executor is built
    from engine.loop.journal import JournalState
    from sim.events import SimEvent
    from sim.faults import SimFaults
    from sim.model import DeviceModel
    from sim.testbed import SimWorld
    from sim.world import RecessLocator, SimSettings

HOME_LIMIT_S = 60.0  # simulated s the arms get to reach home after a stop
TRUTH = "the simulator's ground truth: the sim world's bodies (simulated, not perception)"
_WHERE = {"device": "in the device", "loose": "out of the device but in no bin"}
REPLAY_MATCH = 0.01  # m: a perceived part on record is the model's part of its label this near where it was
# seen (or within 30 % of its smaller size, for a large part)


class SimExecutor(Executor):
    name = "sim"
    primitives = ACTED_OUT  # what SimWorld acts out
    simulated = True
    options = ("seed", "faults", "device", "gui")

    def __init__(self, device: str = DEFAULT_DEVICE, *, seed: int = 0, faults: SimFaults | None = None,
                 gui: bool = False, settings: SimSettings | None = None, recess_locator: RecessLocator | None = None):
        """``device``: the pack's device model the world is built from; ``seed``, ``faults``, ``gui``,
        ``settings`` go to the world; ``recess_locator``: fine alignment measured from the
        micro-camera frame (the world's truth plus noise without one); see ``sim.testbed.SimWorld``."""
        from sim.faults import SimFaults

        super().__init__()
        self.recess_locator = recess_locator
        self.device_name, self.seed, self.gui = device, seed, gui
        self.faults = faults or SimFaults()
        self.settings = settings
        self.world: SimWorld | None = None
        self.model: DeviceModel | None = None
        self._actions: dict[str, Action] = {}     # arm -> the action the scheduler started on it
        self._ready: deque[Outcome] = deque()
        self._stop_reason = ""
        self.succeeded: list[Action] = []  # the scheduler's actions that ended well, in order

    @classmethod
    def from_options(cls, options: Mapping[str, Any]) -> SimExecutor:
        """Options ``device`` (a model of the pack), ``seed``, ``faults`` (``name=rate``), ``gui``."""
        from sim.faults import SimFaults

        check_options("executor", cls.name, cls.options, options)
        return cls(options.get("device") or DEFAULT_DEVICE, seed=int(options.get("seed") or 0),
                   faults=SimFaults.parse(options.get("faults") or ()), gui=bool(options.get("gui")))

    # -- life cycle ------------------------------------------------------------------------------
    def load_device(self, pack: Pack, parts: Sequence[PartInstance]) -> None:
        """Build the world with a whole device of ``pack``'s model ``device``; every given part
        must be a part of that model, with the same label."""
        if self.cell is None:
            raise EgrapError("executor 'sim' was not set up; call setup(cell) first")
        from sim.model import load_device_model
        from sim.testbed import SimWorld

        model = load_device_model(self.device_name, pack)
        labels = {p.id: p.label for p in model.parts.values()}
        strangers = [f"{p.id} ({p.label})" for p in parts if labels.get(p.id) != p.label]
        if strangers:
            raise EgrapError(f"executor 'sim': device model '{model.name}' has no part "
                             f"{', '.join(strangers[:5])}{' ...' if len(strangers) > 5 else ''}; "
                             f"plan on the model's own scene (leave out --scene) or pick its model with --device")
        super().load_device(pack, parts)
        self._close_world()
        self.model, self.world = model, SimWorld(self.cell, model, seed=self.seed, faults=self.faults,
                                                 gui=self.gui, settings=self.settings,
                                                 recess_locator=self.recess_locator)
        self._actions, self._ready, self._stop_reason = {}, deque(), ""
        self.succeeded = []
        self.world.setup()

    def setup(self, cell: Cell) -> None:
        super().setup(cell)
        self._close_world()

    def shutdown(self) -> None:
        """Stop both arms and tear the world down; safe to call twice."""
        if self.world is not None and self.world.running:
            self.stop_all("shutdown")
        self._close_world()

    def _close_world(self) -> None:
        if self.world is not None:
            self.world.shutdown()
            self.world = None

    def _world(self) -> SimWorld:
        if self.world is None:
            raise EgrapError("executor 'sim' has no world yet; call load_device(pack, parts) first")
        return self.world

    # -- the concurrent protocol -----------------------------------------------------------------
    def clock(self) -> float:
        return self.world.time if self.world is not None else 0.0

    def busy_arms(self) -> frozenset[str]:
        return frozenset(self.world.running) if self.world is not None else frozenset()

    @property
    def stopped(self) -> bool:
        return bool(self._stop_reason)

    @property
    def stop_reason(self) -> str:
        return self._stop_reason

    def _start(self, arm: Arm, action: Action, start_pose: Vec3) -> None:
        self._world().begin(arm.name, action)  # the world knows where the arm is; start_pose is the plan's
        self._actions[arm.name] = action

    def wait_next(self, timeout: float | None = None) -> Outcome | None:
        world = self._world()
        deadline = math.inf if timeout is None else world.time + timeout
        while not self._ready and world.running and world.time < deadline:
            for event in world.step():
                self._arrived(event)
        return self._ready.popleft() if self._ready else None

    def stop_all(self, reason: str) -> None:
        """Both arms stop where they are; what ran ends as stopped."""
        self._stop_reason = self._stop_reason or reason or "stopped"
        world = self._world()
        for event in world.stop_all(f"stopped: {reason}"):
            self._report(event, event.finished, event.end_pose, (FailureReason.STOPPED, f"stopped: {reason}"))

    # -- the executor's own moves (a camera scan) -----------------------------------------------
    def settle(self) -> None:
        """Let every running action run to its end on the world's clock; their outcomes are queued
        for ``wait_next`` as usual."""
        world = self._world()
        while world.running:
            for event in world.step():
                self._arrived(event)

    def run_own(self, arm: str, action: Action) -> SimEvent:
        """Run ``action``, one of the executor's own (not the scheduler's: a camera move, a trip
        home), on the idle ``arm`` to its end on the world's clock, every tick checked for contacts
        like any other; whatever else ends meanwhile is queued for ``wait_next``. A collision stops
        the executor (``stopped``)."""
        world = self._world()
        if self._stop_reason:
            raise EgrapError(f"executor 'sim' is stopped ({self._stop_reason}): it runs nothing more")
        if arm in self._actions or arm in world.running:
            raise EgrapError(f"executor 'sim': arm '{arm}' is busy; settle() first")
        world.begin(arm, action)
        own: SimEvent | None = None
        while own is None:
            for event in world.step():
                if event.action == action.id and event.arm == arm:
                    own = event
                else:
                    self._arrived(event)
        if own.reason is FailureReason.COLLISION and not self._stop_reason:
            self._stop_reason = f"collision: {own.detail}"
        return own

    # -- the world's truth -------------------------------------------------------------------------
    def device_truth(self) -> DeviceTruth:
        """The model's parts as the world's bodies have them now: every one that is not in a bin
        is left (in the device, on a tool, or out of the device in no bin: carried off on or inside
        another part, or dropped); a screw the model lacks (``missing_screw``) never was there. Its
        instances are the model's ground truth as loaded (``sim.ground_truth``), those there."""
        from sim.ground_truth import ground_truth_scene

        world = self._world()
        where = {p: w for p, w in world.locations().items() if w != "missing"}
        left = tuple(PartLeft(p, world.model.parts[p].label, _WHERE.get(w) or _on_tool(w))
                     for p, w in where.items() if not w.startswith("bin:"))
        device = self.device
        loaded = ground_truth_scene(world.model, device.pack, world.cell).instances if device is not None else ()
        return DeviceTruth(TRUTH, len(where), left, tuple(p for p in loaded if p.id in where))

    # -- after a stop, and a resumed run -------------------------------------------------------
    def home_all(self) -> list[str]:
        """Take every idle arm that is not home back home (after ``stop_all``); the arms moved.
        A contact on the way stops that move where it is."""
        world = self._world()
        moved = [arm for arm in world.rigs if arm not in world.running and not world.at_home(arm)]
        for arm in moved:
            world.begin(arm, world.home_action(arm))
        limit = world.time + HOME_LIMIT_S
        while world.running and world.time < limit:
            world.step()
        return moved

    def replay(self, state: JournalState) -> None:
        """Rebuild the world to a journal: the removals it completed on the first side, the flip if
        it was turned, then the rest, each part straight into the bin its removal ended in (a part
        before the part it lies on, whatever order the run took them off in); a part
        part-way through its chain (unscrewed, not yet dropped) onto the tool of the arm that did it."""
        world = self._world()
        first = world.model.sides[0]
        model_id = self._model_ids(state)
        removed = sorted(state.removed, key=lambda p: -self._depth(model_id[p]))  # what lies on a part first
        for part_id in removed:
            if world.model.parts[model_id[part_id]].side == first:
                world.put_in_bin(model_id[part_id], state.bins.get(part_id))
        if state.side is not None and state.side != first:
            world.turn_over()
        for part_id in removed:
            if world.model.parts[model_id[part_id]].side != first:
                world.put_in_bin(model_id[part_id], state.bins.get(part_id))
        for part_id, arm in state.underway_on().items():  # e.g. a screw out, not yet dropped
            if part_id in state.bins:  # its drop was on record, its removal not yet
                world.put_in_bin(model_id[part_id], state.bins[part_id])
            else:
                world.put_on_tool(model_id[part_id], arm)

    def _depth(self, part_id: str) -> int:
        """How many hosts down the part sits from the device's root."""
        parts, depth = self._world().model.parts, 0
        while parts[part_id].host is not None:
            part_id, depth = parts[part_id].host, depth + 1  # type: ignore[assignment]
        return depth

    def _model_ids(self, state: JournalState) -> dict[str, str]:
        """The model's part for each part the journal worked on: its own id, or for a perceived id
        (``screw#3``) the model part of that label nearest where the journal saw it, as the device
        was then (the side it was seen on up), each model part taken once."""
        world = self._world()
        model = world.model
        wanted = [*state.removed, *state.underway_on()]
        out = {p: p for p in wanted if p in model.parts}
        rest = [p for p in wanted if p not in out and p in state.seen]
        lost = sorted(set(wanted) - set(out) - set(rest))
        if lost:
            raise EgrapError(f"executor 'sim': the journal worked on {', '.join(lost)}, which it never saw")
        from sim.ground_truth import ground_truth_scene

        assert self.device is not None and self.cell is not None  # a world exists only once both are
        truth = {p.id: p for p in ground_truth_scene(model, self.device.pack, self.cell).instances} if rest else {}
        pairs = sorted((math.dist(state.seen[p].position, truth[q].position), p, q) for p in rest for q in truth
                       if truth[q].label == state.seen[p].label and q not in world.missing)
        for distance, p, q in pairs:
            box = state.seen[p].footprint.bbox
            if p not in out and q not in out.values() and distance <= max(REPLAY_MATCH, 0.3 * min(
                    box[2] - box[0], box[3] - box[1])):
                out[p] = q
        unmatched = [p for p in rest if p not in out]
        if unmatched:
            raise EgrapError(f"executor 'sim': no part of the model '{model.name}' lies where the journal saw "
                             f"{', '.join(unmatched)}: the journal is not of this device")
        return out

    # -- outcomes --------------------------------------------------------------------------------
    def _arrived(self, event: SimEvent) -> None:
        if event.reason is FailureReason.COLLISION and not self._stop_reason:
            self._stop_reason = f"collision: {event.detail}"
        failure = None if event.success else (event.reason, event.detail)
        self._report(event, event.finished, event.end_pose, failure)  # type: ignore[arg-type]

    def _report(self, began: SimEvent, finished: float, end_pose: Vec3,
                failure: tuple[FailureReason, str] | None) -> None:
        action = self._actions.pop(began.arm)
        if failure is None:
            self.succeeded.append(action)
        self._ready.append(Outcome(action.id, began.arm, failure is None, finished - began.started, end_pose,
                                   None if failure is None else failure[0], "" if failure is None else failure[1],
                                   started_at=began.started, steps=began.steps, frames=began.frames))


def _on_tool(location: str) -> str:
    """``tool:left`` as a phrase."""
    return f"on the tool of arm '{location.removeprefix('tool:')}'"
