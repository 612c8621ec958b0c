# yaml-language-server: $schema=../../schema/pack-test.schema.json
egrap_pack_test: 1
tests:
  - name: nothing inside is ready while the battery is connected
    scene: ../scenes/l2_internals.yaml
    expect: {ready: [battery_connector]}
  - name: once unplugged, the screws come free, each chain in its order
    scene: ../scenes/l2_internals.yaml
    then:
      - remove: [battery_connector]
        expect:
          ready: [battery_screw_1, battery_screw_2, ssd_screw, fan_connector, fan_screw_1, fan_screw_2,
                  fan_screw_3, heatsink_screw_a, board_screw_3]
          edges:
            - {from: heatsink_screw_a, to: heatsink_screw_c, rule: heatsink_screws_in_their_order}
            - {from: heatsink_screw_c, to: heatsink_screw_b, rule: heatsink_screws_in_their_order}
            - {from: heatsink_screw_b, to: heatsink_screw_d, rule: heatsink_screws_in_their_order}
            - {from: board_screw_3, to: board_screw_1, rule: board_screws_in_a_star}
            - {from: board_screw_1, to: board_screw_4, rule: board_screws_in_a_star}
            - {from: board_screw_4, to: board_screw_2, rule: board_screws_in_a_star}
  - name: the heat-sink screws go by their printed numbers, the board screws in a star
    scene: ../scenes/l2_internals.yaml
    expect:
      order_before:
        - [battery_connector, heatsink_screw_a]
        - [heatsink_screw_a, heatsink_screw_c]
        - [heatsink_screw_c, heatsink_screw_b]
        - [heatsink_screw_b, heatsink_screw_d]
        - [board_screw_3, board_screw_1]
        - [board_screw_1, board_screw_4]
        - [board_screw_4, board_screw_2]
        - [heatsink, mainboard]
        - [fan, mainboard]
  - name: a screw dropped from view is skipped, and the star goes on round the rest
    scene: ../scenes/l2_internals.yaml
    then:
      - remove: [battery_connector, board_screw_3]
        drop: [board_screw_1]
        expect: {edges: ["board_screw_4 -> board_screw_2"]}
