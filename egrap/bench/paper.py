"""The paper's figures the bench is set beside (egrap-paper.tex, Tables 1, 3, 4 and 5: real drives,
a real cell), by the device family names of the ``hdd_3_5`` pack."""
from __future__ import annotations

# Table 1: precision, recall, mAP@0.5, localisation error (px), YOLOv11 on 640 x 640 frames
DETECTION = {"samsung": (0.92, 0.88, 0.91, 6.3), "seagate": (0.89, 0.86, 0.88, 7.1),
             "western_digital": (0.93, 0.89, 0.92, 5.8)}
# Table 3: minutes per layer with fine manipulation, and the total
LAYER_MIN = {"samsung": {"L1": 7.2, "L2": 9.9, "L3": 4.8, "total": 21.9},
             "seagate": {"L1": 6.9, "L2": 9.7, "L3": 4.9, "total": 21.5},
             "western_digital": {"L1": 6.8, "L2": 9.2, "L3": 4.9, "total": 20.9}}
LAYER_TIMES = {name: (m["L1"], m["L2"], m["L3"]) for name, m in LAYER_MIN.items()}  # Table 3: L1, L2, L3 minutes
# Table 4: L1 clearance (%) and time (min), coarse only and with fine manipulation
L1_COARSE_FINE = {"samsung": ((42.9, 2.1), (100.0, 7.2)), "seagate": ((42.9, 2.0), (100.0, 6.9)),
                  "western_digital": ((42.9, 2.0), (100.0, 6.8))}
# Table 5: trials and full teardowns completed (with the paper's own recovery)
COMPLETION = {"samsung": (10, 9), "western_digital": (10, 7), "seagate": (10, 9)}
