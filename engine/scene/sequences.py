"""The order a ``sequence`` relation puts a scene's parts in, and the scene checked against the
pack's sequence rules as it is read.

One rule orders its parts in a chain, which cannot close on itself; but no two of the parts a rule
orders by their scene number may carry the same number (their order would fall to their ids), and
two rules over the same parts may order them both ways, a cycle no teardown can follow (the plan
would leave those parts waiting). Both are refused, located at the part, naming the rules.
"""
from __future__ import annotations

import itertools
import math
import re
from collections.abc import Sequence

from engine.errors import Problem
from engine.pack.checks import shortest_cycle, strongly_connected
from engine.pack.model import Pack, Rule
from engine.pack.yaml_source import Document, JsonPath
from engine.scene.model import PartInstance

Located = tuple[JsonPath, PartInstance]


def _natural(text: str) -> tuple[tuple[int, int | str], ...]:
    """``screw_2`` before ``screw_10``: digit runs compare as numbers."""
    return tuple((0, int(piece)) if piece.isdigit() else (1, piece) for piece in re.findall(r"\d+|\D+", text))


def sequence_order(parts: Sequence[PartInstance], by: str) -> list[PartInstance]:
    """``parts`` in the order a ``sequence`` relation asks for (ties by id).

    ``id``: natural order of the ids; ``sequence``: the scene's numbers; ``x``, ``y``: along that
    world axis; ``angle``: counter-clockwise round the parts' centre, from +x; ``star``: the angular
    order taken as a star: for an even count each part is followed by the one opposite it (1, 3,
    2, 4 for four), for an odd count every (n // 2)-th part (1, 3, 5, 2, 4 for five).
    """
    by_id = sorted(parts, key=lambda p: _natural(p.id))
    if by == "id":
        return by_id
    if by == "sequence":
        return sorted(by_id, key=lambda p: p.sequence if p.sequence is not None else math.inf)
    if by in ("x", "y"):
        axis = 0 if by == "x" else 1
        return sorted(by_id, key=lambda p: p.position[axis])
    cx = sum(p.position[0] for p in parts) / max(len(parts), 1)
    cy = sum(p.position[1] for p in parts) / max(len(parts), 1)

    def angle(p: PartInstance) -> float:
        turn = math.atan2(p.position[1] - cy, p.position[0] - cx)
        return turn + math.tau if turn < -1e-9 else max(turn, 0.0)  # [0, 2 pi), rounding noise on +x at 0

    around = sorted(by_id, key=angle)
    if by == "angle" or len(around) < 3:
        return around
    n = len(around)
    if n % 2 == 0:
        return [around[k + half] for k in range(n // 2) for half in (0, n // 2)]
    return [around[(k * (n // 2)) % n] for k in range(n)]


def sequence_problems(document: Document, pack: Pack, located: Sequence[Located]) -> list[Problem]:
    """The problems of the instances (each with where it is in ``document``) against ``pack``'s
    sequence rules: numbers used twice under one rule, and rules that order parts both ways."""
    rules = [(rule, [(path, part) for path, part in located if rule.before.matches(pack.labels[part.label])])
             for rule in pack.ordering_rules if rule.relation.type == "sequence"]
    problems = [problem for rule, mine in rules if rule.relation.by == "sequence"
                for problem in _numbers_used_twice(document, rule, mine)]
    return problems or _cycles(document, rules, located)


def _numbers_used_twice(document: Document, rule: Rule, mine: Sequence[Located]) -> list[Problem]:
    first: dict[float, PartInstance] = {}
    problems = []
    for path, part in mine:
        if part.sequence is None:
            continue  # the loader refuses a part without a number
        if part.sequence in first:
            earlier = first[part.sequence]
            problems.append(document.problem((*path, "sequence"), (
                f"part '{part.id}' ({part.label}) has sequence number {part.sequence:g}, as part '{earlier.id}' "
                f"does; rule '{rule.name}' orders {part.label} parts by their numbers, so give each its own")))
        else:
            first[part.sequence] = part
    return problems


def _cycles(document: Document, rules: Sequence[tuple[Rule, list[Located]]],
            located: Sequence[Located]) -> list[Problem]:
    """One problem per group of parts the rules, taken together, order in a circle."""
    graph: dict[str, set[str]] = {part.id: set() for _, part in located}
    by_rule: dict[tuple[str, str], str] = {}
    for rule, mine in rules:
        chain = sequence_order([part for _, part in mine], rule.relation.by)
        for a, b in itertools.pairwise(chain):
            graph[a.id].add(b.id)
            by_rule.setdefault((a.id, b.id), rule.name)
    where = {part.id: path for path, part in located}
    scene_order = {part.id: i for i, (_, part) in enumerate(located)}
    problems = []
    for component in strongly_connected(graph):
        if len(component) < 2:
            continue
        start = min(component, key=scene_order.__getitem__)
        cycle = shortest_cycle(graph, start, component)
        hops = [(a, b, by_rule[(a, b)]) for a, b in zip(cycle, [*cycle[1:], cycle[0]], strict=True)]
        names = sorted({rule for _, _, rule in hops})
        problems.append(document.problem(where[start], (
            f"rules {', '.join(repr(n) for n in names)} order these parts both ways, so no order exists: "
            f"{', '.join(f'{a} -> {b} ({rule})' for a, b, rule in hops)}; "
            f"give one rule the order of these parts")))
    return problems
