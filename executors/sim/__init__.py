"""The pybullet executor: the concurrent Executor protocol on the simulated testbed (``sim/``)."""
from executors.sim.executor import DEFAULT_DEVICE, SimExecutor

__all__ = ["DEFAULT_DEVICE", "SimExecutor"]
