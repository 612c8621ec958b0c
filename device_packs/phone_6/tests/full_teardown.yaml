# yaml-language-server: $schema=../../schema/pack-test.schema.json
egrap_pack_test: 1
tests:
  - name: tray, glass, midframe screws and midframe, the inside, then the turn and the frame
    scene: ../scenes/full_teardown.yaml
    expect:
      not_ready: [midframe, battery, mainboard]
      order_before:
        - [sim_tray, back_glass]
        - [back_glass, midframe_screw_1]
        - [midframe_screw_4, midframe]
        - [midframe, display_connector]
        - [battery_connector, battery]
        - [camera_module, mainboard]
        - [mainboard, "device:top->bottom"]
        - ["device:top->bottom", frame]
