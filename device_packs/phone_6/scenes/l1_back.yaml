# yaml-language-server: $schema=../../schema/scene.schema.json
egrap_scene: 1
pack: phone_6
description: "The back as delivered: the glued back glass, and the SIM tray's head in the frame's side."
side: top
start: [0.0, -0.25, 0.20]
instances:
  - {id: sim_tray, label: sim_tray, position: [0.02, 0.034, 0.0086], footprint: {extent: [0.018, 0.004]}}
  - {id: back_glass, label: back_glass, position: [0.0, 0.0, 0.009], footprint: {extent: [0.144, 0.064]}}
