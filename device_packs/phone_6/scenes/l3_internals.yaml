# yaml-language-server: $schema=../../schema/scene.schema.json
egrap_scene: 1
pack: phone_6
description: The inside once the back glass and the midframe are off.
side: top
start: [0.0, -0.25, 0.20]
instances:
  - {id: battery_connector, label: battery_connector, position: [0.0185, -0.016, 0.0064], footprint: {extent: [0.007, 0.008]}}
  - {id: battery, label: battery, position: [-0.022, 0.0, 0.0064], footprint: {extent: [0.074, 0.058]}}
  - {id: display_connector, label: display_connector, position: [0.03, 0.018, 0.0059], footprint: {extent: [0.007, 0.008]}}
  - {id: camera_module, label: camera_module, position: [0.058, 0.016, 0.0065], footprint: {extent: [0.02, 0.02]}}
  - {id: board_screw_1, label: board_screw, position: [0.026, -0.026, 0.0051]}
  - {id: board_screw_2, label: board_screw, position: [0.066, -0.026, 0.0051]}
  - {id: mainboard, label: mainboard, position: [0.046, 0.0, 0.0045], footprint: {extent: [0.048, 0.062]}}
