"""Which parts' removal may reveal others, by the pack's rules: the ``before`` end of an ``access``
rule (a lid, a board that blocks what lies under it) or of a ``covers`` relation (a holder over a
platter). The loop looks again after such a removal, before the next ready part goes; the layers a
removal may reveal parts of (the labels at those rules' ``after`` end) say whether that look is the
first at a layer, and whether something is expected under the part."""
from __future__ import annotations

from engine.pack.model import Pack


def revealing_labels(pack: Pack) -> frozenset[str]:
    """The labels whose parts, once removed, may leave others in view that were not."""
    return frozenset(revealed_labels(pack))


def revealed_labels(pack: Pack) -> dict[str, frozenset[str]]:
    """Each label whose parts, once removed, may leave others in view that were not, with the labels
    they may reveal."""
    rules = [rule for rule in pack.ordering_rules if rule.kind == "access" or rule.relation.type == "covers"]
    out: dict[str, frozenset[str]] = {}
    for name, label in pack.labels.items():
        mine = [rule for rule in rules if rule.before.matches(label)]
        if mine:
            out[name] = frozenset(other_name for other_name, other in pack.labels.items()
                                  if any(rule.after.matches(other) for rule in mine))
    return out
