"""The faults a bench injects unless told otherwise, per executor: a module that imports nothing, so
``egrap bench``'s options are declared without loading the bench.

The paper's kinds of faults (Table 5's text: a vacuum leak on a pick, the micro-camera's light
dimmed, a lid screw not fully out before the guarded lift; and reflections, its perception
fault) at rates that make about 5 failures in 30 trials likely without recovery. A full HDD run
has about 7 vacuum picks, 24 fine alignments, 24 unscrews and a few hundred rendered frames; each
of the three failure kinds is given about a 1-in-18 chance per trial (see docs/bench.md).
"""

DEFAULT_FAULTS: dict[str, tuple[str, ...]] = {
    "sim": ("vacuum_leak=0.008", "dim_light=0.005", "screw_not_out=0.0025", "reflections=0.002"),
    "kinematic": ("failed_engagement=0.0025", "lost_suction=0.005", "resistance_stop=0.008"),
}
