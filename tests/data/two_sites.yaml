# yaml-language-server: $schema=../../device_packs/schema/scene.schema.json
# Test-drive (tests/data/drive) parts at two sites: a platter holder and its screws (tooling work), a loose actuator
# beside them and one well away (vacuum work the other arm can do meanwhile).
egrap_scene: 1
pack: test_drive
side: top
start: [0.0, -0.25, 0.20]
instances:
  - {id: holder, label: platter_holder, position: [-0.06, 0.0, 0.021], footprint: {extent: [0.032, 0.032]}}
  - {id: holder_screw_1, label: platter_holder_screw, position: [-0.049, 0.0, 0.022], footprint: {extent: [0.005, 0.005]}}
  - {id: holder_screw_2, label: platter_holder_screw, position: [-0.0545, 0.0095, 0.022], footprint: {extent: [0.005, 0.005]}}
  - {id: holder_screw_3, label: platter_holder_screw, position: [-0.0655, 0.0095, 0.022], footprint: {extent: [0.005, 0.005]}}
  - {id: holder_screw_4, label: platter_holder_screw, position: [-0.071, 0.0, 0.022], footprint: {extent: [0.005, 0.005]}}
  - {id: near_actuator, label: actuator, position: [-0.06, 0.05, 0.018], footprint: {extent: [0.06, 0.034]}}
  - {id: far_actuator, label: actuator, position: [0.2, 0.2, 0.018], footprint: {extent: [0.06, 0.034]}}
