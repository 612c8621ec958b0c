# yaml-language-server: $schema=../../../../device_packs/schema/scene.schema.json
# A scene of the test drive (tests/data/drive/pack.yaml), owned by the tests (world frame, metres).
egrap_scene: 1
pack: test_drive
description: L3 - the case bottom side after the flip (five screws, PCB, case).
side: bottom
start: [0.0, -0.25, 0.20]
instances:
  - {id: case, label: case, position: [0.0000, 0.0000, 0.0000], footprint: {extent: [0.147, 0.1016]}}
  - {id: pcb, label: pcb, position: [0.0100, -0.0050, 0.0270], footprint: {extent: [0.1, 0.07]}}
  - {id: case_bottom_screw_1, label: case_bottom_screw, position: [-0.0350, -0.0350, 0.0280], footprint: {extent: [0.006, 0.006]}}
  - {id: case_bottom_screw_2, label: case_bottom_screw, position: [0.0550, -0.0350, 0.0280], footprint: {extent: [0.006, 0.006]}}
  - {id: case_bottom_screw_3, label: case_bottom_screw, position: [0.0550, 0.0250, 0.0280], footprint: {extent: [0.006, 0.006]}}
  - {id: case_bottom_screw_4, label: case_bottom_screw, position: [-0.0350, 0.0250, 0.0280], footprint: {extent: [0.006, 0.006]}}
  - {id: case_bottom_screw_5, label: case_bottom_screw, position: [0.0120, -0.0040, 0.0280], footprint: {extent: [0.006, 0.006]}}
