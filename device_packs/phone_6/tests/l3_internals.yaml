# yaml-language-server: $schema=../../schema/pack-test.schema.json
egrap_pack_test: 1
tests:
  - name: the battery waits for its connector; the board for its flex, its camera and its screws
    scene: ../scenes/l3_internals.yaml
    expect:
      ready: [battery_connector, display_connector, camera_module, board_screw_1, board_screw_2]
      not_ready: [battery, mainboard]
      edges:
        - {from: battery_connector, to: battery, rule: battery_unplugged_first}
        - {from: display_connector, to: mainboard, rule: flex_unplugged_before_the_board}
        - {from: camera_module, to: mainboard, rule: flex_unplugged_before_the_board}
        - {from: board_screw_1, to: mainboard, rule: board_screws_hold_the_board}
        - {from: board_screw_2, to: mainboard, rule: board_screws_hold_the_board}
      actions:
        battery: [pull_battery_tabs, take_battery, drop_battery]
        battery_connector: [unplug_flex, drop_flex]
    then:
      - remove: [battery_connector]
        expect: {ready: [battery, display_connector, camera_module, board_screw_1, board_screw_2]}
      - remove: [display_connector, camera_module, board_screw_1, board_screw_2]
        expect: {ready: [battery, mainboard]}
