"""Implementations of the engine's Executor protocol (kinematic, pybullet, real xArm)."""
