# yaml-language-server: $schema=../../../../device_packs/schema/scene.schema.json
# A scene of the test drive (tests/data/drive/pack.yaml), owned by the tests (world frame, metres).
egrap_scene: 1
pack: test_drive
description: L2 - the internals revealed after the lid came off (twelve screws).
side: top
start: [0.0, -0.25, 0.20]
instances:
  - {id: platter_holder, label: platter_holder, position: [-0.0350, 0.0000, 0.0210], footprint: {extent: [0.032, 0.032]}}
  - {id: holder_screw_1, label: platter_holder_screw, position: [-0.0240, 0.0000, 0.0220], footprint: {extent: [0.005, 0.005]}}
  - {id: holder_screw_2, label: platter_holder_screw, position: [-0.0295, 0.0095, 0.0220], footprint: {extent: [0.005, 0.005]}}
  - {id: holder_screw_3, label: platter_holder_screw, position: [-0.0405, 0.0095, 0.0220], footprint: {extent: [0.005, 0.005]}}
  - {id: holder_screw_4, label: platter_holder_screw, position: [-0.0460, 0.0000, 0.0220], footprint: {extent: [0.005, 0.005]}}
  - {id: holder_screw_5, label: platter_holder_screw, position: [-0.0405, -0.0095, 0.0220], footprint: {extent: [0.005, 0.005]}}
  - {id: holder_screw_6, label: platter_holder_screw, position: [-0.0295, -0.0095, 0.0220], footprint: {extent: [0.005, 0.005]}}
  - {id: platter, label: platter, position: [-0.0350, 0.0000, 0.0160], footprint: {extent: [0.095, 0.095]}}
  - {id: actuator, label: actuator, position: [0.0400, 0.0180, 0.0180], footprint: {extent: [0.06, 0.034]}}
  - {id: actuator_screw_1, label: actuator_screw, position: [0.0300, 0.0200, 0.0200], footprint: {extent: [0.005, 0.005]}}
  - {id: actuator_screw_2, label: actuator_screw, position: [0.0520, 0.0300, 0.0200], footprint: {extent: [0.005, 0.005]}}
  - {id: actuator_screw_3, label: actuator_screw, position: [0.0600, 0.0040, 0.0200], footprint: {extent: [0.005, 0.005]}}
  - {id: actuator_screw_4, label: actuator_screw, position: [0.0580, 0.0360, 0.0200], footprint: {extent: [0.005, 0.005]}}
  - {id: actuator_screw_5, label: actuator_screw, position: [0.0220, 0.0340, 0.0200], footprint: {extent: [0.005, 0.005]}}
  - {id: actuator_screw_6, label: actuator_screw, position: [0.0450, -0.0020, 0.0200], footprint: {extent: [0.005, 0.005]}}
