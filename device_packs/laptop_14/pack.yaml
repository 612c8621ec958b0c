# yaml-language-server: $schema=../schema/pack.schema.json
#
# A 14-inch laptop, opened from its underside: the base cover's screws and snap
# fits, then the internals (battery first, disconnected before anything else),
# then, turned over, the keyboard, its controller board and the empty chassis.
# Nothing here is a model's coordinates: the geometry comes from the detector.
# Units: metres, seconds, newtons, newton-metres, degrees.
egrap_pack: 2
name: laptop_14
title: 14-inch laptop
description: >-
  Three layers: L1 the base cover and its screws (underside up), L2 the
  internals under it, L3 the keyboard side after the laptop is turned over.
  Uses pack format 2: pry, grasp, pull and tool changes, step orientations,
  an order inside one label, a safety rule, a selector with 'except', expected
  counts and detector class names.

categories:
  fastener: Screws; each holds the part it sits on.
  connector: Cable and board connectors, unplugged by pulling.
  cover: Covers held by screws and snap fits.
  battery: The battery pack; disconnected before any tool touches a board.
  component: Drives, fans and heat sinks.
  board: Printed circuit boards.
  chassis: The empty frame, removed last.

bins:
  screws: Screws of every size.
  covers: Base covers and keyboards.
  batteries: Lithium-ion packs, kept apart for safe handling.
  components: Drives, fans, heat sinks.
  boards: Circuit boards.
  chassis: Empty frames.

layers:
  - {name: L1, title: base cover, side: bottom}
  - {name: L2, title: internals, side: bottom}
  - {name: L3, title: keyboard side, side: top}

# The cell a run takes when no --cell is given.
cell: laptop_cell

reorientations:
  - {from: bottom, to: top, template: turn_over}

# A detector trained on these class names plugs in unchanged.
detector_classes:
  Bottom_Cover_Screw: bottom_cover_screw
  HeatSink_Screw: heatsink_screw
  M2_SSD: ssd

labels:
  bottom_cover_screw:
    category: fastener
    priority: 1
    layer: L1
    expected_count: 8
    actions: [unscrew_ph0, drop_screw]
  bottom_cover:
    category: cover
    priority: 2
    layer: L1
    actions: [pry_cover, take_cover, drop_cover]
  battery_connector:
    description: The battery's plug on the mainboard; unplugged, it stays on the battery's cable.
    category: connector
    priority: 1
    layer: L2
    actions: [unplug]
  battery_screw:
    category: fastener
    priority: 1
    layer: L2
    expected_count: 2
    actions: [unscrew_ph0, drop_screw]
  battery:
    category: battery
    priority: 3
    layer: L2
    actions: [take_part, drop_battery]
  ssd_screw:
    category: fastener
    priority: 1
    layer: L2
    expected_count: 1
    actions: [unscrew_ph0, drop_screw]
  ssd:
    description: M.2 drive, slid out of its slot along the drive's -x.
    category: component
    priority: 3
    layer: L2
    actions: [slide_out, drop_component]
  fan_connector:
    category: connector
    priority: 1
    layer: L2
    actions: [unplug]
  fan_screw:
    category: fastener
    priority: 1
    layer: L2
    expected_count: 3
    actions: [unscrew_ph0, drop_screw]
  fan:
    category: component
    priority: 3
    layer: L2
    default_extent: [0.05, 0.05]
    actions: [take_part, drop_component]
  heatsink_screw:
    description: >-
      Captive heat-sink screws, numbered 1-4 on the heat sink, loosened in that (star) order;
      they stay in the heat sink and leave with it.
    category: fastener
    priority: 1
    layer: L2
    expected_count: 4
    actions: [unscrew_ph0]
  heatsink:
    category: component
    priority: 3
    layer: L2
    default_extent: [0.06, 0.04]
    actions: [take_part, drop_component]
  board_screw:
    description: Mainboard screws (Torx T5), loosened in a star pattern.
    category: fastener
    priority: 2
    layer: L2
    expected_count: 4
    actions: [unscrew_t5, drop_screw]
  mainboard:
    category: board
    priority: 4
    layer: L2
    actions: [take_part, drop_board]
  keyboard:
    description: Keyboard held by snap fits along its front edge.
    category: cover
    priority: 2
    layer: L3
    actions: [pry_keyboard, take_cover, drop_cover]
  keyboard_board:
    category: board
    priority: 4
    layer: L3
    actions: [take_part, drop_board]
  chassis:
    category: chassis
    priority: 5
    layer: L3
    actions: [take_part, drop_chassis]

rules:
  - name: cover_screws_hold_cover
    kind: precedence
    before: {label: bottom_cover_screw}
    after: {label: bottom_cover}
    relation: {type: within_footprint, margin: 0.003}
  - name: cover_blocks_internals
    kind: access
    before: {label: bottom_cover}
    after: {layer: L2}
    relation: {type: all}
  - name: battery_connector_first
    kind: access
    description: Nothing inside is touched while the battery is connected.
    before: {label: battery_connector}
    after: {layer: L2, except: {label: battery_connector}}
    relation: {type: all}
  - name: battery_disconnected_before_boards
    kind: safety
    description: No action may start on a board, on either side, while the battery is connected.
    before: {label: battery_connector}
    after: {category: board}
    relation: {type: all}
  - name: battery_screws_hold_battery
    kind: precedence
    before: {label: battery_screw}
    after: {label: battery}
    relation: {type: within_footprint, margin: 0.003}
  - name: ssd_screw_holds_ssd
    kind: precedence
    before: {label: ssd_screw}
    after: {label: ssd}
    relation: {type: nearest, max_distance: 0.06}
  - name: fan_unplugged_first
    kind: precedence
    before: {label: fan_connector}
    after: {label: fan}
    relation: {type: nearest, max_distance: 0.08}
  - name: fan_screws_hold_fan
    kind: precedence
    before: {label: fan_screw}
    after: {label: fan}
    relation: {type: within_footprint, margin: 0.003}
  - name: heatsink_screws_hold_heatsink
    kind: precedence
    before: {label: heatsink_screw}
    after: {label: heatsink}
    relation: {type: within_footprint, margin: 0.003}
  - name: heatsink_screws_in_their_order
    kind: precedence
    description: The numbers printed on the heat sink, so it is let go evenly.
    before: {label: heatsink_screw}
    after: {label: heatsink_screw}
    relation: {type: sequence, by: sequence}
  - name: coolers_cover_mainboard
    kind: access
    before: {label: [fan, heatsink]}
    after: {label: mainboard}
    relation: {type: covers}
  - name: board_screws_hold_mainboard
    kind: precedence
    before: {label: board_screw}
    after: {label: mainboard}
    relation: {type: within_footprint, margin: 0.003}
  - name: board_screws_in_a_star
    kind: precedence
    before: {label: board_screw}
    after: {label: board_screw}
    relation: {type: sequence, by: star}
  - name: keyboard_covers_its_board
    kind: access
    before: {label: keyboard}
    after: {label: keyboard_board}
    relation: {type: covers}
  - name: chassis_last
    kind: access
    before: {layer: L3, except: {label: chassis}}
    after: {label: chassis}
    relation: {type: all}

tie_breaks: [priority, critical_path, short_move]

templates:
  unscrew_ph0:
    description: Phillips PH0 screw; fine alignment on the micro-camera, guarded seat, loosen.
    capability: screwdriver
    tool: phillips_ph0
    steps:
      - {primitive: approach, offset: [0, 0, 0.015], speed: 0.15}
      - {primitive: align, camera: micro_camera, tolerance: 0.0003, max_iterations: 4}
      - primitive: seat
        depth: 0.001
        force: 4.0
        speed: 0.01
        engagement_check: {max_travel: 0.002, min_force: 1.5}
      - {primitive: rotate, direction: loosen, turns: 4, torque: 0.15}
      - {primitive: retract, offset: [0, 0, 0.02], speed: 0.1}
    retry:
      tries: 3
      on: [failed_engagement, slip]
      offsets: [[0.0003, 0, 0], [-0.0003, 0, 0]]
  unscrew_t5:
    extends: unscrew_ph0
    description: Torx T5 mainboard screw.
    tool: torx_t5
  drop_screw:
    capability: screwdriver
    steps:
      - {primitive: place, bin: screws, speed: 0.3}
      - {primitive: release, dwell: 0.3}
  pry_cover:
    description: Lever the snap fits open at the notch on the cover's +x edge, the tool tilted 30 degrees.
    capability: lever
    steps:
      - {primitive: approach, offset: [0.165, 0, 0.02], speed: 0.2, orientation: {pitch: 30}}
      - primitive: pry
        point: [0.165, 0, 0]
        angle: 20
        depth: 0.003
        force: 30
        release_check: {min_opening: 0.002}
      - {primitive: retract, offset: [0.165, 0, 0.03], speed: 0.2}
    retry: {tries: 2, on: [resistance_stop], offsets: [[0, 0.02, 0]]}
  pry_keyboard:
    extends: pry_cover
    description: Lever the keyboard's snap fits open along its front (-y) edge.
    steps:
      - {primitive: approach, offset: [0, -0.065, 0.02], speed: 0.2, orientation: {approach: [0, 0.5, -0.87]}}
      - primitive: pry
        point: [0, -0.065, 0]
        angle: 15
        depth: 0.002
        force: 20
        release_check: {min_opening: 0.002}
      - {primitive: retract, offset: [0, -0.065, 0.03], speed: 0.2}
  take_cover:
    capability: vacuum
    tool: suction_cup
    steps:
      - {primitive: approach, offset: [0, 0, 0.03], speed: 0.25}
      - {primitive: pick, vacuum: 40, dwell: 0.2}
      - {primitive: lift, height: 0.03, speed: 0.05, max_resistance: 15}
    retry: {tries: 2, on: [lost_suction], offsets: [[0.02, 0, 0]]}
  drop_cover:
    capability: vacuum
    steps:
      - {primitive: place, bin: covers, speed: 0.35}
      - {primitive: release, dwell: 0.2}
  unplug:
    description: Grip the plug and pull it off its socket along the part's -y.
    capability: gripper
    tool: parallel_gripper
    steps:
      - {primitive: approach, offset: [0, 0, 0.02], speed: 0.25, orientation: {approach: -z}}
      - {primitive: grasp, gripper: parallel, width: 0.012, force: 8}
      - {primitive: pull, axis: [0, -1, 0], travel: 0.008, force: 15, speed: 0.02}
      - {primitive: release}
      - {primitive: retract, offset: [0, -0.008, 0.03], speed: 0.25}
  take_part:
    capability: gripper
    tool: parallel_gripper
    steps:
      - {primitive: approach, offset: [0, 0, 0.03], speed: 0.25}
      - {primitive: grasp, gripper: parallel, width: 0.07, force: 20}
      - {primitive: lift, height: 0.03, speed: 0.05, max_resistance: 25}
    retry: {tries: 2, on: [slip], offsets: [[0.005, 0, 0]]}
  slide_out:
    extends: take_part
    description: Slide the drive out of its slot along its -x, then lift it.
    steps:
      - {primitive: approach, offset: [0.01, 0, 0.02], speed: 0.25, orientation: {yaw: 90}}
      - {primitive: grasp, gripper: parallel, width: 0.03, force: 10, offset: [0.01, 0, 0]}
      - {primitive: pull, axis: [-1, 0, 0], travel: 0.02, force: 12, speed: 0.03}
      - {primitive: lift, height: 0.02, speed: 0.05, max_resistance: 10}
  drop_battery:
    capability: gripper
    steps:
      - {primitive: place, bin: batteries, speed: 0.3}
      - {primitive: release}
  drop_component:
    capability: gripper
    steps:
      - {primitive: place, bin: components, speed: 0.35}
      - {primitive: release}
  drop_board:
    capability: gripper
    steps:
      - {primitive: place, bin: boards, speed: 0.35}
      - {primitive: release}
  drop_chassis:
    capability: gripper
    steps:
      - {primitive: place, bin: chassis, speed: 0.3}
      - {primitive: release}
  turn_over:
    description: Grip the laptop across its width, lift it, turn it about y and set it down keyboard up.
    capability: gripper
    tool: parallel_gripper
    steps:
      - {primitive: approach, offset: [0, 0, 0.04], speed: 0.25}
      - {primitive: grasp, gripper: parallel, width: 0.24, force: 40}
      - {primitive: lift, height: 0.08, speed: 0.08, max_resistance: 40}
      - {primitive: flip, axis: y, angle: 180, speed: 0.2}
      - {primitive: place, offset: [0, 0, 0], speed: 0.05}
      - {primitive: release}
