"""Which parts' removal may reveal others, by the pack's rules: the ``before`` end of an ``access``
rule (a lid, a board that blocks what lies under it) or of a ``covers`` relation (a holder over a
platter). The loop looks again after such a removal, before the next ready part goes."""
from __future__ import annotations

from engine.pack.model import Pack


def revealing_labels(pack: Pack) -> frozenset[str]:
    """The labels whose parts, once removed, may leave others in view that were not."""
    rules = [rule for rule in pack.ordering_rules if rule.kind == "access" or rule.relation.type == "covers"]
    return frozenset(name for name, label in pack.labels.items() if any(rule.before.matches(label) for rule in rules))
