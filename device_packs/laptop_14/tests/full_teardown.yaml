# yaml-language-server: $schema=../../schema/pack-test.schema.json
egrap_pack_test: 1
tests:
  - name: underside first, then the turn, then the keyboard side, the chassis last
    scene: ../scenes/full_teardown.yaml
    expect:
      order_before:
        - [bottom_cover, battery_connector]
        - [mainboard, "device:bottom->top"]
        - ["device:bottom->top", keyboard]
        - [keyboard, keyboard_board]
        - [keyboard_board, chassis]
