"""``egrap calibrate``: calibrate a cell's arms into one world frame and write the calibration file."""
from __future__ import annotations

from pathlib import Path

import typer

from engine.cell import DEFAULT_CELL, load_cell
from engine.errors import UsageError
from engine.pack_loader import load_pack


def calibrate(
    out: Path = typer.Option(..., "--out", help="Calibration file to write (YAML); a cell refers to it with "
                                                "'calibration: <file>'."),
    cell: str = typer.Option(DEFAULT_CELL, "--cell", help="Cell file or bundled cell name to calibrate."),
    sim: bool = typer.Option(True, "--sim/--real", help="Calibrate the simulated cell (rendered images); "
                                                        "a real cell is not driven by this command yet."),
    camera: str | None = typer.Option(None, "--camera", help="Eye-in-hand camera (default: the cell's first "
                                                            "RGB-D camera on an arm)."),
    views: int = typer.Option(12, "--views", min=3, help="Poses of the camera's arm looking at the board."),
    plate_views: int = typer.Option(20, "--plate-views", min=3, help="Poses of each other arm showing "
                                                                     "its marker plate."),
    seed: int = typer.Option(0, "--seed", help="Seed of the sim and of the view poses."),
    device: str = typer.Option("seagate", "--device", help="Device model on the holder in the sim."),
    pack: str = typer.Option("hdd_3_5", "--pack", help="Pack of the device model."),
) -> None:
    """Find each arm's base in the world frame and the eye-in-hand camera on its flange (ArUco board)."""
    from egrap.calibration_document import write_calibration
    from egrap.sim_calibration import SimCalibrationSettings, calibrate_in_sim

    if not sim:
        raise UsageError("--real: driving a real cell through the calibration poses is not built yet; see "
                         "docs/calibration.md for the procedure and the file to write")
    if out.exists() and out.is_dir():
        raise UsageError(f"--out {out} is a folder; give the calibration file's path")
    the_cell = load_cell(cell)
    settings = SimCalibrationSettings(views=views, plate_views=plate_views, seed=seed, device=device)
    result = calibrate_in_sim(the_cell, load_pack(pack), settings, camera=camera, report=typer.echo)
    write_calibration(out, result)
    for arm in the_cell.arms:
        pose = result.world_from_base(arm)
        typer.echo(f"{arm}: base at {', '.join(f'{v:.4f}' for v in pose[:3, 3])} m (simulated)")
    for name, (metres, degrees) in result.truth_error.items():
        typer.echo(f"{name}: {metres * 1000:.2f} mm, {degrees:.3f} deg from the sim's truth (simulated)")
    typer.echo(f"wrote {out}")
