"""Calibration in the sim: each arm's base and the eye-in-hand camera's hand-eye transform against the
sim's truth, over several seeds (different view poses), with the time one calibration takes.

Printed per seed: the distance (mm) and angle (deg) from the truth of the camera arm's base, of the
hand-eye transform, of the plate-carrying arm's base and of its plate mount; then the worst of each.
Everything is simulated. Checks (issue 8): both arms' bases and the hand-eye transform within 1 mm
and 0.5 deg of the truth on every seed (the plate mount is printed, not checked: it is a by-product).
With --session each seed's views are also saved as a session folder and solved from it (what
``egrap calibrate --session`` does): the times to write, read and solve it are printed, and the solve
from the folder must give the in-sim numbers (every matrix entry within 1e-9).

Run from the repository root::

    .venv/bin/python benchmarks/bench_calibration.py              # 6 seeds, 12 + 20 views, a few minutes
    .venv/bin/python benchmarks/bench_calibration.py --smoke      # 1 seed
    .venv/bin/python benchmarks/bench_calibration.py --smoke --session   # and through a session folder
    .venv/bin/python benchmarks/bench_calibration.py --images docs/images   # only write the docs' frames
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import _checkout  # noqa: F401  (first: this checkout's own code, installed or not)

from egrap.benchmark_checks import SMOKE_HELP, finish
from egrap.calibration_session import CellCalibration, RecordedSession, load_session, solve_session, write_session
from egrap.sim_calibration import (
    TABLE_BOARD,
    TOOL_PLATE,
    SimCalibrationSettings,
    calibrate_in_sim,
    record_in_sim,
    solve_scored,
)
from engine.atomic_file import write_bytes_atomic
from engine.cell.loader import load_cell
from engine.cell.model import Cell
from engine.pack.loader import load_pack
from sim.cameras import Frame

TARGET_MM, TARGET_DEG = 1.0, 0.5
SAME = 1e-9  # a session folder's solve against the in-sim one, per matrix entry


def through_folder(session: RecordedSession, cell: Cell, in_sim: CellCalibration) -> tuple[str, float]:
    """Save ``session`` as a folder, solve it from there: the times, and the largest difference of any
    matrix entry of the result from ``in_sim``'s."""
    import numpy as np

    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch) / "session"
        started = time.perf_counter()
        write_session(folder, session)
        written = time.perf_counter()
        loaded = load_session(folder, cell)
        read = time.perf_counter()
        result = solve_session(loaded)
        solved = time.perf_counter()
    pairs = [(result.world_from_base(a), in_sim.world_from_base(a)) for a in cell.arms]
    pairs.append((result.camera.solution.flange_from_camera, in_sim.camera.solution.flange_from_camera))
    worst = max(float(np.abs(a - b).max()) for a, b in pairs)
    return (f"session folder: written in {written - started:.2f} s, read in {read - written:.2f} s, solved in "
            f"{solved - read:.2f} s; largest difference from the in-sim result {worst:.1e}"), worst


def write_images(folder: Path) -> list[Path]:
    """calibration_board.png and calibration_plate.png: the first frame of each kind of a calibration,
    the markers found outlined with their ids."""
    import cv2
    import numpy as np

    from egrap.perception.calibration import detect_markers

    first: dict[str, np.ndarray] = {}

    def keep(what: str, frame: Frame) -> None:
        kind = what.split()[0]
        if kind not in first:
            board = TABLE_BOARD if kind == "board" else TOOL_PLATE
            found = detect_markers(frame.rgb, board)
            image = np.ascontiguousarray(frame.rgb[:, :, ::-1])
            if found:
                ids = sorted(found)
                cv2.aruco.drawDetectedMarkers(image, [found[i].reshape(1, 4, 2).astype(np.float32) for i in ids],
                                              np.array(ids, dtype=np.int32).reshape(-1, 1))
            first[kind] = image

    calibrate_in_sim(load_cell(), load_pack("hdd_3_5"), SimCalibrationSettings(), on_frame=keep)
    folder.mkdir(parents=True, exist_ok=True)
    written = []
    for kind, image in first.items():
        ok, data = cv2.imencode(".png", image)
        if not ok:
            raise RuntimeError(f"could not encode the {kind} frame")
        path = folder / f"calibration_{kind}.png"
        write_bytes_atomic(path, data.tobytes())
        written.append(path)
    return written


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--smoke", action="store_true", help=SMOKE_HELP)
    parser.add_argument("--seeds", type=int, default=6, help="seeds (view poses) to calibrate with")
    parser.add_argument("--views", type=int, default=12, help="eye-in-hand views of the board")
    parser.add_argument("--plate-views", type=int, default=20, help="views of the plate on the other arm")
    parser.add_argument("--session", action="store_true",
                        help="also save each seed's views as a session folder and solve it from there")
    parser.add_argument("--images", type=Path, metavar="DIR",
                        help="write calibration_board.png and calibration_plate.png into DIR and stop")
    args = parser.parse_args()
    if args.images is not None:
        for path in write_images(args.images):
            print(f"wrote {path}")
        return 0
    seeds, views, plate_views = (1, 12, 20) if args.smoke else (args.seeds, args.views, args.plate_views)
    cell, pack = load_cell(), load_pack("hdd_3_5")
    failures: list[str] = []
    worst: dict[str, tuple[float, float]] = {}
    print(f"cell {cell.name}, {views} board views, {plate_views} plate views (simulated)")
    for seed in range(seeds):
        started = time.perf_counter()
        settings = SimCalibrationSettings(views=views, plate_views=plate_views, seed=seed)
        session, truth = record_in_sim(cell, pack, settings)
        result = solve_scored(session, truth)
        seconds = time.perf_counter() - started
        print(f"seed {seed}: {seconds:.1f} s, reprojection {result.camera.rms_px:.3f} px")
        if args.session:
            line, apart = through_folder(session, cell, result)
            print(f"  {line}")
            if apart > SAME:
                failures.append(f"seed {seed}: the session folder's solve differs from the in-sim one by {apart:.1e}")
        for name, (metres, degrees) in result.truth_error.items():
            mm = metres * 1000
            print(f"  {name:<28} {mm:7.3f} mm {degrees:7.3f} deg")
            w = worst.get(name, (0.0, 0.0))
            worst[name] = (max(w[0], mm), max(w[1], degrees))
            if not name.startswith("plate mount") and (mm > TARGET_MM or degrees > TARGET_DEG):
                failures.append(f"seed {seed}: {name} {mm:.3f} mm / {degrees:.3f} deg > {TARGET_MM} mm / "
                                f"{TARGET_DEG} deg")
    print(f"worst over {seeds} seed(s) (target {TARGET_MM} mm, {TARGET_DEG} deg):")
    for name, (mm, degrees) in worst.items():
        met = "met" if mm <= TARGET_MM and degrees <= TARGET_DEG else "MISSED"
        print(f"  {name:<28} {mm:7.3f} mm {degrees:7.3f} deg  {'' if name.startswith('plate mount') else met}")
    return finish(failures)


if __name__ == "__main__":
    sys.exit(main())
