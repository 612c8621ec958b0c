# yaml-language-server: $schema=../../schema/pack-test.schema.json
egrap_pack_test: 1
tests:
  - name: all three layers, with the flip between L2 and L3
    scene: ../scenes/full_teardown.yaml
    expect:
      order_before:
        - [screw_7, lid]
        - [lid, holder_screw_1]
        - [platter_holder, platter]
        - [platter, "device:top->bottom"]
        - [actuator, "device:top->bottom"]
        - ["device:top->bottom", case_bottom_screw_1]
        - [pcb, case]
      actions:
        lid: [lift_cover, drop_cover]
        case_bottom_screw_3: [unscrew, drop_screw]
