# yaml-language-server: $schema=../../../../device_packs/schema/scene.schema.json
# A scene of the test drive (tests/data/drive/pack.yaml), owned by the tests (world frame, metres).
egrap_scene: 1
pack: test_drive
description: L1 - the lid and its seven screws, top side up.
side: top
start: [0.0, -0.25, 0.20]
instances:
  - {id: lid, label: lid, position: [0.0000, 0.0000, 0.0260], footprint: {extent: [0.147, 0.1016]}}
  - {id: screw_1, label: screw, position: [-0.0680, -0.0460, 0.0270], footprint: {extent: [0.006, 0.006]}}
  - {id: screw_2, label: screw, position: [0.0680, -0.0460, 0.0270], footprint: {extent: [0.006, 0.006]}}
  - {id: screw_3, label: screw, position: [0.0680, 0.0460, 0.0270], footprint: {extent: [0.006, 0.006]}}
  - {id: screw_4, label: screw, position: [-0.0680, 0.0460, 0.0270], footprint: {extent: [0.006, 0.006]}}
  - {id: screw_5, label: screw, position: [0.0000, 0.0470, 0.0270], footprint: {extent: [0.006, 0.006]}}
  - {id: screw_6, label: screw, position: [-0.0350, 0.0000, 0.0270], footprint: {extent: [0.006, 0.006]}}
  - {id: screw_7, label: screw, position: [0.0300, 0.0200, 0.0270], footprint: {extent: [0.006, 0.006]}}
