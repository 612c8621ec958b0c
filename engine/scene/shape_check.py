"""Parts whose outline a rule tests must have one: a rule never goes quiet for want of a shape.

``within_footprint`` asks which parts lie inside a part's footprint and ``covers`` how much of
another part a footprint lies over. A part those rules test with no outline (a point, a line,
a sliver) would simply get no edges, so a lid without a footprint would be lifted while its
screws are still in. This module finds such parts; the scene loader reports them located in
the file, and the live part graph refuses them when they are added.
"""
from __future__ import annotations

from collections.abc import Iterable

from engine.errors import InvalidPartError
from engine.geometry import Footprint
from engine.pack.model import Pack, Rule
from engine.scene.model import PartInstance

MIN_AREA = 1e-8  # m^2 (0.01 mm^2): less than this is no outline to test containment or overlap in

_TESTS = {"within_footprint": "tests which parts lie inside its footprint",
          "covers": "tests which parts its footprint lies over"}


def outline_fault(footprint: Footprint) -> str | None:
    """What keeps ``footprint`` from being tested for containment or overlap; None if nothing."""
    corners = len(footprint.vertices)
    if corners == 1:
        return "has no area: its footprint is a single point"
    if corners == 2:
        return "has no area: its footprint is a line (a zero width, or corners on one line)"
    area = footprint.area
    if area < MIN_AREA:
        return f"has almost no area: its footprint covers {area:.2g} m^2 (at least {MIN_AREA:g} m^2 needed)"
    return None


def rules_testing_shape(pack: Pack, label: str) -> list[Rule]:
    """The pack's rules that test the footprint of a part with this label."""
    declared = pack.labels.get(label)
    if declared is None:
        return []
    return [rule for rule in pack.rules
            if (end := rule.relation.shaped_end) is not None and getattr(rule, end).matches(declared)]


def shape_fault(pack: Pack, part: PartInstance, *, given: bool = True,
                rules: list[Rule] | None = None) -> str | None:
    """Why ``part`` cannot be ordered by the rules of ``pack`` that test its footprint, or None if it can.

    ``given=False`` says the part came with no footprint at all (a scene instance without one
    and without a default from its label); ``rules`` may pass in :func:`rules_testing_shape`.
    """
    testing = rules_testing_shape(pack, part.label) if rules is None else rules
    if not testing:
        return None
    fault = "has no footprint" if not given else outline_fault(part.footprint)
    if fault is None:
        return None
    needs = "; ".join(f"rule '{r.name}' ({r.relation.type}) {_TESTS[r.relation.type]}" for r in testing)
    remedy = ("give it a footprint ({extent: [x, y]} or {polygon: [[x, y], ...]})"
              f" or declare labels.{part.label}.default_extent in pack '{pack.name}'") if not given \
        else "give it a footprint with an area"
    return f"part '{part.id}' ({part.label}) {fault}, but {needs}; {remedy}"


def require_shapes(pack: Pack, parts: Iterable[PartInstance]) -> None:
    """Raise InvalidPartError naming every part whose footprint a rule tests but which has none."""
    by_label: dict[str, list[Rule]] = {}
    faults = []
    for part in parts:
        rules = by_label.get(part.label)
        if rules is None:
            rules = by_label[part.label] = rules_testing_shape(pack, part.label)
        if rules:
            fault = shape_fault(pack, part, rules=rules)
            if fault:
                faults.append(fault)
    if faults:
        raise InvalidPartError("\n".join(faults))
