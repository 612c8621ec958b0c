# yaml-language-server: $schema=../../schema/pack-test.schema.json
egrap_pack_test: 1
tests:
  - name: internal screws hold their own hosts, the holder clamps the platter
    scene: ../scenes/l2_internals.yaml
    expect:
      edge_count: 19
      edges:
        - {from: holder_screw_1, to: platter_holder, rule: holder_screws_hold_holder}
        - holder_screw_6 -> platter_holder
        - {from: holder_screw_1, to: platter, rule: holder_screws_hold_platter}
        - holder_screw_6 -> platter
        - {from: actuator_screw_1, to: actuator, rule: actuator_screws_hold_actuator}
        - actuator_screw_6 -> actuator
        - {from: platter_holder, to: platter, rule: holder_clamps_platter}
      no_edges: [holder_screw_1 -> actuator, actuator_screw_1 -> platter_holder, actuator -> platter]
      ready: [holder_screw_1, holder_screw_2, holder_screw_3, holder_screw_4, holder_screw_5, holder_screw_6,
              actuator_screw_1, actuator_screw_2, actuator_screw_3, actuator_screw_4, actuator_screw_5,
              actuator_screw_6]
      actions:
        actuator_screw_1: [unscrew_held, drop_screw]
        platter: [remove_component, drop_component]

  - name: screws first, then the platter holder before the platter, the actuator after its screws
    scene: ../scenes/l2_internals.yaml
    expect:
      order_before:
        - [holder_screw_1, platter_holder]
        - [holder_screw_6, platter_holder]
        - [platter_holder, platter]
        - [actuator_screw_1, actuator]
        - [actuator_screw_6, actuator]
        - [actuator_screw_6, platter_holder]

  - name: with the holder not seen the platter still waits for the holder's screws
    scene: ../scenes/l2_internals.yaml
    then:
      - remove: [platter_holder]
        expect:
          edges: [holder_screw_1 -> platter, holder_screw_6 -> platter]
          not_ready: [platter]
      - remove: [holder_screw_1, holder_screw_2, holder_screw_3, holder_screw_4, holder_screw_5, holder_screw_6]
        expect:
          ready: [platter, actuator_screw_1, actuator_screw_2, actuator_screw_3, actuator_screw_4, actuator_screw_5,
                  actuator_screw_6]

  - name: the lid blocks access to every internal part
    scene: ../scenes/full_teardown.yaml
    expect:
      edges:
        - {from: lid, to: platter, rule: lid_blocks_internals}
        - lid -> platter_holder
        - lid -> actuator
        - lid -> holder_screw_1
        - lid -> actuator_screw_6
      no_edges: [lid -> pcb, lid -> case_bottom_screw_1]
      not_ready: [holder_screw_1, actuator_screw_1]

  - name: internals revealed after the lid enter the graph with their own edges
    scene: ../scenes/l1_lid.yaml
    expect: {edge_count: 7}
    then:
      - remove: [screw_1, screw_2, screw_3, screw_4, screw_5, screw_6, screw_7, lid]
        add:
          - {id: holder, label: platter_holder, position: [-0.035, 0, 0.021], footprint: {extent: [0.032, 0.032]}}
          - {id: hs1, label: platter_holder_screw, position: [-0.024, 0, 0.022], footprint: {extent: [0.005, 0.005]}}
          - {id: disk, label: platter, position: [-0.035, 0, 0.016], footprint: {extent: [0.095, 0.095]}}
        expect:
          edges: [hs1 -> holder, holder -> disk]
          ready: [hs1]
      - add:
          - {id: hs2, label: platter_holder_screw, position: [-0.046, 0, 0.022], footprint: {extent: [0.005, 0.005]}}
        expect:
          edges: [hs2 -> holder]
          ready: [hs1, hs2]
          order: [hs1, hs2, holder, disk]

  - name: a second actuator takes the screws nearest to it
    scene: ../scenes/l2_internals.yaml
    expect: {edges: [actuator_screw_2 -> actuator]}
    then:
      - add:
          - {id: actuator_b, label: actuator, position: [0.055, 0.032, 0.018], footprint: {extent: [0.01, 0.01]}}
        expect:
          edges: [actuator_screw_2 -> actuator_b, actuator_screw_4 -> actuator_b, actuator_screw_1 -> actuator]
          no_edges: [actuator_screw_2 -> actuator, actuator_screw_4 -> actuator]
      - drop: [actuator_b]
        expect:
          edges: [actuator_screw_2 -> actuator, actuator_screw_4 -> actuator]

  - name: a blocked holder screw keeps the holder and the platter waiting
    scene: ../scenes/l2_internals.yaml
    expect: {not_ready: [platter_holder]}
    then:
      - remove: [holder_screw_1, holder_screw_2, holder_screw_3, holder_screw_4, holder_screw_5]
        block: [holder_screw_6]
        expect:
          not_ready: [holder_screw_6, platter_holder, platter]
