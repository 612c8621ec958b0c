# yaml-language-server: $schema=../schema/cell.schema.json
#
# The paper's testbed: a 5-DoF xArm5 tooling arm (screwdriver with a Torx T8
# bit, eye-in-hand RGB-D camera, micro-camera in the tool body) and a 6-DoF
# UF850 manipulation arm (electric vacuum gripper), the device on a passive
# holder at the centre of the bench between them. World frame: origin at the
# holder, x along the bench, y from the tooling arm towards the manipulation arm.
egrap_cell: 1
name: paper_testbed
description: Dual-arm disassembly cell of the eGRAP paper.
device_holder:
  position: [0.0, 0.0, 0.0]
  description: Passive holder; fixes a 3.5-inch drive with its top surface exposed.
arms:
  tooling:
    model: xArm5
    role: Screw removal, close-range perception.
    dof: 5
    capabilities: [screwdriver, camera]
    base: [0.0, -0.45, 0.0]
    reach: 0.70
    speed: 0.25
    acceleration: 1.0
    home: [0.0, -0.25, 0.20]
    tool: {name: soleilwear_driver, bit: Torx T8, radius: 0.025, length: 0.14, rpm: 200}
    cameras: [rgbd_camera, micro_camera]
  manipulation:
    model: UF850
    role: Holds the device, removes freed parts, turns the device over.
    dof: 6
    capabilities: [vacuum]
    base: [0.0, 0.55, 0.0]
    reach: 0.85
    speed: 0.40
    acceleration: 1.5
    home: [0.0, 0.30, 0.25]
    tool: {name: electric_vacuum_gripper, radius: 0.03, length: 0.10}
cameras:
  rgbd_camera: {kind: rgbd, model: Intel RealSense D435i, resolution: [640, 480], fps: 30}
  micro_camera: {kind: rgb, model: tool-axis micro-camera, resolution: [640, 480], fps: 30, fov_deg: 67,
                 focus_range: [0.03, 0.10]}
bins:
  screws: {position: [0.22, -0.28, 0.05]}
  covers: {position: [-0.30, 0.30, 0.05]}
  components: {position: [0.30, 0.30, 0.05]}
  boards: {position: [-0.30, 0.15, 0.05]}
  chassis: {position: [0.30, 0.15, 0.05]}
safety:
  margin: 0.02
  max_speed: 0.5
