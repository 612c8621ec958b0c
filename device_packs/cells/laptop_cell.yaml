# yaml-language-server: $schema=../schema/cell.schema.json
#
# A dual-arm cell for laptops: a tooling arm with a screwdriver whose bits it
# swaps at a rack (Phillips PH0, Torx T5), and a manipulation arm that swaps a
# suction cup for a parallel gripper, with a spudger on the gripper body for
# snap fits. World frame: origin at the holder, x along the bench.
egrap_cell: 1
name: laptop_cell
description: Dual-arm cell with a tool rack, for laptops.
device_holder:
  position: [0.0, 0.0, 0.0]
arms:
  tooling:
    model: xArm6
    dof: 6
    capabilities: [screwdriver, camera]
    base: [0.0, -0.45, 0.0]
    reach: 0.70
    speed: 0.30
    acceleration: 1.5
    home: [0.0, -0.25, 0.20]
    tool: {name: quick_change_driver, radius: 0.02, length: 0.12, rpm: 400}
    cameras: [rgbd_camera, micro_camera]
    mounted_tool: phillips_ph0
  manipulation:
    model: UF850
    dof: 6
    capabilities: [vacuum, gripper, lever]
    base: [0.0, 0.55, 0.0]
    reach: 0.85
    speed: 0.40
    acceleration: 1.5
    home: [0.0, 0.30, 0.25]
    tool: {name: tool_changer, radius: 0.035, length: 0.12}
    mounted_tool: suction_cup
cameras:
  rgbd_camera: {kind: rgbd, model: Intel RealSense D435i, resolution: [640, 480], fps: 30}
  micro_camera: {kind: rgb, model: tool-axis micro-camera, resolution: [640, 480], fps: 30}
tool_rack:
  change_time: 3.0
  tools:
    phillips_ph0: {position: [-0.24, -0.32, 0.05], arms: [tooling], description: Phillips PH0 bit.}
    torx_t5: {position: [-0.28, -0.32, 0.05], arms: [tooling], description: Torx T5 bit.}
    suction_cup: {position: [-0.24, 0.40, 0.05], arms: [manipulation]}
    parallel_gripper: {position: [-0.30, 0.40, 0.05], arms: [manipulation]}
bins:
  screws: {position: [0.22, -0.30, 0.05]}
  covers: {position: [-0.34, 0.28, 0.05]}
  batteries: {position: [-0.34, 0.12, 0.05]}
  components: {position: [0.34, 0.28, 0.05]}
  boards: {position: [0.34, 0.12, 0.05]}
  chassis: {position: [0.0, 0.42, 0.05]}
safety:
  margin: 0.02
  max_speed: 0.5
