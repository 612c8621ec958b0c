# yaml-language-server: $schema=../../schema/pack-test.schema.json
egrap_pack_test: 1
tests:
  - name: a platter lying on another comes off first
    scene: ../scenes/l2_internals.yaml
    expect: {edge_count: 19}
    then:
      - add:
          - {id: lower_platter, label: platter, position: [-0.035, 0, 0.012], footprint: {extent: [0.095, 0.095]}}
        expect:
          edge_count: 27
          edges:
            - {from: platter, to: lower_platter, rule: upper_platter_first}
            - {from: platter_holder, to: lower_platter, rule: holder_clamps_platter}
          no_edges: [lower_platter -> platter]
          order_before: [[platter_holder, platter], [platter, lower_platter]]
      - remove: [holder_screw_1, holder_screw_2, holder_screw_3, holder_screw_4, holder_screw_5, holder_screw_6,
                 platter_holder]
        expect:
          ready: [platter, actuator_screw_1, actuator_screw_2, actuator_screw_3, actuator_screw_4,
                  actuator_screw_5, actuator_screw_6]
          not_ready: [lower_platter]
      - remove: [platter]
        expect:
          edge_count: 6
          not_ready: [actuator]

  - name: platters side by side are not stacked
    scene: ../scenes/l2_internals.yaml
    then:
      - add:
          - {id: far_platter, label: platter, position: [0.12, 0, 0.012], footprint: {extent: [0.095, 0.095]}}
        expect:
          no_edges: [platter -> far_platter, far_platter -> platter]
