"""The eGRAP engine: device-agnostic pack loading, validation and planning.

Nothing here names a part of any device and nothing here needs pybullet,
torch, OpenCV or a robot.
"""
