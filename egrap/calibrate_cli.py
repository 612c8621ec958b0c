"""``egrap calibrate``: calibrate a cell's arms into one world frame and write the calibration file.

In the sim (the default) the views are rendered and solved; ``--save-session DIR`` also writes them as
a session folder. ``--session DIR`` solves a recorded session folder (a real cell's, or a saved sim one).
"""
from __future__ import annotations

from pathlib import Path

import typer

from engine.defaults import DEFAULT_CELL
from engine.errors import UsageError

DEFAULT_VIEWS, DEFAULT_PLATE_VIEWS, DEFAULT_SEED = 12, 20, 0


def calibrate(
    out: Path | None = typer.Option(None, "--out", help="Calibration file to write (YAML); a cell refers to it "
                                                        "with 'calibration: <file>'."),
    cell: str = typer.Option(DEFAULT_CELL, "--cell", help="Cell file or bundled cell name to calibrate."),
    session: Path | None = typer.Option(None, "--session", help="Solve the views recorded in this session folder "
                                                                "(session.yaml and its images; "
                                                                "docs/calibration.md) instead of the sim's."),
    sim: bool = typer.Option(False, "--sim", help="Calibrate the simulated cell from rendered images (the "
                                                  "default without --session)."),
    save_session: Path | None = typer.Option(None, "--save-session", help="Sim: also write the rendered views "
                                                                          "as a session folder (new or empty)."),
    camera: str | None = typer.Option(None, "--camera", help="Sim: the eye-in-hand camera (default: the cell's "
                                                            "first RGB-D camera on an arm)."),
    views: int | None = typer.Option(None, "--views", min=3, help=f"Sim: poses of the camera's arm looking at the "
                                                                  f"board (default {DEFAULT_VIEWS})."),
    plate_views: int | None = typer.Option(None, "--plate-views", min=3, help=f"Sim: poses of each other arm "
                                                                              f"showing its marker plate "
                                                                              f"(default {DEFAULT_PLATE_VIEWS})."),
    seed: int | None = typer.Option(None, "--seed", help=f"Sim: seed of the sim and of the view poses "
                                                         f"(default {DEFAULT_SEED})."),
    device: str = typer.Option("seagate", "--device", help="Sim: device model on the holder."),
    pack: str = typer.Option("hdd_3_5", "--pack", help="Sim: pack of the device model."),
) -> None:
    """Find each arm's base in the world frame and the eye-in-hand camera on its flange (ArUco board)."""
    from egrap.calibration_document import write_calibration
    from egrap.calibration_session import load_session, solve_session, write_session
    from egrap.sim_calibration import SimCalibrationSettings, record_in_sim, solve_scored
    from engine.cell.loader import load_cell
    from engine.pack.loader import load_pack

    if session is not None:
        sim_only = {"--sim": sim, "--save-session": save_session is not None, "--camera": camera is not None,
                    "--views": views is not None, "--plate-views": plate_views is not None,
                    "--seed": seed is not None}
        given = [flag for flag, used in sim_only.items() if used]
        if given:
            raise UsageError(f"{', '.join(given)}: for the sim only; --session solves the views recorded in "
                             f"{session} as they are")
        if out is None:
            raise UsageError("--session needs --out: the calibration file to write")
    elif out is None and save_session is None:
        raise UsageError("give --out (the calibration file to write), --save-session DIR, or both")
    _check_outputs(out, save_session, cell, session, pack)
    the_cell = load_cell(cell)
    truth = None
    if session is not None:
        recorded = load_session(session, the_cell)
    else:
        settings = SimCalibrationSettings(views=views or DEFAULT_VIEWS,
                                          plate_views=plate_views or DEFAULT_PLATE_VIEWS,
                                          seed=DEFAULT_SEED if seed is None else seed, device=device)
        recorded, truth = record_in_sim(the_cell, load_pack(pack), settings, camera=camera)
        if save_session is not None:
            write_session(save_session, recorded)
            typer.echo(f"wrote session {save_session} ({len(recorded.views)} views, recorded in the sim)")
    if out is None:
        return
    result = solve_session(recorded, typer.echo) if truth is None else solve_scored(recorded, truth, typer.echo)
    write_calibration(out, result)
    label = "simulated" if result.source == "simulated" else "measured"
    for arm in the_cell.arms:
        pose = result.world_from_base(arm)
        typer.echo(f"{arm}: base at {', '.join(f'{v:.4f}' for v in pose[:3, 3])} m ({label})")
    for name, (metres, degrees) in result.truth_error.items():
        typer.echo(f"{name}: {metres * 1000:.2f} mm, {degrees:.3f} deg from the sim's truth (simulated)")
    typer.echo(f"wrote {out}")


def _check_outputs(out: Path | None, save_session: Path | None, cell: str, session: Path | None,
                   pack: str) -> None:
    """Before anything is rendered or solved: ``--out`` writes over no input (the cell, the session
    and its images, the pack) and no device or folder; ``--save-session`` is a new or empty folder."""
    from egrap.calibration_session import SESSION_FILE
    from egrap.output_paths import check_new_folder, check_outputs, pack_folders
    from engine.cell.loader import locate_cell
    from engine.pack.loader import locate_pack

    inputs = {"cell": locate_cell(cell)}
    if session is not None:
        inputs["session"] = session / SESSION_FILE
        protected = {"the session": session}
    else:
        inputs["pack"] = locate_pack(pack)
        protected = pack_folders(inputs["pack"])
    if save_session is not None:
        check_new_folder("--save-session", save_session, inputs)
    if out is not None:
        check_outputs({"--out": out}, inputs, protected)
