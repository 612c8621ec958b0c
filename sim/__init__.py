"""The pybullet world: device bodies from device models, arms, tools, cameras, faults."""
