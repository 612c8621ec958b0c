# yaml-language-server: $schema=../schema/pack.schema.json
#
# The paper's HDD knowledge as data: one pack for every 3.5-inch drive
# (Samsung, Seagate and Western Digital alike). Nothing here is brand-specific;
# only the geometry the detector reports differs between drives.
# Units: metres, seconds, newtons, newton-metres, degrees.
egrap_pack: 2
name: hdd_3_5
title: 3.5-inch hard disk drive
description: >-
  Three layers: L1 the lid and its screws, L2 the internals revealed under the
  lid, L3 the case bottom side (PCB and case) after the drive is turned over.

categories:
  fastener: Screws; each holds the part it sits on.
  cover: Closes the device and blocks access to everything below it.
  component: Internal functional parts (platter holder, platter, actuator).
  board: Printed circuit boards.
  chassis: The structural frame, removed last.

bins:
  screws: Torx T8 screws from every layer.
  covers: Lids.
  components: Platters, holders and actuators.
  boards: PCBs.
  chassis: Empty cases.

layers:
  - {name: L1, title: lid, side: top}
  - {name: L2, title: internals, side: top}
  - {name: L3, title: case bottom side, side: bottom}

reorientations:
  - {from: top, to: bottom, template: flip_over}

# priority 1 goes first: fasteners, then the lid, then internals, then the
# case-bottom parts (the paper's class priority).
labels:
  screw:
    description: Lid screw (seven on the drives in the paper).
    category: fastener
    priority: 1
    layer: L1
    expected_count: {by_device: {samsung: 7, seagate: 7, western_digital: 7}}
    actions: [unscrew, drop_screw]
  lid:
    category: cover
    priority: 2
    layer: L1
    expected_count: 1
    actions: [lift_cover, drop_cover]
  platter_holder_screw:
    category: fastener
    priority: 1
    layer: L2
    expected_count: {by_device: {samsung: 6, seagate: 8, western_digital: 6}}
    actions: [unscrew, drop_screw]
  actuator_screw:
    description: Actuator pivot and magnet screws; the drive is held while they are loosened.
    category: fastener
    priority: 1
    layer: L2
    expected_count: {by_device: {samsung: 6, seagate: 4, western_digital: 6}}
    actions: [unscrew_held, drop_screw]
  platter_holder:
    category: component
    priority: 3
    layer: L2
    expected_count: 1
    actions: [remove_component, drop_component]
  platter:
    category: component
    priority: 3
    layer: L2
    expected_count: {min: 1, max: 5}
    actions: [remove_component, drop_component]
  actuator:
    category: component
    priority: 3
    layer: L2
    expected_count: 1
    actions: [remove_component, drop_component]
  case_bottom_screw:
    category: fastener
    priority: 1
    layer: L3
    expected_count: {by_device: {samsung: 5, seagate: 5, western_digital: 5}}
    actions: [unscrew, drop_screw]
  pcb:
    category: board
    priority: 4
    layer: L3
    expected_count: 1
    actions: [remove_component, drop_board]
  case:
    category: chassis
    priority: 5
    layer: L3
    expected_count: 1
    actions: [remove_component, drop_chassis]

rules:
  - name: lid_screws_hold_lid
    kind: precedence
    description: L1 - the lid comes off only after every screw on it is out.
    before: {label: screw}
    after: {label: lid}
    relation: {type: within_footprint, margin: 0.003}
  - name: lid_blocks_internals
    kind: access
    description: L2 - the lid blocks access to every internal part.
    before: {label: lid}
    after: {layer: L2}
    relation: {type: all}
  - name: holder_screws_hold_holder
    kind: precedence
    before: {label: platter_holder_screw}
    after: {label: platter_holder}
    relation: {type: within_footprint, margin: 0.003}
  - name: holder_screws_hold_platter
    kind: precedence
    description: >-
      L2 - the holder's screws go through the clamp into the spindle, inside the platter: it comes
      out after them, holder or no holder (with the holder not seen they would gate nothing, and
      the platter could be pulled with them in it).
    before: {label: platter_holder_screw}
    after: {label: platter}
    relation: {type: within_footprint, margin: 0.003}
  - name: holder_clamps_platter
    kind: precedence
    before: {label: platter_holder}
    after: {label: platter}
    relation: {type: covers, min_overlap: 0.05}
  - name: upper_platter_first
    kind: precedence
    description: >-
      L2 - platters are stacked on the spindle: one lying on another (above it, overlapping it)
      comes off first, so the lower one is never pulled out from under it.
    before: {label: platter}
    after: {label: platter}
    relation: {type: covers, min_overlap: 0.5, min_height: 0.001}
  - name: actuator_screws_hold_actuator
    kind: precedence
    before: {label: actuator_screw}
    after: {label: actuator}
    relation: {type: nearest, max_distance: 0.08}
  - name: case_bottom_screws_hold_pcb
    kind: precedence
    description: L3 - the PCB comes off after the case-bottom screws.
    before: {label: case_bottom_screw}
    after: {label: pcb}
    relation: {type: within_footprint, margin: 0.003}
  - name: case_bottom_screws_hold_case
    kind: precedence
    description: >-
      L3 - the case-bottom screws thread into the case: it comes off after them, board or no board
      (with no board to hold, they would gate nothing, and the case could go first with them in it).
    before: {label: case_bottom_screw}
    after: {label: case}
    relation: {type: within_footprint, margin: 0.003}
  - name: pcb_before_case
    kind: access
    before: {label: pcb}
    after: {label: case}
    relation: {type: all}

tie_breaks: [priority, short_move]

templates:
  unscrew:
    description: >-
      Coarse approach from the RGB-D pose, fine alignment on the micro-camera,
      guarded seat that confirms engagement, loosen, retract with the screw
      captured at the bit. A failed engagement is retried with the next offset.
    capability: screwdriver
    steps:
      - {primitive: approach, offset: [0, 0, 0.02], speed: 0.10}
      - {primitive: align, camera: micro_camera, tolerance: 0.0003, trust_within: 0.0012, max_iterations: 6,
         dwell: 0.4}
      - primitive: seat
        depth: 0.0015
        force: 6.0
        speed: 0.005
        engagement_check: {max_travel: 0.003, min_force: 2.0}
      - {primitive: rotate, direction: loosen, duration: 6.0, torque: 0.35}
      - {primitive: retract, offset: [0, 0, 0.03], speed: 0.05}
    retry:
      tries: 4
      on: [failed_engagement, slip]
      offsets:
        - [0.0004, 0, 0]
        - [-0.0004, 0, 0]
        - [0, 0.0004, 0]
  unscrew_held:
    extends: unscrew
    description: Unscrew while the manipulation arm holds the drive (hold-operate).
    hold: {capability: vacuum, offset: [0.04, 0, 0.0]}
  drop_screw:
    capability: screwdriver
    steps:
      - {primitive: place, bin: screws, speed: 0.25}
      - {primitive: release, dwell: 0.5}
  lift_cover:
    description: Guarded lift; stops if a screw still holds the lid.
    capability: vacuum
    steps:
      - {primitive: approach, offset: [0, 0, 0.05], speed: 0.15}
      - {primitive: pick, offset: [0, 0, 0], vacuum: 40, dwell: 0.5}
      - {primitive: lift, height: 0.04, speed: 0.02, max_resistance: 15}
    retry: {tries: 3, on: [lost_suction], offsets: [[0, 0, 0], [0.01, 0, 0]]}
  drop_cover:
    capability: vacuum
    steps:
      - {primitive: place, bin: covers, speed: 0.25}
      - {primitive: release, dwell: 0.5}
  remove_component:
    description: Guarded pick and lift of a freed part.
    capability: vacuum
    steps:
      - {primitive: approach, offset: [0, 0, 0.05], speed: 0.15}
      - {primitive: pick, offset: [0, 0, 0], vacuum: 40, dwell: 0.5}
      - {primitive: lift, height: 0.05, speed: 0.02, max_resistance: 20}
    retry: {tries: 3, on: [lost_suction, slip], offsets: [[0, 0, 0], [0, 0, 0]]}
  drop_component:
    capability: vacuum
    steps:
      - {primitive: place, bin: components, speed: 0.25}
      - {primitive: release, dwell: 0.5}
  drop_board:
    capability: vacuum
    steps:
      - {primitive: place, bin: boards, speed: 0.25}
      - {primitive: release, dwell: 0.5}
  drop_chassis:
    capability: vacuum
    steps:
      - {primitive: place, bin: chassis, speed: 0.25}
      - {primitive: release, dwell: 0.5}
  flip_over:
    description: Turn the drive over on its holder to expose the case bottom side.
    capability: vacuum
    steps:
      - {primitive: approach, offset: [0, 0, 0.05], speed: 0.15}
      - {primitive: pick, offset: [0, 0, 0], vacuum: 50, dwell: 0.5}
      - {primitive: lift, height: 0.08, speed: 0.05, max_resistance: 40}
      - {primitive: flip, axis: x, angle: 180, speed: 0.2}
      - {primitive: place, offset: [0, 0, 0], speed: 0.05}
      - {primitive: release, dwell: 0.5}
    retry: {tries: 3, on: [lost_suction, slip], offsets: [[0, 0, 0], [0, 0, 0]]}
