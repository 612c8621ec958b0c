"""The controller faults a dry run rehearses on its emulated controllers (``egrap xarm dry-run
--inject``): a module that imports nothing, so the command's options are declared without loading
the executor."""

FAULTS = ("collision", "joint_limit", "lost_connection", "stall", "pause", "no_vacuum", "slip")
