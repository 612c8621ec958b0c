"""The real-arm executor: UFACTORY xArm controllers through xarm-python-sdk."""

from executors.xarm.executor import XArmExecutor, xarm_cell_problems

__all__ = ["XArmExecutor", "xarm_cell_problems"]
