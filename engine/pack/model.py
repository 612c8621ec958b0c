"""A device pack as frozen, typed objects: what the engine consumes past the loader."""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from types import MappingProxyType
from typing import Any, Literal

Vec3 = tuple[float, float, float]
RuleKind = Literal["precedence", "access", "safety"]
RelationType = Literal["all", "within_footprint", "nearest", "covers", "sequence"]
SequenceKey = Literal["", "id", "sequence", "star", "angle", "x", "y"]

def frozen_map(items: Mapping[str, Any]) -> Mapping[str, Any]:
    """A read-only view of a fresh copy of ``items``."""
    return MappingProxyType(dict(items))


def deep_freeze(value: Any) -> Any:
    """Plain data with lists turned into tuples and mappings into read-only views."""
    if isinstance(value, Mapping):
        return MappingProxyType({k: deep_freeze(v) for k, v in value.items()})
    if isinstance(value, (list, tuple)):
        return tuple(deep_freeze(v) for v in value)
    return value


@dataclass(frozen=True, slots=True)
class Layer:
    name: str
    side: str
    title: str = ""


@dataclass(frozen=True, slots=True)
class Reorientation:
    from_side: str
    to_side: str
    template: str


@dataclass(frozen=True, slots=True)
class Count:
    """How many parts of a label a device has: at least ``low`` (0: the part may be absent), at most ``high``."""

    low: int
    high: int

    def format(self) -> str:
        """``7``, or ``5 to 8`` for a range."""
        return str(self.low) if self.low == self.high else f"{self.low} to {self.high}"


@dataclass(frozen=True, slots=True)
class ExpectedCount:
    """A label's ``expected_count``: one count for every device (``default``), and counts per device
    family (a device model's name) that take its place."""

    default: Count | None
    by_device: Mapping[str, Count] = field(default_factory=lambda: MappingProxyType({}))

    def of(self, device: str | None) -> Count | None:
        """The count for ``device`` (None: not known), its own where the pack gives one, else the default."""
        return self.by_device.get(device, self.default) if device is not None else self.default


@dataclass(frozen=True, slots=True)
class Fallback:
    """An alternative (pack format 3): when an action of the template that lists it fails for a
    reason in ``on`` (its retries spent), its part is tried with template ``use`` instead."""

    on: frozenset[str]
    use: str


@dataclass(frozen=True, slots=True)
class Label:
    name: str
    category: str
    priority: int
    layer: str
    actions: tuple[str, ...]
    description: str = ""
    default_extent: tuple[float, float] | None = None  # box (m) for a part reported without a footprint
    expected_count: ExpectedCount | None = None  # how many a full device has: gates what they hold
    # format 3: the fallbacks of its parts' tries of a template, in place of the template's own
    fallbacks: Mapping[str, tuple[Fallback, ...]] = field(default_factory=lambda: MappingProxyType({}))

    def expects(self, device: str | None = None) -> Count | None:
        """How many parts of this label ``device`` (a device family; None: any) has, if the pack says."""
        return None if self.expected_count is None else self.expected_count.of(device)


@dataclass(frozen=True, slots=True)
class Selector:
    """Matches a part when every given field matches (an empty field matches all) and the
    ``excluded`` selector, if any, does not."""

    labels: frozenset[str] = frozenset()
    categories: frozenset[str] = frozenset()
    layers: frozenset[str] = frozenset()
    excluded: Selector | None = None

    def matches(self, label: Label) -> bool:
        return ((not self.labels or label.name in self.labels)
                and (not self.categories or label.category in self.categories)
                and (not self.layers or label.layer in self.layers)
                and (self.excluded is None or not self.excluded.matches(label)))


@dataclass(frozen=True, slots=True)
class Relation:
    type: RelationType
    margin: float = 0.0
    max_distance: float = 0.0
    min_overlap: float = 0.0
    min_height: float = 0.0
    by: SequenceKey = ""  # sequence: what orders the parts

    @property
    def shaped_end(self) -> Literal["before", "after"] | None:
        """The rule end whose parts' footprints this relation tests, so they must have an area:
        ``within_footprint`` looks inside the 'after' part's outline, ``covers`` lays the 'before'
        part's outline over the other part."""
        return _SHAPED_END[self.type]


_SHAPED_END: dict[str, Literal["before", "after"] | None] = {
    "all": None, "nearest": None, "within_footprint": "after", "covers": "before", "sequence": None}


@dataclass(frozen=True, slots=True)
class Rule:
    name: str
    kind: RuleKind
    before: Selector
    after: Selector
    relation: Relation
    description: str = ""

    @property
    def orders(self) -> bool:
        """Whether the rule makes edges (precedence, access); a safety rule only guards starts."""
        return self.kind != "safety"


@dataclass(frozen=True, slots=True)
class Step:
    """One primitive step; ``params`` holds the primitive-specific parameters."""

    primitive: str
    params: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))

    @property
    def offset(self) -> Vec3 | None:
        value = self.params.get("offset")
        return None if value is None else tuple(value)


@dataclass(frozen=True, slots=True)
class RetryPolicy:
    tries: int = 1
    on: frozenset[str] = frozenset()
    offsets: tuple[Vec3, ...] = ()

    def may_retry(self, reason: str, attempt: int) -> bool:
        """Whether a failure for ``reason`` on try ``attempt`` (0 is the first) may be tried again:
        the reason is one the policy retries (an empty ``on`` retries any) and a try is left."""
        return (not self.on or reason in self.on) and self.has_try_after(attempt)

    def has_try_after(self, attempt: int) -> bool:
        """Whether the policy allows another try after try ``attempt`` (0 is the first)."""
        return attempt + 1 < self.tries

    def gave_up(self, what: str, reason: str, attempt: int) -> str:
        """The sentence for a failure that is not retried."""
        return f"{what} failed: {reason} on try {attempt + 1} of {self.tries}"

    def offset_for(self, attempt: int) -> Vec3:
        """Pose offset for ``attempt`` (0 is the first try, which has none)."""
        if attempt == 0 or not self.offsets:
            return (0.0, 0.0, 0.0)
        return self.offsets[(attempt - 1) % len(self.offsets)]


MOTION_CAPABILITIES = frozenset({"vacuum"})  # a hold's motion seals a cup on the part (a pick), then lifts it


@dataclass(frozen=True, slots=True)
class HoldMotion:
    """An active hold's motion (pack format 3): once it has the part, the holding arm lifts its edge
    by ``lift_edge_mm`` and pulls with at most ``force_n`` newtons (None: unguarded) while it holds;
    a part that resists more stops the hold."""

    lift_edge_mm: float
    force_n: float | None = None


@dataclass(frozen=True, slots=True)
class Hold:
    """The second arm's hold around an operation: with ``capability``, at ``offset`` from the part;
    in format 3 with the rack ``tool`` it must carry and a ``motion`` (an active hold)."""

    capability: str
    offset: Vec3 = (0.0, 0.0, 0.0)
    tool: str | None = None
    motion: HoldMotion | None = None


@dataclass(frozen=True, slots=True)
class Window:
    """A time window (pack format 3): the action starts at most ``seconds`` after the end of the
    last successful ``after`` action before it, on its own part (an earlier action of its chain) or,
    where its chain runs none, on a related part (one the part graph puts before it)."""

    after: str
    seconds: float


@dataclass(frozen=True, slots=True)
class Template:
    name: str
    capability: str
    steps: tuple[Step, ...]
    retry: RetryPolicy = RetryPolicy()
    hold: Hold | None = None
    description: str = ""
    tool: str | None = None  # the rack tool the arm must carry
    within: Window | None = None  # the window it must start in after an earlier action of the part
    fallbacks: tuple[Fallback, ...] = ()  # format 3: the alternatives tried when it fails, in order


FORCE_PARAMS = ("force", "max_resistance")  # the step parameters that say how hard a step may push or pull (N)


@dataclass(frozen=True, slots=True)
class Forbid:
    """What a hazard forbids near its part: steps of these primitives, these rack tools, a step
    that may push or pull harder than ``max_force`` newtons, or (``contact``) any touch at all."""

    primitives: frozenset[str] = frozenset()
    tools: frozenset[str] = frozenset()
    max_force: float | None = None
    contact: bool = False

    def step_breach(self, primitive: str, params: Mapping[str, Any]) -> str | None:
        """Why this forbids a ``primitive`` step with ``params`` (the primitive, a force over the
        limit, any touch), or None."""
        if self.contact:
            return f"its '{primitive}' step touches it"
        if primitive in self.primitives:
            return f"its '{primitive}' step is forbidden"
        if self.max_force is not None:
            for key in FORCE_PARAMS:
                value = params.get(key)
                if isinstance(value, (int, float)) and value > self.max_force:
                    return f"its '{primitive}' step's {key} {value:g} N exceeds {self.max_force:g} N"
        return None

    def tool_breach(self, tool: str | None) -> str | None:
        """Why this forbids touching with ``tool`` (the rack tool the arm carries), or None."""
        if tool is not None and tool in self.tools:
            return f"tool '{tool}' is forbidden"
        return None

    def hold_breach(self, motion: HoldMotion | None, tool: str | None) -> str | None:
        """Why this forbids a hold with ``tool`` on the holding arm and ``motion`` (an active hold's:
        its lift, a primitive, with its ``force_n`` as the lift's force): the tool, the motion, or any
        touch; None if it does not."""
        why = self.tool_breach(tool)
        if why is None and motion is not None and not self.contact:
            lifted = self.step_breach("lift", {} if motion.force_n is None else {"max_resistance": motion.force_n})
            why = None if lifted is None else lifted.removeprefix("its ")
        if why is not None:
            return f"its hold's {why}"
        return "its hold touches it" if self.contact else None

    def template_breach(self, template: Template) -> str | None:
        """Why this forbids ``template`` whatever the arm carries: its own tool, one of its steps, or
        its hold's own tool or motion."""
        why = self.tool_breach(template.tool)
        why = why or next((b for step in template.steps
                           if (b := self.step_breach(step.primitive, step.params)) is not None), None)
        hold = template.hold
        if why is None and hold is not None and (hold.tool is not None or hold.motion is not None):
            why = self.hold_breach(hold.motion, hold.tool)
        return why


@dataclass(frozen=True, slots=True)
class Hazard:
    """A part no action may touch, or come within ``within`` metres of its footprint, in a way
    ``forbid`` forbids; with ``until``, only while a part that selector matches is in the device
    (or is expected and not yet seen)."""

    name: str
    part: Selector
    forbid: Forbid
    within: float = 0.0
    until: Selector | None = None
    description: str = ""


@dataclass(frozen=True, slots=True)
class PackDetector:
    """The detector a pack names: a registered back-end, its weights or model file (a path, resolved
    against the pack's folder) and its class names in the model's order, where given."""

    backend: str
    weights: str | None = None
    labels: tuple[str, ...] = ()


@dataclass(frozen=True, slots=True)
class Pack:
    """A validated device pack."""

    name: str
    version: int
    title: str
    description: str
    categories: Mapping[str, str]
    bins: Mapping[str, str]
    layers: tuple[Layer, ...]
    reorientations: tuple[Reorientation, ...]
    labels: Mapping[str, Label]
    rules: tuple[Rule, ...]
    tie_breaks: tuple[str, ...]
    templates: Mapping[str, Template]
    source: str = ""
    detector_classes: Mapping[str, str] = field(default_factory=lambda: MappingProxyType({}))
    cell: str | None = None  # the cell a run takes when none is given: a bundled name or a file path
    detector: PackDetector | None = None  # the detector a sim run sees with when none is given
    hazards: tuple[Hazard, ...] = ()  # format 3: what no action may do on or near a part

    def without_counts(self) -> Pack:
        """This pack with no label's ``expected_count``: for scenes of a part of a device, or made
        by program, which the counts of a full device do not describe."""
        return replace(self, labels=MappingProxyType(
            {name: replace(label, expected_count=None) for name, label in self.labels.items()}))

    @property
    def ordering_rules(self) -> tuple[Rule, ...]:
        """The rules that make edges in the part graph."""
        return tuple(rule for rule in self.rules if rule.orders)

    @property
    def safety_rules(self) -> tuple[Rule, ...]:
        """The rules checked before an action starts, whose violation stops the run."""
        return tuple(rule for rule in self.rules if not rule.orders)

    def unseen_guards(self, guard: Selector, seen: Mapping[str, int]) -> tuple[str, ...]:
        """The labels ``guard`` selects that a full device has (an ``expected_count``) and of which
        no part was seen yet (``seen``: parts seen so far by label): a guard expected but unseen."""
        return tuple(name for name in self.labels_matching(guard)
                     if (count := self.labels[name].expects()) is not None and count.low > 0 and not seen.get(name))

    def stays_in_place(self, label: str) -> bool:
        """Whether the label's chain leaves its part in the device (no step carries it to a bin: a
        connector unplugged, a captive screw loosened) rather than taking it out."""
        return not any("bin" in step.params for action in self.labels[label].actions
                       for step in self.templates[action].steps)

    def windows(self, label: str) -> tuple[tuple[int, int, Window], ...]:
        """The label's time windows as (index of the action that opens it, index of the action that
        must start within it, the window), by the indices of the label's chain of actions; the window
        opens at the last ``after`` action before the windowed one."""
        actions = self.labels[label].actions
        found = []
        for end, name in enumerate(actions):
            window = self.templates[name].within
            opening = next((i for i in range(end - 1, -1, -1) if actions[i] == window.after), None) \
                if window is not None else None
            if window is not None and opening is not None:
                found.append((opening, end, window))
        return tuple(found)

    def related_windows(self, label: str) -> tuple[tuple[int, Window], ...]:
        """The label's windows that a related part opens, as (index of the windowed action in the
        label's chain, the window): those whose ``after`` the label's chain does not run before it."""
        own = {end for _, end, _ in self.windows(label)}
        found = []
        for end, name in enumerate(self.labels[label].actions):
            window = self.templates[name].within
            if window is not None and end not in own:
                found.append((end, window))
        return tuple(found)

    def fallbacks(self, label: str, template: str) -> tuple[Fallback, ...]:
        """The fallbacks of a try of ``template`` on a part of ``label``: the label's for it, else the template's."""
        return self.labels[label].fallbacks.get(template, self.templates[template].fallbacks)

    def fallback_for(self, label: str, template: str, reason: str) -> str | None:
        """The template that takes over when a try of ``template`` on a part of ``label`` fails for
        ``reason``: the first of its fallbacks (``fallbacks``) that lists the reason; None: none does."""
        return next((f.use for f in self.fallbacks(label, template) if reason in f.on), None)

    def next_try(self, label: str, template: str, reason: str, attempt: int) -> tuple[str, int] | None:
        """What follows try ``attempt`` (0 is the first) of ``template`` on a part of ``label``
        failing for ``reason``: the template and try of the next: the same template's next try while
        its retry policy retries the reason, else the first try of its first fallback for the reason
        (``fallback_for``); None: the part gives up."""
        if self.templates[template].retry.may_retry(reason, attempt):
            return template, attempt + 1
        alternative = self.fallback_for(label, template, reason)
        return None if alternative is None else (alternative, 0)

    def label_for(self, name: str) -> str | None:
        """The label a detector class or label name stands for (None: neither)."""
        if name in self.labels:
            return name
        return self.detector_classes.get(name)

    def layer(self, name: str) -> Layer:
        return next(layer for layer in self.layers if layer.name == name)

    def side_of(self, label: str) -> str:
        return self.layer(self.labels[label].layer).side

    def rule(self, name: str) -> Rule:
        for rule in self.rules:
            if rule.name == name:
                return rule
        raise KeyError(f"pack '{self.name}' has no rule '{name}'; rules: "
                       + ", ".join(r.name for r in self.rules))

    def reorientation(self, from_side: str, to_side: str) -> Reorientation | None:
        for reorientation in self.reorientations:
            if (reorientation.from_side, reorientation.to_side) == (from_side, to_side):
                return reorientation
        return None

    def holding_rules(self, fastener: str, held: str) -> tuple[Rule, ...]:
        """The precedence rules by which parts of label ``fastener`` hold parts of label ``held`` (none
        across sides: rules link the parts of one side)."""
        if self.side_of(fastener) != self.side_of(held):
            return ()
        return tuple(r for r in self.rules if r.kind == "precedence"
                     and r.before.matches(self.labels[fastener]) and r.after.matches(self.labels[held]))

    def labels_matching(self, selector: Selector) -> tuple[str, ...]:
        return tuple(name for name, label in self.labels.items() if selector.matches(label))
