# yaml-language-server: $schema=../schema/pack.schema.json
#
# A 6-inch smartphone opened from its glass back: the SIM tray out of its edge, the back glass
# heated and cut free while its adhesive is soft, the midframe's screws and the midframe, then
# the battery unplugged and lifted off its pull tabs, the flex connectors, the camera, the
# mainboard and the empty frame. Nothing here is a model's coordinates: the geometry comes from
# the detector. Units: metres, seconds, newtons, degrees, °C.
egrap_pack: 3
name: phone_6
title: 6-inch glass-back smartphone
description: >-
  Four layers: back up, L1 the back glass and the SIM tray, L2 the midframe and its screws, L3
  the battery and the mainboard with its connectors and camera; turned over, L4 the frame with
  its display. Uses pack format 3: a
  heat and a cut within a time window, an active hold (the suction cup lifts the glass's edge),
  pull tabs, and hazards (nothing metal, no pry and no more than 30 N on the cell; nothing touches
  the board until the battery is unplugged).

categories:
  fastener: Screws; each holds the part it sits on.
  tray: The SIM tray, ejected from the frame's edge.
  cover: The back glass and the midframe.
  connector: Flex connectors pressed onto the mainboard.
  battery: The lithium cell; never pried, punctured or touched with metal.
  component: The camera module.
  board: The mainboard.
  chassis: The frame with the display, removed last.

bins:
  screws: Screws.
  small_parts: The SIM tray.
  glass: The back glass (sharp if cracked).
  flex: Flex connectors and cables.
  batteries: Lithium cells, kept apart for safe handling.
  components: Camera modules.
  boards: Circuit boards.
  chassis: Frames with their displays.

layers:
  - {name: L1, title: back glass and SIM tray, side: top}
  - {name: L2, title: midframe, side: top}
  - {name: L3, title: battery and board, side: top}
  - {name: L4, title: display side, side: bottom}

reorientations:
  - {from: top, to: bottom, template: turn_over}

# The cell a run takes when no --cell is given.
cell: phone_cell

labels:
  sim_tray:
    description: Pushed out of its slot by the eject pin, then taken by its head.
    category: tray
    priority: 1
    layer: L1
    expected_count: {min: 0, max: 1}
    actions: [eject_sim_tray, take_sim_tray, drop_small_part]
  back_glass:
    description: Glued to the frame's rim; heated, cut free while soft, its edge lifted, taken off.
    category: cover
    priority: 2
    layer: L1
    actions: [heat_back_glass, cut_back_glass, open_back_glass, take_cover, drop_glass]
  midframe_screw:
    category: fastener
    priority: 1
    layer: L2
    expected_count: 4
    actions: [unscrew_ph000, drop_screw]
  midframe:
    description: Steel shield plate over the mainboard.
    category: cover
    priority: 2
    layer: L2
    actions: [take_cover, drop_midframe]
  battery_connector:
    description: The battery flex's connector at the mainboard's edge; unplugged before anything touches the board.
    category: connector
    priority: 1
    layer: L3
    expected_count: 1
    actions: [unplug_flex, drop_flex]
  battery:
    description: A pouch cell on stretch-release pull tabs; the tabs are drawn out, then the cell is lifted.
    category: battery
    priority: 3
    layer: L3
    actions: [pull_battery_tabs, take_battery, drop_battery]
  display_connector:
    description: The display flex's connector on the mainboard.
    category: connector
    priority: 1
    layer: L3
    actions: [unplug_flex, drop_flex]
  camera_module:
    category: component
    priority: 3
    layer: L3
    default_extent: [0.02, 0.02]
    actions: [take_component, drop_component]
  board_screw:
    category: fastener
    priority: 1
    layer: L3
    expected_count: 2
    actions: [unscrew_ph000, drop_screw]
  mainboard:
    category: board
    priority: 4
    layer: L3
    actions: [take_component, drop_board]
  frame:
    description: The frame with the display glued in; turned display up once it is empty, then removed.
    category: chassis
    priority: 5
    layer: L4
    actions: [take_frame, drop_frame]

rules:
  - name: sim_tray_out_first
    kind: precedence
    description: The tray leaves its slot before the frame is flexed by the glass coming off.
    before: {label: sim_tray}
    after: {label: back_glass}
    relation: {type: all}
  - name: glass_covers_the_inside
    kind: access
    before: {label: back_glass}
    after: {layer: [L2, L3]}
    relation: {type: all}
  - name: midframe_screws_hold_midframe
    kind: precedence
    before: {label: midframe_screw}
    after: {label: midframe}
    relation: {type: within_footprint, margin: 0.003}
  - name: midframe_covers_the_board
    kind: access
    before: {label: midframe}
    after: {label: [display_connector, camera_module, board_screw, mainboard]}
    relation: {type: covers}
  - name: battery_unplugged_first
    kind: precedence
    description: The cell is unplugged before it is lifted.
    before: {label: battery_connector}
    after: {label: battery}
    relation: {type: all}
  - name: battery_disconnected_before_the_board
    kind: safety
    description: No action may start on the board while the battery is connected.
    before: {label: battery_connector}
    after: {category: board}
    relation: {type: all}
  - name: cell_out_before_the_frame
    kind: safety
    description: The frame is never carried off with the cell still in it, on either side.
    before: {label: battery}
    after: {label: frame}
    relation: {type: all}
  - name: flex_unplugged_before_the_board
    kind: precedence
    before: {label: [display_connector, camera_module]}
    after: {label: mainboard}
    relation: {type: all}
  - name: board_screws_hold_the_board
    kind: precedence
    before: {label: board_screw}
    after: {label: mainboard}
    relation: {type: within_footprint, margin: 0.003}

hazards:
  - name: cell_handled_gently
    description: A lithium cell bent, punctured or heated may burn; nothing metal goes near it.
    part: {label: battery}
    within: 0.005
    forbid: {primitives: [pry, cut, heat], tools: [phillips_ph000, eject_pin, heat_pad], max_force: 30}
  - name: board_dead_first
    description: Nothing touches the mainboard, or a part on it, while the battery is connected.
    part: {category: board}
    until: {label: battery_connector}
    forbid: {contact: true}

tie_breaks: [priority, critical_path, short_move]

templates:
  eject_sim_tray:
    description: The eject pin pressed 2 mm into the hole in the frame's side, beside the tray's head (a pull along -y, the way it presses).
    capability: screwdriver
    tool: eject_pin
    steps:
      - {primitive: approach, offset: [0.011, 0.012, 0.02], speed: 0.15}
      - {primitive: approach, offset: [0.011, 0.012, -0.002], speed: 0.05}
      - {primitive: approach, offset: [0.011, 0.007, -0.002], speed: 0.02}
      - {primitive: pull, axis: [0, -1, 0], travel: 0.002, force: 10, speed: 0.005, dwell: 0.5}
      - {primitive: retract, offset: [0.011, 0.012, 0.03], speed: 0.1}
  take_sim_tray:
    description: The tweezers close on the tray's head and draw it out.
    capability: gripper
    tool: tab_tweezers
    steps:
      - {primitive: approach, offset: [0, 0, 0.02], speed: 0.2}
      - {primitive: grasp, gripper: parallel, width: 0.004, force: 5}
      - {primitive: lift, height: 0.02, speed: 0.03, max_resistance: 5}
  drop_small_part:
    capability: gripper
    steps:
      - {primitive: place, bin: small_parts, speed: 0.3}
      - {primitive: release, dwell: 0.2}
  heat_back_glass:
    description: The heated pad on the glass until its adhesive softens (90 °C for 25 s).
    capability: heater
    tool: heat_pad
    steps:
      - {primitive: approach, offset: [0, 0, 0.02], speed: 0.2}
      - {primitive: heat, offset: [0, 0, 0.004], seconds: 25, temperature: 90}
      - {primitive: retract, offset: [0, 0, 0.03], speed: 0.2}
  cut_back_glass:
    description: The opening pick drawn along the long seam while the adhesive is soft.
    capability: lever
    tool: opening_pick
    within: {after: heat_back_glass, seconds: 40}
    steps:
      - {primitive: approach, offset: [-0.066, 0.027, 0.006], speed: 0.15}
      - {primitive: cut, axis: [1, 0, 0], length: 0.132, force: 20}
      - {primitive: retract, offset: [0.066, 0.027, 0.03], speed: 0.1}
  open_back_glass:
    description: >-
      The other arm's suction cup lifts the glass's -x edge 3 mm while the pick sweeps the short
      +x edge for the strands the long cut left.
    capability: lever
    tool: opening_pick
    hold:
      capability: vacuum
      offset: [-0.045, 0, 0]
      tool: suction_cup
      motion: {lift_edge_mm: 3, force_n: 15}
    steps:
      - {primitive: approach, offset: [0.066, -0.026, 0.008], speed: 0.15}
      - {primitive: cut, axis: [0, 1, 0], length: 0.052, force: 20}
      - {primitive: retract, offset: [0.066, 0.026, 0.03], speed: 0.1}
  take_cover:
    capability: vacuum
    tool: suction_cup
    steps:
      - {primitive: approach, offset: [0, 0, 0.03], speed: 0.2}
      - {primitive: pick, vacuum: 40, dwell: 0.3}
      - {primitive: lift, height: 0.03, speed: 0.03, max_resistance: 15}
    retry: {tries: 3, on: [lost_suction], offsets: [[0, 0, 0], [0.004, 0, 0]]}
  drop_glass:
    capability: vacuum
    steps:
      - {primitive: place, bin: glass, speed: 0.3}
      - {primitive: release, dwell: 0.3}
  drop_midframe:
    capability: vacuum
    steps:
      - {primitive: place, bin: components, speed: 0.3}
      - {primitive: release, dwell: 0.3}
  unscrew_ph000:
    description: Phillips PH000 screw; fine alignment on the micro-camera, guarded seat, loosen.
    capability: screwdriver
    tool: phillips_ph000
    steps:
      - {primitive: approach, offset: [0, 0, 0.015], speed: 0.15}
      - {primitive: align, camera: micro_camera, tolerance: 0.0003, max_iterations: 6, dwell: 0.4}
      - primitive: seat
        depth: 0.0008
        force: 2.5
        speed: 0.005
        engagement_check: {max_travel: 0.0015, min_force: 1.0}
      - {primitive: rotate, direction: loosen, duration: 4.0, torque: 0.05}
      - {primitive: retract, offset: [0, 0, 0.02], speed: 0.1}
    retry:
      tries: 4
      on: [failed_engagement, slip]
      offsets: [[0.0004, 0, 0], [-0.0004, 0, 0], [0, 0.0004, 0]]
  drop_screw:
    capability: screwdriver
    steps:
      - {primitive: place, bin: screws, speed: 0.3}
      - {primitive: release, dwell: 0.3}
  unplug_flex:
    description: The tweezers close on the connector and pull it straight up off its socket.
    capability: gripper
    tool: tab_tweezers
    steps:
      - {primitive: approach, offset: [0, 0, 0.02], speed: 0.2}
      - {primitive: grasp, gripper: parallel, width: 0.008, force: 4}
      - {primitive: pull, axis: [0, 0, 1], travel: 0.003, force: 8, speed: 0.01}
      - {primitive: lift, height: 0.02, speed: 0.05, max_resistance: 8}
  drop_flex:
    capability: gripper
    steps:
      - {primitive: place, bin: flex, speed: 0.3}
      - {primitive: release, dwell: 0.2}
  pull_battery_tabs:
    description: >-
      The tweezers take the two pull tabs at the cell's -x end and draw them out, low and back
      over the end, 30 mm at 20 N at most; the stretched adhesive lets go.
    capability: gripper
    tool: tab_tweezers
    steps:
      - {primitive: approach, offset: [-0.034, 0, 0.015], speed: 0.2}
      - {primitive: grasp, gripper: parallel, width: 0.01, force: 4, offset: [-0.034, 0, 0]}
      - {primitive: pull, axis: [-0.5, 0, 0.866], travel: 0.03, force: 20, speed: 0.01}
      - {primitive: release}
      - {primitive: retract, offset: [-0.045, 0, 0.04], speed: 0.2}
  take_battery:
    description: The suction cup lifts the freed cell gently.
    capability: vacuum
    tool: suction_cup
    steps:
      - {primitive: approach, offset: [0, 0, 0.03], speed: 0.2}
      - {primitive: pick, vacuum: 40, dwell: 0.3}
      - {primitive: lift, height: 0.03, speed: 0.02, max_resistance: 20}
    retry: {tries: 3, on: [lost_suction], offsets: [[0, 0, 0], [0.005, 0, 0]]}
  drop_battery:
    capability: vacuum
    steps:
      - {primitive: place, bin: batteries, speed: 0.25}
      - {primitive: release, dwell: 0.3}
  take_component:
    capability: vacuum
    tool: suction_cup
    steps:
      - {primitive: approach, offset: [0, 0, 0.03], speed: 0.2}
      - {primitive: pick, vacuum: 40, dwell: 0.3}
      - {primitive: lift, height: 0.03, speed: 0.03, max_resistance: 15}
    retry: {tries: 3, on: [lost_suction], offsets: [[0, 0, 0], [0.003, 0, 0]]}
  drop_component:
    capability: vacuum
    steps:
      - {primitive: place, bin: components, speed: 0.3}
      - {primitive: release, dwell: 0.3}
  drop_board:
    capability: vacuum
    steps:
      - {primitive: place, bin: boards, speed: 0.3}
      - {primitive: release, dwell: 0.3}
  turn_over:
    description: The cup on the empty frame's floor lifts it, turns it about x and sets it down display up.
    capability: vacuum
    tool: suction_cup
    steps:
      - {primitive: approach, offset: [0, 0, 0.03], speed: 0.2}
      - {primitive: pick, vacuum: 50, dwell: 0.3}
      - {primitive: lift, height: 0.06, speed: 0.05, max_resistance: 25}
      - {primitive: flip, axis: x, angle: 180, speed: 0.2}
      - {primitive: place, offset: [0, 0, 0], speed: 0.05}
      - {primitive: release, dwell: 0.3}
    retry: {tries: 3, on: [lost_suction], offsets: [[0, 0, 0], [0.005, 0, 0]]}
  take_frame:
    description: The cup on the display lifts the frame out of the holder.
    capability: vacuum
    tool: suction_cup
    steps:
      - {primitive: approach, offset: [0, 0, 0.03], speed: 0.2}
      - {primitive: pick, vacuum: 50, dwell: 0.3}
      - {primitive: lift, height: 0.04, speed: 0.03, max_resistance: 25}
    retry: {tries: 3, on: [lost_suction], offsets: [[0, 0, 0], [0.005, 0, 0]]}
  drop_frame:
    capability: vacuum
    steps:
      - {primitive: place, bin: chassis, speed: 0.3}
      - {primitive: release, dwell: 0.3}
