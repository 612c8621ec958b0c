"""The role an action or a timeline interval plays in a run: read by code, never parsed from ids."""
from __future__ import annotations

from enum import StrEnum


class Role(StrEnum):
    """What an action (or a timeline interval) is to the run: code reads this, never the id."""

    OPERATE = "operate"      # an arm works a part with one of the pack's templates
    TAKE_HOLD = "take_hold"  # the holding arm takes hold before a held operation
    HOLDING = "holding"      # the holding arm holds while the operation runs (timeline only)
    LET_GO = "let_go"        # the holding arm lets go after it
    REORIENT = "reorient"    # the whole device is turned from one side to another
    TOOL_CHANGE = "tool_change"  # an arm swaps its tool at the cell's rack before working a part
    RETREAT = "retreat"      # an idle arm goes home, out of the space another arm's work needs
    TRANSIT = "transit"      # an arm moves alone to where its next action starts (from the rack)

    @property
    def is_hold(self) -> bool:
        return self in (Role.TAKE_HOLD, Role.HOLDING, Role.LET_GO)


HOLD_CLEARANCE = 0.05  # m above the hold point the holding arm approaches from and retracts to
HOLD_VACUUM = 40.0  # kPa: the seal an active hold's cup makes before it lifts (what the packs' picks ask)

# the names people read for the holding arm's pieces (ids and the template column, never parsed)
_PIECE_NAMES = {Role.TAKE_HOLD: "hold", Role.HOLDING: "holding", Role.LET_GO: "unhold"}


def piece_name(role: Role) -> str:
    """The readable name of a hold piece: ``hold``, ``holding`` or ``unhold``."""
    return _PIECE_NAMES[role]
