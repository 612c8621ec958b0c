# yaml-language-server: $schema=../../schema/device-model.schema.json
#
# Simulator ground truth for a Seagate 3.5-inch drive: geometry the sim builds,
# never what the engine plans from (the engine learns the device by perception).
# Device frame: origin at the centre of the bottom face, x along the length,
# y across, z up with the lid side up. Metres.
egrap_device_model: 1
name: seagate
title: Seagate 3.5-inch HDD (simulated layout)
pack: hdd_3_5
size: [0.147, 0.1016, 0.0261]

screw_variants:
  t8_lid: {drive: torx_t8, head_diameter: 0.0055, head_height: 0.0012, shank_length: 0.0045,
           thread_pitch: 0.00045, capture_tolerance: 0.0005, description: "M2.5 pan head, lid"}
  t8_clamp: {drive: torx_t8, head_diameter: 0.0045, head_height: 0.0010, shank_length: 0.0030,
             thread_pitch: 0.00035, capture_tolerance: 0.00045, description: "M2 low head, platter clamp"}
  t8_pivot: {drive: torx_t8, head_diameter: 0.0060, head_height: 0.0014, shank_length: 0.0060,
             thread_pitch: 0.0005, capture_tolerance: 0.00055, description: "M3 pan head, pivot and magnet"}
  t8_pcb: {drive: torx_t8, head_diameter: 0.0050, head_height: 0.0010, shank_length: 0.0035,
           thread_pitch: 0.00045, capture_tolerance: 0.0005, description: "M2.5 wafer head, board"}

parts:
  case:
    label: case
    shape: tray
    material: aluminium
    center: [0.0, 0.0, 0.01265]
    size: [0.147, 0.1016, 0.0253]
    wall: 0.0025
    floor: [0.0030, 0.0060]
    hub: {at: [-0.0220, 0.0], diameter: 0.025, top: 0.0130}
    suction:
      - {face: top, center: [0.0, 0.0], size: [0.13, 0.085]}
      - {face: bottom, center: [0.0, 0.0], size: [0.13, 0.085]}
  lid:
    label: lid
    host: case
    shape: box
    material: stainless_steel
    center: [0.0, 0.0, 0.0257]
    size: [0.147, 0.1016, 0.0008]
    suction: [{face: top, center: [0.0, 0.0], size: [0.10, 0.06]}]
  lid_screw_1: {label: screw, host: lid, variant: t8_lid, at: [-0.0690, -0.0470]}
  lid_screw_2: {label: screw, host: lid, variant: t8_lid, at: [0.0690, -0.0470]}
  lid_screw_3: {label: screw, host: lid, variant: t8_lid, at: [0.0690, 0.0470]}
  lid_screw_4: {label: screw, host: lid, variant: t8_lid, at: [-0.0690, 0.0470]}
  lid_screw_5: {label: screw, host: lid, variant: t8_pivot, at: [-0.0220, 0.0000]}
  lid_screw_6: {label: screw, host: lid, variant: t8_pivot, at: [0.0315, 0.0250]}
  lid_screw_7: {label: screw, host: lid, variant: t8_lid, at: [0.0000, 0.0440]}
  platter:
    label: platter
    host: case
    shape: disc
    material: platter_glass
    center: [-0.0220, 0.0, 0.01365]
    size: [0.095, 0.095, 0.0013]
    suction: [{face: top, center: [0.0, 0.0], size: [0.05, 0.05]}]
  platter_holder:
    label: platter_holder
    description: Clamp ring over the spindle; sits on the platter.
    host: platter
    shape: disc
    material: stainless_steel
    center: [-0.0220, 0.0, 0.01505]
    size: [0.032, 0.032, 0.0015]
    suction: [{face: top, center: [0.0, 0.0], size: [0.018, 0.018]}]
  holder_screw_1: {label: platter_holder_screw, host: platter_holder, variant: t8_clamp, at: [-0.0110, 0.0000]}
  holder_screw_2: {label: platter_holder_screw, host: platter_holder, variant: t8_clamp, at: [-0.0142, 0.0078]}
  holder_screw_3: {label: platter_holder_screw, host: platter_holder, variant: t8_clamp, at: [-0.0220, 0.0110]}
  holder_screw_4: {label: platter_holder_screw, host: platter_holder, variant: t8_clamp, at: [-0.0298, 0.0078]}
  holder_screw_5: {label: platter_holder_screw, host: platter_holder, variant: t8_clamp, at: [-0.0330, 0.0000]}
  holder_screw_6: {label: platter_holder_screw, host: platter_holder, variant: t8_clamp, at: [-0.0298, -0.0078]}
  holder_screw_7: {label: platter_holder_screw, host: platter_holder, variant: t8_clamp, at: [-0.0220, -0.0110]}
  holder_screw_8: {label: platter_holder_screw, host: platter_holder, variant: t8_clamp, at: [-0.0142, -0.0078]}
  actuator:
    label: actuator
    description: Head-stack assembly with its voice-coil magnet.
    host: case
    shape: box
    material: aluminium
    center: [0.0480, 0.0175, 0.0130]
    size: [0.042, 0.045, 0.010]
    suction: [{face: top, center: [0.0, 0.0], size: [0.03, 0.03]}]
  actuator_screw_1: {label: actuator_screw, host: actuator, variant: t8_pivot, at: [0.0310, 0.0000]}
  actuator_screw_2: {label: actuator_screw, host: actuator, variant: t8_pivot, at: [0.0310, 0.0120]}
  actuator_screw_3: {label: actuator_screw, host: actuator, variant: t8_pivot, at: [0.0310, 0.0240]}
  actuator_screw_4: {label: actuator_screw, host: actuator, variant: t8_pivot, at: [0.0310, 0.0360]}
  pcb:
    label: pcb
    host: case
    shape: box
    material: fr4
    center: [0.0080, -0.0040, 0.0022]
    size: [0.100, 0.070, 0.0016]
    suction: [{face: bottom, center: [0.0, 0.0], size: [0.05, 0.04]}]
  case_bottom_screw_1: {label: case_bottom_screw, host: pcb, variant: t8_pcb, at: [-0.0330, -0.0330]}
  case_bottom_screw_2: {label: case_bottom_screw, host: pcb, variant: t8_pcb, at: [0.0500, -0.0330]}
  case_bottom_screw_3: {label: case_bottom_screw, host: pcb, variant: t8_pcb, at: [0.0500, 0.0240]}
  case_bottom_screw_4: {label: case_bottom_screw, host: pcb, variant: t8_pcb, at: [-0.0330, 0.0240]}
  case_bottom_screw_5: {label: case_bottom_screw, host: pcb, variant: t8_pcb, at: [0.0050, 0.0200]}
