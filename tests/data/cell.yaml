# yaml-language-server: $schema=../../device_packs/schema/cell.schema.json
#
# The tests' two-arm cell, modelled on the shipped paper_testbed so that editing that file breaks
# no engine test. Numbers the tests rely on: tooling arm speed 0.25 m/s, acceleration 1.0 m/s^2,
# capabilities [screwdriver, camera]; manipulation arm [vacuum]; safety max_speed 0.5 m/s.
egrap_cell: 1
name: test_cell
description: The tests' dual-arm cell.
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
