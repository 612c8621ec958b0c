"""What a pack's hazards leave impossible: a label whose own chain of actions a hazard forbids on
its own part for good, so no run could ever remove it (``egrap validate`` refuses the pack)."""
from __future__ import annotations

from engine.errors import Problem
from engine.pack.model import Hazard, Pack
from engine.pack.yaml_source import Document


def lasts_on(hazard: Hazard, label: str, pack: Pack) -> bool:
    """Whether ``hazard`` holds on a part of ``label`` for as long as the part is there: it has no
    ``until``, or its guarding parts include the label itself (a part cannot be gone before itself)."""
    return hazard.until is None or hazard.until.matches(pack.labels[label])


def impossible_chains(pack: Pack, document: Document) -> list[Problem]:
    """One located error per label action a lasting hazard on the label's own part forbids: its
    template's tool or one of its steps (the arm's tool for a template without one is the cell's,
    so it is judged at run time)."""
    problems = []
    for hazard in pack.hazards:
        for label in pack.labels_matching(hazard.part):
            if not lasts_on(hazard, label, pack):
                continue
            for i, name in enumerate(pack.labels[label].actions):
                why = hazard.forbid.template_breach(pack.templates[name])
                if why is not None:
                    lasting = "for good" if hazard.until is None else "until its own parts are gone"
                    problems.append(document.problem(
                        ("labels", label, "actions", i),
                        f"label '{label}' can never be removed: its action '{name}' breaks hazard "
                        f"'{hazard.name}' ({why}), which holds on every {label} part {lasting}; "
                        f"give it a template the hazard allows"))
    return problems
