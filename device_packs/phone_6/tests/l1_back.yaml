# yaml-language-server: $schema=../../schema/pack-test.schema.json
egrap_pack_test: 1
tests:
  - name: the SIM tray comes out first; the glass waits for it, then is heated, cut, opened and taken
    scene: ../scenes/l1_back.yaml
    expect:
      ready: [sim_tray]
      not_ready: [back_glass]
      edges: [{from: sim_tray, to: back_glass, rule: sim_tray_out_first}]
      actions:
        sim_tray: [eject_sim_tray, take_sim_tray, drop_small_part]
        back_glass: [heat_back_glass, cut_back_glass, open_back_glass, take_cover, drop_glass]
    then:
      - remove: [sim_tray]
        expect: {ready: [back_glass]}
  - name: a phone delivered without its SIM tray opens at the glass
    instances:
      - {id: glass, label: back_glass, position: [0, 0, 0.009], footprint: {extent: [0.144, 0.064]}}
    expect: {ready: [glass], edge_count: 0}
