"""Actions: templates resolved against a part's pose, a bin's pose and a retry attempt."""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

from engine.actions.roles import HOLD_CLEARANCE, HOLD_VACUUM, Role, piece_name
from engine.cell.model import Arm
from engine.errors import PreconditionError
from engine.geometry import (
    IDENTITY,
    TOOL_AXIS,
    Quat,
    Vec3,
    add,
    quat_between,
    quat_from_rpy,
    quat_mul,
    rotate,
    scale,
    unit,
)
from engine.pack.model import HoldMotion, Pack, RetryPolicy, Step, Template
from engine.scene.model import PartInstance

if TYPE_CHECKING:
    from engine.graph.part_graph import PartGraph

_PART_RELATIVE = {"approach", "retract", "pick", "grasp", "heat"}
_AT_PART = {"align", "seat", "rotate"}
_AXES: dict[str, Vec3] = {"x": (1.0, 0.0, 0.0), "-x": (-1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0),
                          "-y": (0.0, -1.0, 0.0), "z": (0.0, 0.0, 1.0), "-z": (0.0, 0.0, -1.0)}
TOOL_CHANGE = "tool_change"  # the template name of a tool change the scheduler inserts
RETREAT = "retreat"  # the template name of an idle arm's move home the scheduler inserts
TRANSIT = "transit"  # the template name of a move onto an action's first pose the scheduler makes alone


def step_rotation(orientation: Mapping[str, Any]) -> Quat:
    """A step's ``orientation`` (part frame) as a rotation from the default tool-down pose:
    roll/pitch/yaw, or the rotation that points the tool along its approach axis."""
    if "approach" in orientation:
        approach = orientation["approach"]
        axis = _AXES[approach] if isinstance(approach, str) else tuple(float(v) for v in approach)
        return quat_between(TOOL_AXIS, axis)  # type: ignore[arg-type]
    return quat_from_rpy(float(orientation.get("roll", 0.0)), float(orientation.get("pitch", 0.0)),
                         float(orientation.get("yaw", 0.0)))


@dataclass(frozen=True, slots=True)
class Turn:
    """A reorientation of the device from one side to another."""

    from_side: str
    to_side: str

    @property
    def name(self) -> str:
        """How people read it, in reports and among the blocked: ``device:<from>-><to>``."""
        return f"device:{self.from_side}->{self.to_side}"


@dataclass(frozen=True, slots=True)
class ResolvedStep:
    """A primitive with its world-frame target (None: stay where the previous step ended)."""

    primitive: str
    pose: Vec3 | None
    params: Mapping[str, Any]
    orientation: Quat | None = None  # world-frame tool rotation from tool-down (None: the tool's default)

    @property
    def bin(self) -> str | None:
        return self.params.get("bin")

    @property
    def tool(self) -> str | None:
        """The tool a ``tool_change`` step mounts."""
        return self.params.get("tool") if self.primitive == "tool_change" else None


@dataclass(frozen=True, slots=True)
class ResolvedHold:
    """A template's hold at a part: the holding arm's capability, its world-frame hold point, the
    rack tool it must carry and its motion (format 3; None: a still hold with any tool)."""

    capability: str
    pose: Vec3
    tool: str | None = None
    motion: HoldMotion | None = None


@dataclass(frozen=True, slots=True)
class Action:
    """One template applied to one part (or to the whole device, for a reorientation)."""

    id: str
    template: str
    capability: str
    steps: tuple[ResolvedStep, ...]
    retry: RetryPolicy
    hold: ResolvedHold | None
    part: str | None
    label: str | None
    target: Vec3
    attempt: int = 0
    role: Role = Role.OPERATE
    turn: Turn | None = None   # set for a reorientation
    held: str | None = None    # for a hold piece: the id of the operation it holds (a transit: it moves onto)
    held_template: str | None = None  # and that operation's template
    base_id: str = ""          # the id without the try suffix: one for every try of an action
    tool: str | None = None    # the rack tool the arm must carry (for a tool change: the one it mounts)

    def __post_init__(self) -> None:
        if not self.base_id:
            object.__setattr__(self, "base_id", self.id)

    def as_dict(self) -> dict[str, Any]:
        return {
            "id": self.id, "template": self.template, "capability": self.capability,
            "part": self.part, "label": self.label, "attempt": self.attempt, "role": self.role.value,
            **({"from_side": self.turn.from_side, "to_side": self.turn.to_side} if self.turn else {}),
            **({"held": self.held, "held_template": self.held_template} if self.held else {}),
            **({"tool": self.tool} if self.tool else {}),
            "target": list(self.target),
            "hold": None if self.hold is None else _hold_dict(self.hold),
            "retry": {"tries": self.retry.tries, "on": sorted(self.retry.on)},
            "steps": [{"primitive": s.primitive, "pose": None if s.pose is None else list(s.pose),
                       **({"tool_orientation": list(s.orientation)} if s.orientation else {}),
                       **{k: _plain(v) for k, v in s.params.items()}} for s in self.steps],
        }


def _hold_dict(hold: ResolvedHold) -> dict[str, Any]:
    """A hold as an action's dict shows it (its tool and motion where the pack gives them)."""
    motion = hold.motion
    return {"capability": hold.capability, "pose": list(hold.pose), **({"tool": hold.tool} if hold.tool else {}),
            **({} if motion is None else {"motion": {"lift_edge_mm": motion.lift_edge_mm,
                                                     **({"force_n": motion.force_n} if motion.force_n else {})}})}


def _plain(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, tuple):
        return [_plain(v) for v in value]
    return value


class ActionFactory:
    """Makes the actions a part's label asks for, with every parameter resolved."""

    def __init__(self, pack: Pack, bin_poses: Mapping[str, Vec3] | None = None,
                 tool_poses: Mapping[str, Vec3] | None = None):
        self.pack = pack
        self.bin_poses = dict(bin_poses or {})
        self.tool_poses = dict(tool_poses or {})  # the rack slot of each tool

    def for_part(self, graph: PartGraph, part_id: str, attempt: int = 0, first: int = 0,
                 fallback: str | None = None) -> tuple[Action, ...]:
        """The part's actions from its ``first``-th on (that one at ``attempt``); refuses while
        anything the rules put before the part is still present.

        ``graph``: the part graph, which knows what is still before the part; ``part_id``: the part;
        ``attempt``: the retry attempt of the first action returned (the later ones are first tries);
        ``first``: how many of the label's actions are done already; ``fallback``: the template tried
        in the place of the ``first``-th (a fallback that took over after it failed; None: its own)."""
        blockers = graph.predecessors(part_id)
        if blockers:
            shown = ", ".join(f"{e.source} ({'/'.join(e.rules)})" for e in blockers[:5])
            more = f" and {len(blockers) - 5} more" if len(blockers) > 5 else ""
            raise PreconditionError(f"cannot act on '{part_id}': {len(blockers)} part"
                                    f"{'s' * (len(blockers) != 1)} must go first: {shown}{more}")
        part = graph.instance(part_id)
        names = self.pack.labels[part.label].actions[first:]
        if fallback is not None:
            names = (fallback, *names[1:])
        return tuple(self.resolve(self.pack.templates[name], part, attempt if i == 0 else 0)
                     for i, name in enumerate(names))

    def for_reorientation(self, from_side: str, to_side: str, device_position: Vec3,
                          attempt: int = 0) -> tuple[Action, ...]:
        """The action that turns the device from ``from_side`` to ``to_side`` (the pack's
        reorientation template, resolved at ``device_position``, the device's place in the cell, and
        shifted for ``attempt``, its retry attempt); refused when the pack declares no such turn."""
        reorientation = self.pack.reorientation(from_side, to_side)
        if reorientation is None:
            raise PreconditionError(f"pack '{self.pack.name}' has no reorientation from '{from_side}' "
                                    f"to '{to_side}'")
        turn = Turn(from_side, to_side)
        return (self.resolve(self.pack.templates[reorientation.template], None, attempt,
                             position=device_position, turn=turn),)

    def tool_change(self, action: Action, tool: str, capability: str | None = None) -> Action:
        """An arm swapping to ``tool`` at the rack before ``action`` (the part's next one); the
        change asks for the action's capability, or ``capability`` (a holding arm's: the hold's)."""
        step = ResolvedStep("tool_change", self.tool_poses.get(tool), MappingProxyType({"tool": tool}))
        base_id = f"{action.part or 'device'}/{TOOL_CHANGE}:{tool}"
        return Action(base_id, TOOL_CHANGE, capability or action.capability, (step,), RetryPolicy(), None,
                      action.part, action.label, step.pose or action.target, 0, Role.TOOL_CHANGE, base_id=base_id,
                      tool=tool)

    def ahead_change(self, arm: str, tool: str, capability: str) -> Action:
        """``arm`` swapping to rack ``tool`` ahead of the work it will need it for, for no part yet
        (``engine.scheduling.ahead``); it asks for ``capability``, one the arm has."""
        step = ResolvedStep("tool_change", self.tool_poses[tool], MappingProxyType({"tool": tool}))
        name = f"{arm}/{TOOL_CHANGE}:{tool}/ahead"
        return Action(name, TOOL_CHANGE, capability, (step,), RetryPolicy(), None, None, None, self.tool_poses[tool],
                      0, Role.TOOL_CHANGE, base_id=name, tool=tool)

    @staticmethod
    def retreat(arm: Arm, count: int, part: str | None = None) -> Action:
        """An idle ``arm``'s move home (its ``count``-th), out of the way of another arm's work; it
        asks for no capability (it carries the arm's first, as every action names one). ``part``:
        the held part it gets clear of, after its action on that part failed."""
        step = ResolvedStep("approach", arm.home, MappingProxyType({}))
        name = f"{arm.name}/{RETREAT}#{count}"
        return Action(name, RETREAT, min(arm.capabilities), (step,), RetryPolicy(), None, part, None, arm.home, 0,
                      Role.RETREAT, base_id=name)

    @staticmethod
    def transit(action: Action, to: Vec3 | None = None) -> Action:
        """The move onto ``action``'s first pose made as an action of its own (at the speed of the
        action's first step), so the space it sweeps is given back once the arm is there; with
        ``to``, only as far as that point on the way (a move clear of a hold, the rest of the way
        made by ``action`` itself)."""
        first = next(s for s in action.steps if s.pose is not None)
        speed = {"speed": first.params["speed"]} if "speed" in first.params else {}
        target: Vec3 = to or first.pose  # type: ignore[assignment]
        step = ResolvedStep("approach", target, MappingProxyType(speed))
        name = f"{action.id}/{TRANSIT}"
        return Action(name, TRANSIT, action.capability, (step,), RetryPolicy(), None, action.part, action.label,
                      target, action.attempt, Role.TRANSIT, held=action.id,
                      held_template=action.template, base_id=f"{action.base_id}/{TRANSIT}", tool=action.tool)

    def hold_pair(self, action: Action) -> tuple[Action, Action]:
        """The other arm's actions around a held operation: take hold, then let go."""
        if action.hold is None:
            raise PreconditionError(f"action {action.id} needs no hold")
        hold = action.hold
        pose, above = hold.pose, add(hold.pose, (0.0, 0.0, HOLD_CLEARANCE))
        no_params: Mapping[str, Any] = MappingProxyType({})
        take: tuple[ResolvedStep, ...] = (ResolvedStep("approach", above, no_params),
                                          ResolvedStep("pick", pose, no_params))
        held_at = pose
        if hold.motion is not None:  # an active hold: seal on the part, lift its edge, keep the pull
            lift = hold.motion.lift_edge_mm / 1000.0
            held_at = add(pose, (0.0, 0.0, lift))
            guard = {} if hold.motion.force_n is None else {"max_resistance": hold.motion.force_n}
            take = (take[0], ResolvedStep("pick", pose, MappingProxyType({"vacuum": HOLD_VACUUM})),
                    ResolvedStep("lift", held_at, MappingProxyType({"height": lift, **guard})))
        let_go = (ResolvedStep("release", held_at, no_params), ResolvedStep("retract", above, no_params))

        def piece(role: Role, steps: tuple[ResolvedStep, ...]) -> Action:
            name = piece_name(role)
            return Action(f"{action.id}/{name}", name, hold.capability, steps, RetryPolicy(), None, action.part,
                          action.label, pose, action.attempt, role, held=action.id, held_template=action.template,
                          base_id=f"{action.base_id}/{name}", tool=hold.tool)
        return piece(Role.TAKE_HOLD, take), piece(Role.LET_GO, let_go)

    def resolve(self, template: Template, part: PartInstance | None, attempt: int = 0, *,
                position: Vec3 | None = None, turn: Turn | None = None) -> Action:
        """``template`` at ``part`` (or at ``position``), shifted by the retry offset of ``attempt``;
        ``turn``: the reorientation the action makes, when it turns the device (it names the action,
        whose role is then a reorientation)."""
        origin: Vec3 = part.position if part is not None else position  # type: ignore[assignment]
        orientation: Quat = part.orientation if part is not None else IDENTITY
        shift = rotate(orientation, template.retry.offset_for(attempt))
        base = add(origin, shift)
        steps, here, tool_rotation = [], None, None
        for step in template.steps:
            here = self._pose(step, base, orientation, here)
            if "orientation" in step.params:
                tool_rotation = quat_mul(orientation, step_rotation(step.params["orientation"]))
            steps.append(ResolvedStep(step.primitive, here, step.params, tool_rotation))
        hold = None
        if template.hold is not None:
            hold = ResolvedHold(template.hold.capability, add(origin, rotate(orientation, template.hold.offset)),
                                template.hold.tool, template.hold.motion)
        ident = part.id if part is not None else turn.name if turn is not None else "device"
        base_id = f"{ident}/{template.name}"
        suffix = f"#{attempt + 1}" if attempt else ""
        return Action(f"{base_id}{suffix}", template.name, template.capability, tuple(steps),
                      template.retry, hold, part.id if part else None, part.label if part else None,
                      base, attempt, Role.REORIENT if turn is not None else Role.OPERATE, turn,
                      base_id=base_id, tool=template.tool)

    def _pose(self, step: Step, base: Vec3, orientation: Quat, here: Vec3 | None) -> Vec3 | None:
        params = step.params
        if step.primitive in _PART_RELATIVE or (step.primitive == "place" and "offset" in params):
            return add(base, rotate(orientation, step.offset or (0.0, 0.0, 0.0)))
        if step.primitive == "seat":
            return add(base, rotate(orientation, (0.0, 0.0, -float(params["depth"]))))
        if step.primitive == "pry":
            return add(base, rotate(orientation, tuple(params["point"])))
        if step.primitive in ("pull", "cut"):
            axis = unit(tuple(float(v) for v in params["axis"]))  # type: ignore[arg-type]
            travel = params["travel" if step.primitive == "pull" else "length"]
            return add(here or base, rotate(orientation, scale(axis, float(travel))))
        if step.primitive == "tool_change":
            return self.tool_poses.get(params["tool"])
        if step.primitive in _AT_PART:
            return base
        if step.primitive == "lift":
            start = here or base
            return (start[0], start[1], start[2] + float(params["height"]))
        if step.primitive == "place":
            return self.bin_poses.get(params["bin"])
        return here
