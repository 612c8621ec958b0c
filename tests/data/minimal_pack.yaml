# yaml-language-server: $schema=../../device_packs/schema/pack.schema.json
egrap_pack: 1
name: remote
title: TV remote control
categories:
  fastener: Holds a part.
  cover: Blocks access.
  board: Circuit board.
bins:
  screws: Screws.
  plastics: Shells and covers.
  boards: Boards.
layers:
  - {name: top, side: front}
labels:
  screw:
    category: fastener
    priority: 1
    layer: top
    actions: [unscrew, drop_screw]
  shell:
    category: cover
    priority: 2
    layer: top
    actions: [take, drop_shell]
  board:
    category: board
    priority: 3
    layer: top
    actions: [take, drop_board]
rules:
  - name: screws_hold_shell
    kind: precedence
    before: {label: screw}
    after: {label: shell}
    relation: {type: within_footprint, margin: 0.002}
  - name: shell_covers_board
    kind: access
    before: {category: cover}
    after: {category: board}
    relation: {type: covers}
tie_breaks: [priority, short_move]
templates:
  unscrew:
    capability: screwdriver
    steps:
      - {primitive: approach, offset: [0, 0, 0.02]}
      - {primitive: seat, depth: 0.001}
      - {primitive: rotate, direction: loosen, duration: 3}
      - {primitive: retract, offset: [0, 0, 0.02]}
    retry: {tries: 2, on: [failed_engagement], offsets: [[0.0005, 0, 0]]}
  drop_screw:
    capability: screwdriver
    steps:
      - {primitive: place, bin: screws}
      - {primitive: release}
  take:
    capability: vacuum
    steps:
      - {primitive: approach, offset: [0, 0, 0.03]}
      - {primitive: pick}
      - {primitive: lift, height: 0.03, max_resistance: 10}
  drop_shell:
    capability: vacuum
    steps:
      - {primitive: place, bin: plastics}
      - {primitive: release}
  drop_board:
    capability: vacuum
    steps:
      - {primitive: place, bin: boards}
      - {primitive: release}
