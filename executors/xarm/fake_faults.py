"""The controller faults the fake controllers rehearse (``egrap xarm dry-run --inject``): a module that
imports nothing, so the command's options are declared without loading the executor."""

FAULTS = ("collision", "joint_limit", "lost_connection", "no_vacuum", "stuck", "slip", "stall")
