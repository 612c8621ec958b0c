# yaml-language-server: $schema=../schema/cell.schema.json
#
# The example real cell (xarm_example.yaml) with its control boxes emulated on
# this machine: each arm's controller address is a loopback address, served by
# `egrap xarm emulate --cell xarm_emulated` (one emulated controller per arm at
# the SDK's own ports, which is why each arm has its own address; port 502 needs
# root). Everything else is as in xarm_example.yaml, made up as it is there.
# The emulated controllers' clocks run 100 times faster than the wall clock
# (emulation.time_scale; 1 is real time), so a whole teardown takes seconds.
# See "The controller emulator" in docs/real-cell.md for what it models.
#
# World frame as in paper_testbed.yaml: origin at the holder, metres. Each
# arm's base frame is turned by base_yaw about world z so that its x axis
# points at the holder.
egrap_cell: 1
name: xarm_emulated
description: The example real-arm cell on emulated controllers at loopback addresses (egrap xarm emulate).
device_holder:
  position: [0.0, 0.0, 0.0]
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
    controller:
      ip: 127.0.0.2
      base_yaw: 90
      tcp_offset: [0, 0, 0.14, 0, 0, 0]
      payload: {mass: 0.9, center: [0, 0, 0.06]}
      collision_sensitivity: 3
      reduced_speed: 0.05
      force: {source: ft_sensor}
      io:
        screwdriver:
          run: {bus: tool, ionum: 0}
          reverse: {bus: tool, ionum: 1}
          alarm: {bus: tool, ionum: 0}
          release: {bus: controller, ionum: 0}
          release_pulse: 0.3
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
    controller:
      ip: 127.0.0.3
      base_yaw: -90
      tcp_offset: [0, 0, 0.10, 0, 0, 0]
      payload: {mass: 0.6, center: [0, 0, 0.04]}
      collision_sensitivity: 3
      reduced_speed: 0.05
      force: {source: joint_current, amps_per_newton: 0.05}
      io:
        vacuum: {hardware_version: 1, timeout: 3}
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
emulation:
  time_scale: 100
safety:
  margin: 0.02
  max_speed: 0.5
  # The holder is a fork on a stand, 0.20 m above the bench: the drive rests on
  # its rim, open in the middle, so that after the flip the vacuum cup (the
  # flange 0.10 m behind it) puts the drive down from below. The box reaches
  # down to the bench; on a flat holder (min z at the holder) the executor
  # refuses the flip's place, the flange being below the holder.
  box: {min: [-0.45, -0.45, -0.20], max: [0.45, 0.45, 0.40]}
  watchdog: 30
  # --rehearse: every motion at least this high above the holder (above the
  # tallest device, inside the box); no contact, no vacuum.
  rehearsal_height: 0.15
