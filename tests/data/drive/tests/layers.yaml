# yaml-language-server: $schema=../../../../device_packs/schema/pack-test.schema.json
# The test drive's own pack tests: `egrap test tests/data/drive` runs these three (all pass).
egrap_pack_test: 1
tests:
  - name: every lid screw holds the lid
    scene: ../scenes/l1_lid.yaml
    expect:
      edge_count: 7
      edges:
        - {from: screw_1, to: lid, rule: lid_screws_hold_lid}
        - screw_7 -> lid
      ready: [screw_1, screw_2, screw_3, screw_4, screw_5, screw_6, screw_7]
      not_ready: [lid]

  - name: the lid becomes ready only when its last screw is out
    scene: ../scenes/l1_lid.yaml
    then:
      - remove: [screw_1, screw_2, screw_3, screw_4, screw_5, screw_6]
        expect: {ready: [screw_7], not_ready: [lid]}
      - remove: [screw_7]
        expect: {ready: [lid], edge_count: 0}

  - name: the PCB lies on the case and comes off before it
    scene: ../scenes/l3_bottom.yaml
    expect:
      edges:
        - {from: pcb, to: case, rule: pcb_before_case}
        - {from: pcb, to: case, rule: pcb_lies_on_case}
      order_before: [[case_bottom_screw_1, pcb], [pcb, case]]
