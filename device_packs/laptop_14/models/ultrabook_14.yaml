# yaml-language-server: $schema=../../schema/device-model.schema.json
#
# Simulator ground truth for a 14-inch laptop: geometry the simulators build, never
# what the engine plans from (the engine learns the device by perception).
# Device frame: origin at the centre of the bottom face, x along the length, y
# across, z up with the underside (the pack's first side, 'bottom') up as it sits
# in the holder. Metres. The chassis is an open tray: the internals lie on its
# floor under the base cover; the keyboard side lies below the floor.
egrap_device_model: 1
name: ultrabook_14
title: 14-inch ultrabook, base cover up (simulated layout)
pack: laptop_14
size: [0.32, 0.22, 0.026]

screw_variants:
  ph0_cover: {drive: phillips_ph0, head_diameter: 0.0045, head_height: 0.0008, shank_length: 0.0040,
              thread_pitch: 0.0004, capture_tolerance: 0.0005, description: "M2 x 4 wafer head, base cover"}
  ph0_internal: {drive: phillips_ph0, head_diameter: 0.0040, head_height: 0.0008, shank_length: 0.0030,
                 thread_pitch: 0.0004, capture_tolerance: 0.0005, description: "M2 x 3, battery, drive, fan"}
  ph0_spring: {drive: phillips_ph0, head_diameter: 0.0050, head_height: 0.0020, shank_length: 0.0035,
               thread_pitch: 0.0004, capture_tolerance: 0.0005, description: "M2 spring-loaded, heat sink"}
  t5_board: {drive: torx_t5, head_diameter: 0.0040, head_height: 0.0008, shank_length: 0.0025,
             thread_pitch: 0.0004, capture_tolerance: 0.0004, description: "M1.6 Torx T5, mainboard"}

parts:
  chassis:
    label: chassis
    description: The frame and top case, an open tray; it sits in the holder.
    shape: tray
    material: aluminium
    center: [0.0, 0.0, 0.0155]
    size: [0.32, 0.22, 0.019]
    wall: 0.003
    floor: [0.006, 0.008]
  bottom_cover:
    label: bottom_cover
    host: chassis
    shape: box
    material: aluminium
    center: [0.0, 0.0, 0.0255]
    size: [0.32, 0.22, 0.001]
    suction: [{face: top, center: [0.0, 0.0], size: [0.2, 0.12]}]
  cover_screw_1: {label: bottom_cover_screw, host: bottom_cover, variant: ph0_cover, at: [-0.15, -0.1]}
  cover_screw_2: {label: bottom_cover_screw, host: bottom_cover, variant: ph0_cover, at: [0.0, -0.1]}
  cover_screw_3: {label: bottom_cover_screw, host: bottom_cover, variant: ph0_cover, at: [0.15, -0.1]}
  cover_screw_4: {label: bottom_cover_screw, host: bottom_cover, variant: ph0_cover, at: [-0.15, 0.1]}
  cover_screw_5: {label: bottom_cover_screw, host: bottom_cover, variant: ph0_cover, at: [0.0, 0.1]}
  cover_screw_6: {label: bottom_cover_screw, host: bottom_cover, variant: ph0_cover, at: [0.15, 0.1]}
  cover_screw_7: {label: bottom_cover_screw, host: bottom_cover, variant: ph0_cover, at: [-0.15, 0.0]}
  cover_screw_8: {label: bottom_cover_screw, host: bottom_cover, variant: ph0_cover, at: [0.15, 0.0]}
  battery:
    label: battery
    host: chassis
    shape: box
    material: plastic
    center: [-0.07, -0.06, 0.011]
    size: [0.16, 0.08, 0.006]
  battery_screw_1: {label: battery_screw, host: battery, variant: ph0_internal, at: [-0.14, -0.03]}
  battery_screw_2: {label: battery_screw, host: battery, variant: ph0_internal, at: [0.0, -0.09]}
  battery_connector:
    label: battery_connector
    description: The battery cable's plug in the mainboard's socket; unplugged, it stays on the cable.
    host: battery
    shape: box
    material: plastic
    center: [0.03, -0.05, 0.009]
    size: [0.012, 0.008, 0.002]
    connector: {kind: wire_to_board, mates_with: mainboard}
  ssd:
    label: ssd
    host: chassis
    shape: box
    material: fr4
    center: [-0.09, 0.05, 0.0095]
    size: [0.08, 0.022, 0.003]
  ssd_screw: {label: ssd_screw, host: ssd, variant: ph0_internal, at: [-0.052, 0.05]}
  mainboard:
    label: mainboard
    host: chassis
    shape: box
    material: fr4
    center: [0.06, 0.05, 0.009]
    size: [0.18, 0.1, 0.002]
  board_screw_1: {label: board_screw, host: mainboard, variant: t5_board, at: [-0.025, 0.005]}
  board_screw_2: {label: board_screw, host: mainboard, variant: t5_board, at: [0.145, 0.005]}
  board_screw_3: {label: board_screw, host: mainboard, variant: t5_board, at: [0.145, 0.095]}
  board_screw_4: {label: board_screw, host: mainboard, variant: t5_board, at: [-0.025, 0.095]}
  heatsink:
    label: heatsink
    host: mainboard
    shape: box
    material: aluminium
    center: [0.05, 0.05, 0.0115]
    size: [0.06, 0.04, 0.003]
  heatsink_screw_a: {label: heatsink_screw, host: heatsink, variant: ph0_spring, captive: true,
                     threads_into: mainboard, at: [0.025, 0.035], sequence: 1}
  heatsink_screw_b: {label: heatsink_screw, host: heatsink, variant: ph0_spring, captive: true,
                     threads_into: mainboard, at: [0.075, 0.035], sequence: 3}
  heatsink_screw_c: {label: heatsink_screw, host: heatsink, variant: ph0_spring, captive: true,
                     threads_into: mainboard, at: [0.075, 0.065], sequence: 2}
  heatsink_screw_d: {label: heatsink_screw, host: heatsink, variant: ph0_spring, captive: true,
                     threads_into: mainboard, at: [0.025, 0.065], sequence: 4}
  fan:
    label: fan
    host: chassis
    shape: box
    material: plastic
    center: [0.11, 0.05, 0.0125]
    size: [0.05, 0.05, 0.005]
  fan_screw_1: {label: fan_screw, host: fan, variant: ph0_internal, at: [0.09, 0.03]}
  fan_screw_2: {label: fan_screw, host: fan, variant: ph0_internal, at: [0.13, 0.03]}
  fan_screw_3: {label: fan_screw, host: fan, variant: ph0_internal, at: [0.13, 0.07]}
  fan_connector:
    label: fan_connector
    description: The fan cable's plug in the mainboard's socket, beside the fan.
    host: fan
    shape: box
    material: plastic
    center: [0.11, 0.085, 0.011]
    size: [0.01, 0.006, 0.002]
    connector: {kind: wire_to_board, mates_with: mainboard}
  keyboard:
    label: keyboard
    description: Under the chassis floor as mounted; on top once the laptop is turned over.
    host: chassis
    shape: box
    material: plastic
    center: [0.0, 0.02, 0.0015]
    size: [0.28, 0.12, 0.003]
  keyboard_board:
    label: keyboard_board
    host: chassis
    shape: box
    material: fr4
    center: [0.0, 0.02, 0.0045]
    size: [0.2, 0.06, 0.003]
