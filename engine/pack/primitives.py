"""The primitive steps action templates are built from.

Each executor declares the subset it can run; the union over the registered
executors is what ``egrap validate`` accepts.  Parameters of each primitive are
defined in ``device_packs/schema/pack.schema.json``.
"""
from __future__ import annotations

PRIMITIVES: dict[str, str] = {
    "approach": "move to a pose offset from the part (coarse, from perception)",
    "align": "visual servoing on a camera until the residual is within tolerance",
    "seat": "guarded axial motion that seats the tool and checks engagement",
    "rotate": "turn the screwdriver for a duration or a number of turns",
    "retract": "move back along an offset, keeping what the tool holds",
    "pick": "establish a vacuum grasp at a point on the part",
    "lift": "guarded lift; stops when the resistance exceeds the threshold",
    "place": "carry what the tool holds to a bin, or back to an offset from the part",
    "release": "let go of what the tool holds",
    "flip": "turn the held device over about an axis",
    "scan": "capture a view with a camera so perception can update the graph",
    "pry": "lever a snap-fit edge open at a point on the part, within a force limit, and check it let go",
    "grasp": "close a parallel or finger gripper on the part at a width and force",
    "pull": "guarded pull along an axis of the part, within a force limit and a travel",
    "tool_change": "put the arm's tool back in the cell's tool rack and take another",
    "heat": "hold a heater on the part for a time at a temperature (softens adhesive)",
    "cut": "draw a blade along the part's glued joint, within a force limit, over a length",
}

FORMAT_1_PRIMITIVES: frozenset[str] = frozenset(list(PRIMITIVES)[:11])
"""The primitives of pack format 1; the others need ``egrap_pack: 2``, or 3."""

FORMAT_3_PRIMITIVES: frozenset[str] = frozenset({"heat", "cut"})
"""The primitives new in pack format 3 (``egrap_pack: 3``)."""

CORE_PRIMITIVES: frozenset[str] = frozenset(PRIMITIVES)
