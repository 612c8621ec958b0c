# yaml-language-server: $schema=../../schema/pack-test.schema.json
egrap_pack_test: 1
tests:
  - name: case-bottom screws hold the PCB and the case, the PCB comes off before the case
    scene: ../scenes/l3_bottom.yaml
    expect:
      edge_count: 11
      edges:
        - {from: case_bottom_screw_1, to: pcb, rule: case_bottom_screws_hold_pcb}
        - case_bottom_screw_5 -> pcb
        - {from: case_bottom_screw_1, to: case, rule: case_bottom_screws_hold_case}
        - {from: pcb, to: case, rule: pcb_before_case}
      order: [case_bottom_screw_1, case_bottom_screw_4, case_bottom_screw_5, case_bottom_screw_3,
              case_bottom_screw_2, pcb, case]
      actions:
        pcb: [remove_component, drop_board]
        case: [remove_component, drop_chassis]

  - name: with two boards each screw holds its own board
    instances:
      - {id: case, label: case, position: [0, 0, 0], footprint: {extent: [0.147, 0.1016]}}
      - {id: pcb_a, label: pcb, position: [-0.04, 0, 0.027], footprint: {extent: [0.06, 0.08]}}
      - {id: pcb_b, label: pcb, position: [0.04, 0, 0.027], footprint: {extent: [0.06, 0.08]}}
      - {id: a1, label: case_bottom_screw, position: [-0.06, 0.03, 0.028]}
      - {id: a2, label: case_bottom_screw, position: [-0.02, -0.03, 0.028]}
      - {id: b1, label: case_bottom_screw, position: [0.06, 0.03, 0.028]}
    side: bottom
    expect:
      edges: [a1 -> pcb_a, a2 -> pcb_a, b1 -> pcb_b, pcb_a -> case, pcb_b -> case, a1 -> case, b1 -> case]
      no_edges: [a1 -> pcb_b, a2 -> pcb_b, b1 -> pcb_a]
      edge_count: 8
    then:
      - remove: [b1]
        expect: {ready: [a1, a2, pcb_b]}

  - name: with no board the case still waits for its screws
    instances:
      - {id: case, label: case, position: [0, 0, 0], footprint: {extent: [0.147, 0.1016]}}
      - {id: s1, label: case_bottom_screw, position: [-0.035, -0.035, 0.028]}
      - {id: s2, label: case_bottom_screw, position: [0.055, 0.025, 0.028]}
    side: bottom
    expect:
      edges: [s1 -> case, s2 -> case]
      edge_count: 2
      ready: [s1, s2]
      not_ready: [case]
      order: [s1, s2, case]
