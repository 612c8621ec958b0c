# yaml-language-server: $schema=../../schema/pack-test.schema.json
egrap_pack_test: 1
tests:
  - name: every lid screw holds the lid
    scene: ../scenes/l1_lid.yaml
    expect:
      edge_count: 7
      edges:
        - {from: screw_1, to: lid, rule: lid_screws_hold_lid}
        - screw_2 -> lid
        - screw_3 -> lid
        - screw_4 -> lid
        - screw_5 -> lid
        - screw_6 -> lid
        - screw_7 -> lid
      ready: [screw_1, screw_2, screw_3, screw_4, screw_5, screw_6, screw_7]
      not_ready: [lid]
      actions:
        screw_1: [unscrew, drop_screw]
        lid: [lift_cover, drop_cover]

  - name: fasteners first, the lid after its last screw, neighbouring screws together
    scene: ../scenes/l1_lid.yaml
    expect:
      order: [screw_1, screw_6, screw_4, screw_5, screw_7, screw_3, screw_2, lid]

  - name: the lid becomes ready only when its last screw is out
    scene: ../scenes/l1_lid.yaml
    expect: {not_ready: [lid]}
    then:
      - remove: [screw_1, screw_2, screw_3, screw_4, screw_5, screw_6]
        expect: {ready: [screw_7], not_ready: [lid]}
      - remove: [screw_7]
        expect: {ready: [lid], edge_count: 0}

  - name: a missing screw is simply not waited for
    instances:
      - {id: lid, label: lid, position: [0, 0, 0.026], footprint: {extent: [0.147, 0.1016]}}
      - {id: s1, label: screw, position: [-0.068, -0.046, 0.027], footprint: {extent: [0.006, 0.006]}}
      - {id: s2, label: screw, position: [0.068, 0.046, 0.027], footprint: {extent: [0.006, 0.006]}}
    expect:
      edges: [s1 -> lid, s2 -> lid]
      order: [s1, s2, lid]

  - name: an extra screw found later holds the lid too; one off the drive does not
    scene: ../scenes/l1_lid.yaml
    expect: {edge_count: 7}
    then:
      - remove: [screw_1, screw_2, screw_3, screw_4, screw_5, screw_6, screw_7]
        add:
          - {id: screw_8, label: screw, position: [-0.020, -0.040, 0.027], footprint: {extent: [0.006, 0.006]}}
          - {id: stray_screw, label: screw, position: [0.150, 0.0, 0.0], footprint: {extent: [0.006, 0.006]}}
        expect:
          edges: [screw_8 -> lid]
          no_edges: [stray_screw -> lid]
          ready: [screw_8, stray_screw]

  - name: a screw perception no longer sees stops holding the lid
    scene: ../scenes/l1_lid.yaml
    expect: {not_ready: [lid]}
    then:
      - remove: [screw_1, screw_2, screw_3, screw_4, screw_5, screw_6]
        drop: [screw_7]
        expect: {ready: [lid]}
