# yaml-language-server: $schema=../../schema/pack-test.schema.json
egrap_pack_test: 1
tests:
  - name: the base cover waits for all eight screws
    scene: ../scenes/l1_base_cover.yaml
    expect:
      not_ready: [bottom_cover]
      edge_count: 8
      actions: {bottom_cover: [pry_cover, take_cover, drop_cover]}
    then:
      - remove: [cover_screw_1, cover_screw_2, cover_screw_3, cover_screw_4, cover_screw_5, cover_screw_6, cover_screw_7]
        expect: {not_ready: [bottom_cover]}
      - remove: [cover_screw_8]
        expect: {ready: [bottom_cover]}
  - name: with one screw hidden, the cover waits only for the seven found
    scene: ../scenes/hidden_screw.yaml
    expect: {edge_count: 7, not_ready: [bottom_cover]}
  - name: a detector's own class name plugs in for the label
    instances:
      - {id: s1, label: Bottom_Cover_Screw, position: [0.15, 0.1, 0.021]}
      - {id: cover, label: bottom_cover, position: [0, 0, 0.02], footprint: {extent: [0.32, 0.22]}}
    expect: {edges: ["s1 -> cover"], ready: [s1]}
