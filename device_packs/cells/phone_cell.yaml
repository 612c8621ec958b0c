# yaml-language-server: $schema=../schema/cell.schema.json
#
# A dual-arm cell for smartphones: a tooling arm that swaps, at a rack, a Phillips PH000 bit, a
# heated pad (the back glass's adhesive), a plastic opening pick (drawn along a glued seam) and a
# SIM eject pin; and a manipulation arm that swaps a suction cup for plastic-tipped tab tweezers
# (pull tabs, flex connectors, the SIM tray). No metal tool is needed near the battery.
# World frame: origin at the holder, x along the bench. Runs on the kinematic and sim executors;
# it names no controllers, so not on the xarm executor (a real cell adds its arms' connections).
egrap_cell: 1
name: phone_cell
description: Dual-arm cell with a tool rack, for smartphones.
device_holder:
  position: [0.0, 0.0, 0.0]
arms:
  tooling:
    model: xArm5
    role: Screws, heat, the opening pick and the SIM pin; close-range perception.
    dof: 5
    capabilities: [screwdriver, camera, heater, lever]
    base: [0.0, -0.45, 0.0]
    reach: 0.70
    speed: 0.25
    acceleration: 1.0
    home: [0.0, -0.25, 0.20]
    tool: {name: quick_change_driver, radius: 0.025, length: 0.14, rpm: 400}
    cameras: [rgbd_camera, micro_camera]
    mounted_tool: phillips_ph000
  manipulation:
    model: UF850
    role: Holds and lifts the glass, pulls tabs and flex connectors, takes freed parts away.
    dof: 6
    capabilities: [vacuum, gripper]
    base: [0.0, 0.55, 0.0]
    reach: 0.85
    speed: 0.40
    acceleration: 1.5
    home: [0.0, 0.30, 0.25]
    tool: {name: tool_changer, radius: 0.03, length: 0.10}
    mounted_tool: suction_cup
cameras:
  rgbd_camera: {kind: rgbd, model: Intel RealSense D435i, resolution: [640, 480], fps: 30}
  micro_camera: {kind: rgb, model: tool-axis micro-camera, resolution: [640, 480], fps: 30, fov_deg: 67,
                 focus_range: [0.03, 0.10]}
tool_rack:
  change_time: 3.0
  tools:
    phillips_ph000: {position: [-0.22, -0.32, 0.05], arms: [tooling], description: Phillips PH000 bit (steel).}
    heat_pad: {position: [-0.26, -0.32, 0.05], arms: [tooling], description: "Heated pad for adhesive, up to 150 °C."}
    opening_pick: {position: [-0.30, -0.32, 0.05], arms: [tooling], description: Plastic opening pick.}
    eject_pin: {position: [-0.34, -0.32, 0.05], arms: [tooling], description: SIM eject pin (steel).}
    suction_cup: {position: [-0.14, 0.30, 0.05], arms: [manipulation]}
    tab_tweezers: {position: [-0.14, 0.40, 0.05], arms: [manipulation], description: Plastic-tipped tweezers.}
bins:
  screws: {position: [0.22, -0.28, 0.05]}
  glass: {position: [-0.30, 0.30, 0.05]}
  batteries: {position: [-0.30, 0.14, 0.05]}
  small_parts: {position: [-0.30, -0.02, 0.05]}
  components: {position: [0.30, 0.30, 0.05]}
  boards: {position: [0.30, 0.14, 0.05]}
  flex: {position: [0.30, -0.02, 0.05]}
  chassis: {position: [0.04, 0.38, 0.05]}
safety:
  margin: 0.02
  max_speed: 0.5
