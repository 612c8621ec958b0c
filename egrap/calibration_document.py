"""A calibration as the versioned document a cell refers to (device_packs/schema/calibration.schema.json)."""
from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from egrap.calibration_session import CellCalibration, markers_entry, pose_entry
from egrap.perception.calibration import Residual
from engine.atomic_file import write_text_atomic
from engine.pack.documents import CALIBRATION, parse_checked


def _residual(residual: Residual, rms_px: float) -> dict[str, float]:
    return {"position_mm": round(residual.position * 1000, 4), "rotation_deg": round(residual.rotation, 4),
            "reprojection_px": round(rms_px, 4)}


def calibration_document(result: CellCalibration) -> dict[str, Any]:
    camera = result.camera
    k = camera.camera.matrix
    arms: dict[str, Any] = {camera.arm: {
        "base": pose_entry(camera.solution.world_from_base), "method": "eye_in_hand",
        "views": camera.solution.views, "residual": _residual(camera.solution.residual, camera.solution.rms_px)}}
    for name, plate in result.plates.items():
        arms[name] = {"base": pose_entry(plate.world_from_base), "method": "plate",
                      "plate_mount": pose_entry(plate.flange_from_plate), "views": plate.views,
                      "residual": _residual(plate.residual, plate.rms_px)}
    document: dict[str, Any] = {
        CALIBRATION.version_key: CALIBRATION.supported[-1],
        "cell": result.cell,
        "source": result.source,
        "recorded_in": result.recorded_in,
        **({"session": result.session} if result.session is not None else {}),
        "board": {**markers_entry(result.board), "pose": pose_entry(result.world_from_board)},
        **({"plate": markers_entry(result.plate)} if result.plates else {}),
        "camera": {"name": camera.name, "arm": camera.arm,
                   "intrinsics": {"width": camera.camera.width, "height": camera.camera.height,
                                  "fx": float(k[0, 0]), "fy": float(k[1, 1]), "cx": float(k[0, 2]),
                                  "cy": float(k[1, 2]),
                                  "distortion": [float(v) for v in camera.camera.distortion]},
                   "hand_eye": pose_entry(camera.solution.flange_from_camera), "views": camera.solution.views,
                   "reprojection_rms_px": round(camera.rms_px, 4)},
        "arms": arms,
    }
    if result.truth_error:
        document["truth_error"] = {name: {"position_mm": round(m * 1000, 4), "rotation_deg": round(d, 4)}
                                   for name, (m, d) in result.truth_error.items()}
    return document


def write_calibration(path: Path, result: CellCalibration) -> None:
    """Write the calibration whole or not at all, checked against its schema first."""
    text = (f"# eGRAP calibration of cell '{result.cell}' ({result.source}); see docs/calibration.md\n"
            + yaml.safe_dump(calibration_document(result), sort_keys=False, width=120, default_flow_style=None))
    parse_checked(text, str(path), CALIBRATION)
    write_text_atomic(path, text)
