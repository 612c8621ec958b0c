# yaml-language-server: $schema=../../schema/device-model.schema.json
#
# Simulator ground truth for a 6-inch smartphone with a glass back: geometry the simulators build,
# never what the engine plans from (the engine learns the device by perception). Device frame:
# origin at the centre of the display face (down in the holder), x along the length, y across,
# z up through the back, which is up as the phone sits in the holder. Metres.
# The frame is an open tray (the display glued in its floor); the back glass is glued onto its rim
# (softened by heat, cut while soft); the battery lies in it on stretch-release pull tabs; the
# mainboard, its camera and its flex connectors are under a steel midframe held by four screws.
# The format has no flex cables yet: a flex connector is a part of its own, unplugged and carried
# to the flex bin. The back glass is modelled in plastic (the sim has no glass but a platter's).
egrap_device_model: 1
name: glassback_6
title: 6-inch glass-back smartphone, back up (simulated layout)
pack: phone_6
size: [0.15, 0.072, 0.009]

screw_variants:
  ph000_midframe: {drive: phillips_ph000, head_diameter: 0.0040, head_height: 0.0006, shank_length: 0.0030,
                   thread_pitch: 0.00035, capture_tolerance: 0.0005, description: "M1.6 x 3 wafer head, midframe"}
  ph000_board: {drive: phillips_ph000, head_diameter: 0.0040, head_height: 0.0006, shank_length: 0.0025,
                thread_pitch: 0.00035, capture_tolerance: 0.0005, description: "M1.6 x 2.5 wafer head, mainboard"}

parts:
  frame:
    label: frame
    description: The aluminium frame with the display glued in its floor; it sits in the holder.
    shape: tray
    material: aluminium
    center: [0.0, 0.0, 0.004]
    size: [0.15, 0.072, 0.008]
    wall: 0.003
    floor: [0.0, 0.003]
    suction: [{face: top, center: [0.0, 0.0], size: [0.13, 0.06]}, {face: bottom, center: [0.0, 0.0], size: [0.12, 0.05]}]
  back_glass:
    label: back_glass
    description: Glued onto the frame's rim all round.
    host: frame
    shape: box
    material: plastic
    center: [0.0, 0.0, 0.0085]
    size: [0.144, 0.064, 0.001]
    suction: [{face: top, center: [0.0, 0.0], size: [0.12, 0.05]}]
    adhesive: {strength_n: 25, softens_at_c: 80, soft_for_s: 60, heat_s: 20}
  sim_tray:
    label: sim_tray
    description: In its slot in the frame's +y side, its head flush with the rim beside the glass.
    host: frame
    shape: box
    material: stainless_steel
    center: [0.02, 0.034, 0.0063]
    size: [0.018, 0.004, 0.0046]
  midframe:
    label: midframe
    description: Steel shield plate over the mainboard, its camera and its connectors.
    host: frame
    shape: box
    material: steel
    center: [0.046, 0.0, 0.0071]
    size: [0.05, 0.062, 0.0006]
    suction: [{face: top, center: [0.0, 0.0], size: [0.03, 0.03]}]
  midframe_screw_1: {label: midframe_screw, host: midframe, variant: ph000_midframe, at: [0.025, -0.027]}
  midframe_screw_2: {label: midframe_screw, host: midframe, variant: ph000_midframe, at: [0.067, -0.027]}
  midframe_screw_3: {label: midframe_screw, host: midframe, variant: ph000_midframe, at: [0.067, 0.027]}
  midframe_screw_4: {label: midframe_screw, host: midframe, variant: ph000_midframe, at: [0.025, 0.027]}
  battery:
    label: battery
    description: Lithium-ion pouch cell on two stretch-release pull tabs.
    host: frame
    shape: box
    material: plastic
    center: [-0.022, 0.0, 0.0047]
    size: [0.074, 0.058, 0.0034]
    suction: [{face: top, center: [0.0, 0.0], size: [0.05, 0.04]}]
    adhesive: {strength_n: 30, softens_at_c: 70, soft_for_s: 60, pull_tabs: true}
  battery_connector:
    label: battery_connector
    description: The battery flex's press-fit connector at the mainboard's edge.
    host: battery
    shape: box
    material: plastic
    center: [0.0185, -0.016, 0.0056]
    size: [0.007, 0.008, 0.0016]
    connector: {kind: board_to_board, mates_with: mainboard}
  mainboard:
    label: mainboard
    host: frame
    shape: box
    material: fr4
    center: [0.046, 0.0, 0.0039]
    size: [0.048, 0.062, 0.0012]
    suction: [{face: top, center: [0.0, 0.0], size: [0.02, 0.02]}]
  display_connector:
    label: display_connector
    description: The display flex's press-fit connector on the mainboard.
    host: frame
    shape: box
    material: plastic
    center: [0.030, 0.018, 0.0052]
    size: [0.007, 0.008, 0.0014]
    connector: {kind: board_to_board, mates_with: mainboard}
  camera_module:
    label: camera_module
    host: mainboard
    shape: box
    material: aluminium
    center: [0.058, 0.016, 0.0055]
    size: [0.02, 0.02, 0.002]
    suction: [{face: top, center: [0.0, 0.0], size: [0.02, 0.02]}]
  board_screw_1: {label: board_screw, host: mainboard, variant: ph000_board, at: [0.026, -0.026]}
  board_screw_2: {label: board_screw, host: mainboard, variant: ph000_board, at: [0.066, -0.026]}
