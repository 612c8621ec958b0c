# yaml-language-server: $schema=../../schema/scene.schema.json
egrap_scene: 1
pack: laptop_14
description: >-
  The internals once the base cover is off; the heat-sink screws carry the numbers printed beside them.
side: bottom
start: [0.0, -0.25, 0.20]
instances:
  - {id: battery_connector, label: battery_connector, position: [0.03, -0.05, 0.011]}
  - {id: battery_screw_1, label: battery_screw, position: [-0.14, -0.03, 0.014]}
  - {id: battery_screw_2, label: battery_screw, position: [0.0, -0.09, 0.014]}
  - {id: battery, label: battery, position: [-0.07, -0.06, 0.012], footprint: {extent: [0.16, 0.08]}}
  - {id: ssd_screw, label: ssd_screw, position: [-0.048, 0.05, 0.013]}
  - {id: ssd, label: ssd, position: [-0.09, 0.05, 0.011], footprint: {extent: [0.08, 0.022]}}
  - {id: fan_connector, label: fan_connector, position: [0.11, 0.085, 0.012]}
  - {id: fan_screw_1, label: fan_screw, position: [0.09, 0.03, 0.017]}
  - {id: fan_screw_2, label: fan_screw, position: [0.13, 0.03, 0.017]}
  - {id: fan_screw_3, label: fan_screw, position: [0.13, 0.07, 0.017]}
  - {id: fan, label: fan, position: [0.11, 0.05, 0.015], footprint: {extent: [0.05, 0.05]}}
  - {id: heatsink_screw_a, label: heatsink_screw, position: [0.025, 0.035, 0.016], sequence: 1}
  - {id: heatsink_screw_b, label: heatsink_screw, position: [0.075, 0.035, 0.016], sequence: 3}
  - {id: heatsink_screw_c, label: heatsink_screw, position: [0.075, 0.065, 0.016], sequence: 2}
  - {id: heatsink_screw_d, label: heatsink_screw, position: [0.025, 0.065, 0.016], sequence: 4}
  - {id: heatsink, label: heatsink, position: [0.05, 0.05, 0.014], footprint: {extent: [0.06, 0.04]}}
  - {id: board_screw_1, label: board_screw, position: [0.0, 0.01, 0.01]}
  - {id: board_screw_2, label: board_screw, position: [0.14, 0.01, 0.01]}
  - {id: board_screw_3, label: board_screw, position: [0.14, 0.09, 0.01]}
  - {id: board_screw_4, label: board_screw, position: [0.0, 0.09, 0.01]}
  - {id: mainboard, label: mainboard, position: [0.06, 0.05, 0.008], footprint: {extent: [0.18, 0.1]}}
