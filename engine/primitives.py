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
}

CORE_PRIMITIVES: frozenset[str] = frozenset(PRIMITIVES)
