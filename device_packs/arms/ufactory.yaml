# yaml-language-server: $schema=../schema/arm-models.schema.json
#
# The UFACTORY arms the cells name (a cell arm's `model`, matched without regard to case), as a
# chain of revolute joints from the base to the flange: each joint's origin in its parent's frame
# (x, y, z in m; roll, pitch, yaw in degrees, applied about fixed x, then y, then z, as URDF does),
# its axis (z of the joint frame for every joint here) and its limits (degrees). The flange frame is
# the last joint's frame: its z axis is the tool axis.
#
# Where the numbers come from (written out here, not copied):
#   - joint origins: UFACTORY's xarm_ros2, xarm_description/config/kinematics/default/
#     <model>_default_kinematics.yaml (branch humble), the same as the D-H tables of UFACTORY's
#     "Kinematic and Dynamic Parameters" support articles (the published 1.5708 and 3.1416 read
#     here as exactly 90 and 180 degrees);
#   - joint limits: xarm-python-sdk 1.18.4, xarm/core/config/x_config.py, XCONF.Robot.JOINT_LIMITS
#     (xArm5: type XARM5_X4; xArm6: XARM6_X4; UF850: XARM6_X12, the device type the SDK calls 850),
#     which the xacro defaults of xarm_description/urdf/<model>/<model>.urdf.xacro repeat;
#   - link_radius: not published; our approximation of the link tubes from the data sheets'
#     drawings (xArm joint modules about 90 mm across, the UF850's about 110 mm), for the
#     primitive shapes the sim builds (no meshes: none ships in a package we can install).
egrap_arm_models: 1
models:
  xArm5:
    link_radius: 0.045
    joints:
      - {origin: [0, 0, 0.267, 0, 0, 0], limits: [-360, 360]}
      - {origin: [0, 0, 0, -90, 0, 0], limits: [-118.0, 120.0]}
      - {origin: [0.0535, -0.2845, 0, 0, 0, 0], limits: [-225.0, 11.0]}
      - {origin: [0.0775, 0.3425, 0, 0, 0, 0], limits: [-97.0, 180]}
      - {origin: [0.076, 0.097, 0, -90, 0, 0], limits: [-360, 360]}
  xArm6:
    link_radius: 0.045
    joints:
      - {origin: [0, 0, 0.267, 0, 0, 0], limits: [-360, 360]}
      - {origin: [0, 0, 0, -90, 0, 0], limits: [-118.0, 120.0]}
      - {origin: [0.0535, -0.2845, 0, 0, 0, 0], limits: [-225.0, 11.0]}
      - {origin: [0.0775, 0.3425, 0, -90, 0, 0], limits: [-360, 360]}
      - {origin: [0, 0, 0, 90, 0, 0], limits: [-97.0, 180]}
      - {origin: [0.076, 0.097, 0, -90, 0, 0], limits: [-360, 360]}
  UF850:
    link_radius: 0.055
    joints:
      - {origin: [0, 0, 0.364, 0, 0, 0], limits: [-360, 360]}
      - {origin: [0, 0, 0, 90, -90, 0], limits: [-132.0, 132.0]}
      - {origin: [0.39, 0, 0, -180, 0, -90], limits: [-242.0, 3.5]}
      - {origin: [0.15, 0.426, 0, -90, 0, 0], limits: [-360, 360]}
      - {origin: [0, 0, 0, -90, 0, 0], limits: [-124.0, 124.0]}
      - {origin: [0, -0.09, 0, 90, 0, 0], limits: [-360, 360]}
