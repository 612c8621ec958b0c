# A scene for tests/data/minimal_pack.yaml (the TV remote): two screws hold the shell, which covers
# the board. Tests use it instead of the bundled hdd_3_5 scenes, so editing those breaks no test here.
egrap_scene: 1
pack: remote
description: Two screws in a shell over a board, front side up.
side: front
start: [0.0, -0.25, 0.20]
instances:
  - {id: screw_1, label: screw, position: [-0.0200, 0.0000, 0.0120], footprint: {extent: [0.004, 0.004]}}
  - {id: screw_2, label: screw, position: [0.0200, 0.0000, 0.0120], footprint: {extent: [0.004, 0.004]}}
  - {id: shell, label: shell, position: [0.0000, 0.0000, 0.0100], footprint: {extent: [0.060, 0.030]}}
  - {id: board, label: board, position: [0.0000, 0.0000, 0.0050], footprint: {extent: [0.050, 0.025]}}
