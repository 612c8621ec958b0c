"""Scenes: part instances and their poses, scene files, the sides of a device, shape checks."""
