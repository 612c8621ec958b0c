# A wide lid reported without a footprint, with its seven screws (the issue's example).
egrap_scene: 1
pack: hdd_3_5
side: top
instances:
  - {id: lid, label: lid, position: [0.0, 0.0, 0.026]}
  - {id: screw_1, label: screw, position: [-0.068, -0.046, 0.027]}
  - {id: screw_2, label: screw, position: [0.068, -0.046, 0.027]}
  - {id: screw_3, label: screw, position: [0.068, 0.046, 0.027]}
  - {id: screw_4, label: screw, position: [-0.068, 0.046, 0.027]}
  - {id: screw_5, label: screw, position: [0.0, 0.047, 0.027]}
  - {id: screw_6, label: screw, position: [-0.035, 0.0, 0.027]}
  - {id: screw_7, label: screw, position: [0.03, 0.02, 0.027]}
