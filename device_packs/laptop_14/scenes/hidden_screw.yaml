# yaml-language-server: $schema=../../schema/scene.schema.json
egrap_scene: 1
pack: laptop_14
description: >-
  Surprise: a rubber foot hides one base-cover screw, so the detector finds 7 of the 8 the pack expects.
side: bottom
start: [0.0, -0.25, 0.20]
instances:
  - {id: cover_screw_1, label: bottom_cover_screw, position: [-0.15, -0.1, 0.021]}
  - {id: cover_screw_2, label: bottom_cover_screw, position: [0.0, -0.1, 0.021]}
  - {id: cover_screw_4, label: bottom_cover_screw, position: [-0.15, 0.1, 0.021]}
  - {id: cover_screw_5, label: bottom_cover_screw, position: [0.0, 0.1, 0.021]}
  - {id: cover_screw_6, label: bottom_cover_screw, position: [0.15, 0.1, 0.021]}
  - {id: cover_screw_7, label: bottom_cover_screw, position: [-0.15, 0.0, 0.021]}
  - {id: cover_screw_8, label: bottom_cover_screw, position: [0.15, 0.0, 0.021]}
  - {id: bottom_cover, label: bottom_cover, position: [0.0, 0.0, 0.02], footprint: {extent: [0.32, 0.22]}}
