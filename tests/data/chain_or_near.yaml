# yaml-language-server: $schema=../../device_packs/schema/scene.schema.json
# Two test-drive (tests/data/drive) screws of one priority: one near the tooling arm that holds nothing, one farther
# away that starts a chain of three parts (screw -> platter holder -> platter).
egrap_scene: 1
pack: test_drive
side: top
start: [0.0, -0.25, 0.20]
instances:
  - {id: loose_screw, label: platter_holder_screw, position: [0.0, -0.2, 0.022], footprint: {extent: [0.005, 0.005]}}
  - {id: chain_screw, label: platter_holder_screw, position: [0.071, 0.0, 0.022], footprint: {extent: [0.005, 0.005]}}
  - {id: holder, label: platter_holder, position: [0.06, 0.0, 0.021], footprint: {extent: [0.032, 0.032]}}
  - {id: platter, label: platter, position: [0.06, 0.0, 0.016], footprint: {extent: [0.095, 0.095]}}
