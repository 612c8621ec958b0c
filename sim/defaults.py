"""What the sim falls back on when it is not told: a module that imports nothing, so that a command's
options are declared without loading the sim."""

DEFAULT_DEVICE = "seagate"  # the device model the sim builds (of the bundled HDD pack)

ACTED_OUT = frozenset({"approach", "align", "seat", "rotate", "retract", "pick", "grasp", "lift", "pull", "place",
                       "release", "flip", "scan", "tool_change", "heat", "cut"})
"""The primitives the sim acts out (``sim.primitives.dispatch.HANDLERS``): not yet pry, so a pack
that needs it is refused before anything moves, never cut off half way."""
