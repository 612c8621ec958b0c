"""What a cell leaves a pack's actions unable to do, known before any scene: a bin no arm that places
there reaches; an action at the device whose space (grown by the cell's safety margin) meets, for
every arm able to do it, where another arm stands idle at its home (its retract pose: an idle arm
goes home and waits there, so such a job would wait for ever); an arm that no template uses. Each
finding is located in the cell file: the bin, the home, the margin, the reach or the arm to change.
Work no arm with its capability reaches at all is found too, within its declared reach and by its
model's joints (``engine.cell.arm_reach``: the tool tip at every pose of the work, the tool straight
down), where a 5-DoF arm's wrist or its links fall short of a reach the cell gives it.

An action is tried at the device holder and, where the caller gives them (the pack's scenes), at
each part its label's templates act on: it is always blocked where every arm able to do it (with
every arm able to hold for it) sweeps, from there, through the standing space of an arm at home."""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

from engine.actions.factory import Action, ActionFactory
from engine.actions.travel import end_pose
from engine.actions.workspace import Box, action_space, box_overlaps, standing_box
from engine.cell.arm_reach import REACHED, reach_miss
from engine.cell.model import Arm, Cell
from engine.errors import Severity
from engine.geometry import Vec3
from engine.pack.model import Pack, Template
from engine.pack.yaml_source import JsonPath
from engine.scene.model import PartInstance

Finding = tuple[JsonPath, str, Severity]
MARGIN, HOME, BIN = "margin", "home", "bin:"  # what a blocked action blames: the margin, a home, a bin (by name)


@dataclass(frozen=True)
class Blame:
    """One way an action is always blocked: what to change, the arm in the way, the action and
    where it was tried, and the largest margin that leaves it clear (None: none does)."""

    kind: str
    other: Arm
    doing: str
    place: str
    clear: float | None
MARGIN_STEPS = 24  # halvings in the search for the largest margin that leaves an action clear


def _shown(pose: Vec3) -> str:
    return "(" + ", ".join(f"{v:.2f}" for v in pose) + ")"


def cell_misfits(pack: Pack, cell: Cell, parts: Sequence[tuple[str, PartInstance]] = ()) -> list[Finding]:
    """(path in the cell file, message, severity) for every bin, home, margin and arm of ``cell``
    that leaves some action of ``pack`` unreachable or always blocked (empty: none). ``parts``:
    (where it comes from, part) to try the part's templates at, besides the device holder."""
    factory = ActionFactory(pack, cell.bins, cell.tool_slots())
    found: list[Finding] = []
    blames: list[Blame] = []
    out_of_reach: dict[str, list[str]] = {}  # capability -> the places no arm with it reaches
    work: list[tuple[Action, str]] = []  # every action tried, and where
    at_holder = f"the device holder {_shown(cell.holder)}"
    for template in pack.templates.values():
        found += _unreachable_bins(template, cell)
        action = factory.resolve(template, None, position=cell.holder)
        work.append((action, at_holder))
        blames += _always_blocked(factory, action, cell, cell.holder, at_holder)
        if not _reaching(cell, template.capability, cell.holder):
            out_of_reach.setdefault(template.capability, []).append(at_holder)
    for source, part in parts:
        here = part.position  # each action of the chain starts where the one before it left the tool
        for name in pack.labels[part.label].actions:
            action = factory.resolve(pack.templates[name], part)
            work.append((action, f"{part.id} of {source}"))
            blames += _always_blocked(factory, action, cell, here, f"{part.id} of {source}")
            if not _reaching(cell, action.capability, part.position):
                out_of_reach.setdefault(action.capability, []).append(f"{part.id} of {source}")
            here = end_pose(action, here)
    return [*found, *_unreached(out_of_reach, cell), *_joints_short(factory, work, cell), *_blamed(blames, cell),
            *_unused_arms(pack, cell)]


def _reaching(cell: Cell, capability: str, target: Vec3) -> list[Arm]:
    """The arms with ``capability`` whose reach from their base takes in ``target``."""
    return [arm for arm in cell.arms_with(capability) if math.dist(arm.base, target) <= arm.reach]


def _unreached(out_of_reach: dict[str, list[str]], cell: Cell) -> list[Finding]:
    """Work no arm with its capability reaches, located at the reach of the arm nearest to it (a
    capability no arm has is the pack check's finding)."""
    found: list[Finding] = []
    for capability, places in out_of_reach.items():
        arms = cell.arms_with(capability)
        if not arms:
            continue
        target = cell.holder
        nearest = min(arms, key=lambda arm: math.dist(arm.base, target) - arm.reach)
        found.append((("arms", nearest.name, "reach"), f"no arm with '{capability}' reaches {_listed(places)}: "
                      f"{nearest.name} reaches {nearest.reach:g} m and the device holder lies "
                      f"{math.dist(nearest.base, target):.2f} m from its base; that work would wait for ever", "error"))
    return found


Pose = tuple[str, Vec3, str]  # (capability, tool tip, what puts it there)


def _work_poses(factory: ActionFactory, work: Sequence[tuple[Action, str]]) -> list[Pose]:
    """Every pose the work puts a tool tip at: each step's of each action (and of its hold's take
    hold and let go), with the capability that does it."""
    poses: list[Pose] = []
    for action, place in work:
        pieces = [action, *(factory.hold_pair(action) if action.hold is not None else ())]
        for piece in pieces:
            poses += [(piece.capability, step.pose, f"{step.primitive} of template '{piece.template}' at {place}")
                      for step in piece.steps if step.pose is not None]
    return poses


def _extremes(arm: Arm, poses: Sequence[Pose]) -> list[Pose]:
    """The poses at the edges of what ``arm`` is asked to reach: farthest and nearest from its
    base axis, highest and lowest, and the corners between (a reach is round the base axis)."""
    def out(pose: Pose) -> float:
        return math.hypot(pose[1][0] - arm.base[0], pose[1][1] - arm.base[1])

    keys = [out, lambda p: -out(p), lambda p: p[1][2], lambda p: -p[1][2],
            lambda p: out(p) + p[1][2], lambda p: out(p) - p[1][2]]
    edges = [max(poses, key=key) for key in keys]
    return list({pose[1]: pose for pose in edges}.values())


def _joints_short(factory: ActionFactory, work: Sequence[tuple[Action, str]], cell: Cell) -> list[Finding]:
    """Poses of the work within an arm's declared reach that no arm with the capability reaches by
    its model's joints (tool straight down), tried at the edges of each arm's work; located at
    the model of the arm that comes nearest."""
    poses = _work_poses(factory, work)
    found: list[Finding] = []
    for capability in sorted({p[0] for p in poses}):
        arms = cell.arms_with(capability)
        mine = [p for p in poses if p[0] == capability and any(math.dist(a.base, p[1]) <= a.reach for a in arms)]
        if not arms or not mine:
            continue
        tried = {p[1]: p for arm in arms for p in _extremes(arm, mine)}
        short = [(min((reach_miss(arm, tip), arm.name) for arm in arms), pose) for tip, pose in tried.items()]
        short = sorted((miss, pose) for miss, pose in short if miss[0] > REACHED)
        if not short:
            continue
        (miss, nearest), (_, tip, what) = short[0]
        arm = cell.arms[nearest]
        found.append((("arms", nearest, "model"), f"no arm with '{capability}' can put its tool tip at {_shown(tip)} "
                      f"({what}) with the tool straight down: the joints of {nearest}'s {arm.model} come "
                      f"{miss * 1000:.0f} mm short ({len(short)} of the {len(tried)} poses at the edges of the work "
                      f"missed); move the arm's base or the work, or use a model that reaches it", "error"))
    return found


def _listed(items: Sequence[str], most: int = 3) -> str:
    shown = list(dict.fromkeys(items))
    more = f" and {len(shown) - most} more" if len(shown) > most else ""
    return ", ".join(shown[:most]) + more


def _blamed(blames: list[Blame], cell: Cell) -> list[Finding]:
    """One finding per thing to change: the margin, each home, each bin (a bin only where the arm in
    its way is not in the way of work at the device already)."""
    found: list[Finding] = []
    margins = [b for b in blames if b.kind == MARGIN]
    if margins:
        found.append((("safety", "margin"), f"safety margin {cell.margin:g} m grows the space of "
                      f"{_listed([f'{b.doing} into where {b.other.name} stands idle at its home' for b in margins])} "
                      f"(at {_listed([b.place for b in margins])}): every such job would wait for ever (a margin "
                      f"up to {min(b.clear or 0.0 for b in margins):.3f} m leaves them clear)", "error"))
    homes = {b.other.name: [h for h in blames if h.kind == HOME and h.other.name == b.other.name]
             for b in blames if b.kind == HOME}
    for name, blamed in homes.items():
        found.append((("arms", name, "home"), f"home {_shown(cell.arms[name].home)} of arm '{name}' lies in the "
                      f"space {_listed([b.doing for b in blamed])} sweeps (at {_listed([b.place for b in blamed])}; "
                      f"with the cell's safety margin {cell.margin:g} m); an idle arm waits at its home, so every "
                      f"such job would wait for ever: move the home clear", "error"))
    bins = {b.kind: [x for x in blames if x.kind == b.kind and x.other.name not in homes]
            for b in blames if b.kind.startswith(BIN)}
    for kind, blamed in bins.items():
        if blamed:
            name, other = kind[len(BIN):], blamed[0].other
            found.append((("bins", name, "position"), f"bin '{name}' at {_shown(cell.bins[name])}: the move to it "
                          f"({_listed([b.doing for b in blamed])}, from {_listed([b.place for b in blamed])}) passes "
                          f"where arm '{other.name}' stands idle at its home {_shown(other.home)}: every such job "
                          f"would wait for ever; move the bin or that home", "error"))
    return found


def _bins_of(template: Template) -> list[str]:
    return [str(step.params["bin"]) for step in template.steps if step.primitive == "place" and "bin" in step.params]


def _unreachable_bins(template: Template, cell: Cell) -> list[Finding]:
    """A bin the template places at that no arm with its capability reaches from its base."""
    found: list[Finding] = []
    arms = cell.arms_with(template.capability)
    for name in _bins_of(template):
        pose = cell.bins.get(name)
        if pose is None or not arms or any(math.dist(arm.base, pose) <= arm.reach for arm in arms):
            continue  # a bin the cell lacks is the pack check's finding (check_pack_against_cell)
        distances = ", ".join(f"{arm.name} reaches {arm.reach:g} m, the bin lies {math.dist(arm.base, pose):.2f} m "
                              f"from its base" for arm in arms)
        found.append((("bins", name, "position"), f"bin '{name}' at {_shown(pose)} is out of reach of every arm "
                      f"with '{template.capability}', and template '{template.name}' places there ({distances}); "
                      f"move the bin within reach", "error"))
    return found


def _in_the_way(factory: ActionFactory, action: Action, arm: Arm, holder: Arm | None, cell: Cell,
                start: Vec3, margin: float) -> list[Arm]:
    """The arms (not ``arm``, not ``holder``) whose tool, idle at home, stands in the space ``arm``
    sweeps doing ``action`` from ``start``, and ``holder`` taking hold and letting go for it."""
    boxes = list(action_space(action, start, arm.tool, margin))
    if holder is not None:
        for piece in factory.hold_pair(action):
            boxes += action_space(piece, holder.home, holder.tool, margin)
    apart = {arm.name, holder.name if holder else None}
    return [other for other in cell.arms.values() if other.name not in apart
            and box_overlaps(standing_box(other.home, other.tool, margin), boxes)]


def _ways(action: Action, cell: Cell) -> list[tuple[Arm, Arm | None]]:
    """Every (operating arm, holding arm) that could do ``action``: arms with its capability that
    reach it, each with every other arm able to hold for it (None: no hold)."""
    operators = _reaching(cell, action.capability, action.target)
    if action.hold is None:
        return [(arm, None) for arm in operators]
    return [(arm, holder) for arm in operators for holder in cell.arms_with(action.hold.capability)
            if holder.name != arm.name]


def _always_blocked(factory: ActionFactory, action: Action, cell: Cell, start: Vec3, place: str) -> list[Blame]:
    """Where every way of doing ``action`` from ``start`` (called ``place``) meets an arm idle at
    its home, what to blame for each arm in the way: the margin (when a smaller one leaves the
    action clear and that arm's standing space, grown by it, covers ``start`` itself), the bin the
    action carries to (when its move there is what meets that arm), else that arm's home."""
    ways = _ways(action, cell)
    blockers = [_in_the_way(factory, action, arm, holder, cell, start, cell.margin) for arm, holder in ways]
    if not ways or not all(blockers):
        return []
    arm, holder = ways[0]
    doing = f"template '{action.template}' on {arm.name}" + (f" (held by {holder.name})" if holder else "")
    clear = None if _in_the_way(factory, action, arm, holder, cell, start, 0.0) else \
        _largest_clear_margin(factory, action, arm, holder, cell, start)
    bins = [name for name in _bins_of(factory.pack.templates[action.template]) if name in cell.bins]
    at_part = _in_the_way(factory, _without_move(action), arm, holder, cell, start, cell.margin)
    blames: list[Blame] = []
    for other in blockers[0]:
        if clear is not None and _covers(standing_box(other.home, other.tool, cell.margin), start):
            kind = MARGIN
        elif bins and other not in at_part:
            kind = f"{BIN}{bins[0]}"
        else:
            kind = HOME
        blames.append(Blame(kind, other, doing, place, clear))
    return blames


def _covers(box: Box, point: Vec3) -> bool:
    return all(box.lo[i] <= point[i] <= box.hi[i] for i in range(3))


def _without_move(action: Action) -> Action:
    """``action`` with its steps cut to those at its part (none of a move to a bin)."""
    kept = tuple(step for step in action.steps if step.primitive not in ("place", "release"))
    return replace(action, steps=kept or action.steps[:0])


def _largest_clear_margin(factory: ActionFactory, action: Action, arm: Arm, holder: Arm | None, cell: Cell,
                          start: Vec3) -> float:
    """The largest margin (to within MARGIN_STEPS halvings) at which ``action`` from ``start``
    meets no arm idle at home."""
    clear, blocked = 0.0, cell.margin
    for _ in range(MARGIN_STEPS):
        middle = (clear + blocked) / 2
        in_the_way = _in_the_way(factory, action, arm, holder, cell, start, middle)
        clear, blocked = (clear, middle) if in_the_way else (middle, blocked)
    return clear


def _unused_arms(pack: Pack, cell: Cell) -> list[Finding]:
    """An arm whose capabilities no template (nor any hold) asks for: it only stands at its home."""
    templates = pack.templates.values()
    used = {t.capability for t in templates} | {t.hold.capability for t in templates if t.hold}
    return [(("arms", arm.name), f"arm '{arm.name}' has no capability a template of pack '{pack.name}' uses "
             f"({', '.join(sorted(arm.capabilities))}; the pack's: {', '.join(sorted(used))}): it stands idle at "
             f"its home {_shown(arm.home)} for the whole run", "warning")
            for arm in cell.arms.values() if not arm.capabilities & used]
