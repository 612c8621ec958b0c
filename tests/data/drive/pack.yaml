# yaml-language-server: $schema=../../../device_packs/schema/pack.schema.json
#
# The engine tests' drive: a test-owned pack modelled on the shipped hdd_3_5 pack, so a pack author
# who edits device_packs/hdd_3_5 breaks no engine test. Tests state the numbers they rely on; the
# ones they use most are listed here (units: metres, seconds, newtons, degrees).
#
#   rules     screws_hold_lid / holder_screws_hold_holder / case_bottom_screws_hold_pcb:
#               within_footprint, margin 0.002 (2 mm)
#             holder_clamps_platter: covers, min_overlap 0.1 (10 % of the smaller area)
#             actuator_screws_hold_actuator: nearest, max_distance 0.05
#             lid_blocks_internals: all, lid -> every part of layer L2
#             pcb_before_case (all) and pcb_lies_on_case (covers): two rules on one pair
#   unscrew   approach +25 mm, align (dwell 0.2 s, 4 iterations), seat 2 mm, rotate 5 s,
#             retract +30 mm; retry offsets +0.5 mm x, -0.5 mm x, +0.5 mm y
#   unscrew_held   the same, with a vacuum hold 50 mm along +x of the screw
#   flip_over top -> bottom, no retry
egrap_pack: 1
name: test_drive
title: Test drive (a three-layer device for the engine tests)

categories:
  fastener: Screws; each holds the part it sits on.
  cover: Closes the device and blocks access to everything below it.
  component: Internal parts.
  board: Circuit boards.
  chassis: The frame, removed last.

bins:
  screws: Screws.
  covers: Lids.
  components: Internal parts.
  boards: Boards.
  chassis: Empty cases.

layers:
  - {name: L1, title: lid, side: top}
  - {name: L2, title: internals, side: top}
  - {name: L3, title: bottom, side: bottom}

reorientations:
  - {from: top, to: bottom, template: flip_over}

labels:
  screw: {category: fastener, priority: 1, layer: L1, actions: [unscrew, drop_screw]}
  lid: {category: cover, priority: 2, layer: L1, actions: [lift_cover, drop_cover]}
  platter_holder_screw: {category: fastener, priority: 1, layer: L2, actions: [unscrew, drop_screw]}
  actuator_screw: {category: fastener, priority: 1, layer: L2, actions: [unscrew_held, drop_screw]}
  platter_holder: {category: component, priority: 3, layer: L2, actions: [remove_component, drop_component]}
  platter: {category: component, priority: 3, layer: L2, actions: [remove_component, drop_component]}
  actuator: {category: component, priority: 3, layer: L2, actions: [remove_component, drop_component]}
  case_bottom_screw: {category: fastener, priority: 1, layer: L3, actions: [unscrew, drop_screw]}
  pcb: {category: board, priority: 4, layer: L3, actions: [remove_component, drop_board]}
  case: {category: chassis, priority: 5, layer: L3, actions: [remove_component, drop_chassis]}

rules:
  - name: lid_screws_hold_lid
    kind: precedence
    before: {label: screw}
    after: {label: lid}
    relation: {type: within_footprint, margin: 0.002}
  - name: lid_blocks_internals
    kind: access
    before: {label: lid}
    after: {layer: L2}
    relation: {type: all}
  - name: holder_screws_hold_holder
    kind: precedence
    before: {label: platter_holder_screw}
    after: {label: platter_holder}
    relation: {type: within_footprint, margin: 0.002}
  - name: holder_clamps_platter
    kind: precedence
    before: {label: platter_holder}
    after: {label: platter}
    relation: {type: covers, min_overlap: 0.1}
  - name: actuator_screws_hold_actuator
    kind: precedence
    before: {label: actuator_screw}
    after: {label: actuator}
    relation: {type: nearest, max_distance: 0.05}
  - name: case_bottom_screws_hold_pcb
    kind: precedence
    before: {label: case_bottom_screw}
    after: {label: pcb}
    relation: {type: within_footprint, margin: 0.002}
  - name: pcb_before_case
    kind: access
    before: {label: pcb}
    after: {label: case}
    relation: {type: all}
  - name: pcb_lies_on_case
    kind: precedence
    before: {label: pcb}
    after: {label: case}
    relation: {type: covers}

tie_breaks: [priority, short_move]

templates:
  unscrew:
    capability: screwdriver
    steps:
      - {primitive: approach, offset: [0, 0, 0.025], speed: 0.10}
      - {primitive: align, camera: micro_camera, tolerance: 0.0003, max_iterations: 4, dwell: 0.2}
      - {primitive: seat, depth: 0.002, force: 6.0, speed: 0.005}
      - {primitive: rotate, direction: loosen, duration: 5.0, torque: 0.35}
      - {primitive: retract, offset: [0, 0, 0.03], speed: 0.05}
    retry:
      tries: 4
      on: [failed_engagement, slip]
      offsets: [[0.0005, 0, 0], [-0.0005, 0, 0], [0, 0.0005, 0]]
  unscrew_held:
    extends: unscrew
    hold: {capability: vacuum, offset: [0.05, 0, 0.0]}
  drop_screw:
    capability: screwdriver
    steps:
      - {primitive: place, bin: screws, speed: 0.25}
      - {primitive: release, dwell: 0.5}
  lift_cover:
    capability: vacuum
    steps:
      - {primitive: approach, offset: [0, 0, 0.05], speed: 0.15}
      - {primitive: pick, offset: [0, 0, 0], vacuum: 40, dwell: 0.5}
      - {primitive: lift, height: 0.04, speed: 0.02, max_resistance: 15}
    retry: {tries: 2, on: [lost_suction], offsets: [[0.01, 0, 0]]}
  drop_cover:
    capability: vacuum
    steps:
      - {primitive: place, bin: covers, speed: 0.25}
      - {primitive: release, dwell: 0.5}
  remove_component:
    capability: vacuum
    steps:
      - {primitive: approach, offset: [0, 0, 0.05], speed: 0.15}
      - {primitive: pick, offset: [0, 0, 0], vacuum: 40, dwell: 0.5}
      - {primitive: lift, height: 0.05, speed: 0.02, max_resistance: 20}
    retry: {tries: 2, on: [lost_suction, slip], offsets: [[0.005, 0, 0]]}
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
    capability: vacuum
    steps:
      - {primitive: approach, offset: [0, 0, 0.05], speed: 0.15}
      - {primitive: pick, offset: [0, 0, 0], vacuum: 50, dwell: 0.5}
      - {primitive: lift, height: 0.08, speed: 0.05, max_resistance: 40}
      - {primitive: flip, axis: x, angle: 180, speed: 0.2}
      - {primitive: place, offset: [0, 0, 0], speed: 0.05}
      - {primitive: release, dwell: 0.5}
