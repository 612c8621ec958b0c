"""The kinematic executor: discrete-event timing with no physics, and seeded faults."""

from executors.kinematic.executor import FaultRates, KinematicExecutor, KinematicSettings

__all__ = ["FaultRates", "KinematicExecutor", "KinematicSettings"]
