"""Perception commands: ``egrap dataset``, ``egrap train-detector``, ``egrap eval-detector``,
``egrap scan`` (see docs/perception.md). Their heavy imports (torch, the sim) wait until a command runs."""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import typer

from engine.defaults import DEFAULT_CELL
from engine.errors import UsageError

if TYPE_CHECKING:
    from engine.pack.model import Pack

HDD = "hdd_3_5"


def _seeds(text: str) -> list[int]:
    """``0-5`` or ``0,3,7``."""
    try:
        if "-" in text:
            lo, hi = (int(v) for v in text.split("-", 1))
            return list(range(lo, hi + 1))
        return [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise UsageError(f"--seeds '{text}': expected a range like 0-5 or a list like 0,3,7") from None


def comma_names(text: str) -> list[str]:
    """``a, b,c`` -> ``["a", "b", "c"]``."""
    return [v.strip() for v in text.split(",") if v.strip()]


def register(app: typer.Typer) -> None:
    """Add the perception commands to the ``egrap`` app."""
    app.command("dataset")(dataset)
    app.command("train-detector")(train_detector)
    app.command("eval-detector")(eval_detector)
    app.command("scan")(scan)


def dataset(
    out: Path = typer.Option(..., "--out", help="Folder to write the YOLO data set into."),
    devices: str = typer.Option("samsung,seagate,western_digital", "--devices",
                                help="Device models (families) to render, comma-separated."),
    seeds: str = typer.Option("0-3", "--seeds", help="World seeds, one teardown each: 0-3 or 0,4,9."),
    per_state: int = typer.Option(2, "--per-state", min=1, help="Views after every teardown step."),
    augmented: int = typer.Option(1, "--augmented", min=0, help="Augmented copies of every view."),
    pack: str = typer.Option(HDD, "--pack", help="Pack (its labels are the classes)."),
    cell: str = typer.Option(DEFAULT_CELL, "--cell", help="Cell (its RGB-D camera renders the views)."),
) -> None:
    """Render simulated teardowns into a YOLO data set (640 x 640, the paper's augmentations)."""
    from egrap.output_paths import check_new_folder
    from egrap.perception.yolo_dataset import write_dataset
    from engine.cell.loader import load_cell
    from engine.pack.loader import load_pack

    families = comma_names(devices)
    if not families:
        raise UsageError("--devices names no device model; give models of the pack, comma-separated")
    check_new_folder("--out", out)
    the_pack = load_pack(pack)
    check_families(families, the_pack)
    counts = write_dataset(out, the_pack, load_cell(cell), families, _seeds(seeds), per_state, augmented)
    typer.echo(f"{out}: {counts['train']} train, {counts['val']} val images (simulated), "
               f"classes: {', '.join(the_pack.labels)}")


def check_families(families: list[str], pack: Pack) -> None:
    """Refuse, before anything is written, a ``--devices`` entry that is a path or no device model
    of ``pack`` (a family names a model in the ``models/`` folder beside the pack)."""
    from egrap.perception.yolo_dataset import family_fault
    from engine.suggest import did_you_mean
    from sim.model import available_models

    names = sorted(available_models(pack))
    for family in families:
        fault = family_fault(family)
        if fault is not None:
            raise UsageError(f"--devices '{family}' {fault}: a family is the name of one of the device "
                             f"models of pack '{pack.name}' ({', '.join(names) or 'none'}): no '/' or '\\', "
                             f"not '.' or '..', not absolute; to render a model of your own, put its file in "
                             f"the models/ folder beside the pack's pack.yaml and name it (docs/device-models.md)")
        if family not in names:
            raise UsageError(f"--devices '{family}': pack '{pack.name}' has no device model '{family}'"
                             f"{did_you_mean(family, names)} (models: {', '.join(names) or 'none'})")


def train_detector(
    data: list[Path] = typer.Option(..., "--data", help="YOLO data set folder(s) of 'egrap dataset' (repeat)."),
    out: Path = typer.Option(..., "--out", help="Weights file to write (e.g. "
                                                "egrap/perception/weights/hdd_centernet.pt)."),
    epochs: int = typer.Option(30, "--epochs", min=1, help="Passes over the training images (with --time-limit, "
                                                          "at most this many)."),
    batch: int = typer.Option(16, "--batch", min=1, help="Images per training step."),
    threads: int = typer.Option(2, "--threads", min=1, help="CPU threads for torch."),
    time_limit: float | None = typer.Option(None, "--time-limit", help="Stop at the training step that passes "
                                                                       "this many seconds."),
    seed: int = typer.Option(0, "--seed", help="Seed of the weights' start and of the order and crops of the "
                                               "training images."),
) -> None:
    """Train the compact detector from scratch on the CPU."""
    from egrap.perception.train import TrainSettings, train

    summary = train(data, out, TrainSettings(epochs=epochs, batch=batch, threads=threads, seed=seed,
                                             time_limit_s=time_limit), report=typer.echo)
    typer.echo(f"{out}: trained on {summary['images']:.0f} images in {summary['seconds']:.0f} s, "
               f"final loss {summary['loss']:.3f}")


def eval_detector(
    data: list[Path] = typer.Option(..., "--data", help="YOLO data set folder(s) to score on (repeat)."),
    detector: str = typer.Option("torch", "--detector", help="Detector back-end: torch, onnx (a plugin's name)."),
    weights: Path | None = typer.Option(None, "--weights", help="Weights (torch) or model file (onnx)."),
    labels: str | None = typer.Option(None, "--labels", help="onnx: class names in the model's order, "
                                                             "comma-separated."),
    split: str | None = typer.Option(None, "--split", help="train or val (default: both)."),
) -> None:
    """Precision, recall, mAP@0.5 and localisation error per family on images the detector never saw."""
    from egrap.perception.backends import make_detector
    from egrap.perception.evaluate import evaluate, metrics_table

    the_detector = make_detector(detector, weights=weights, labels=comma_names(labels) if labels else None)
    metrics = evaluate(the_detector, data, split)
    typer.echo(metrics_table(metrics, f"{the_detector.describe()} on {', '.join(map(str, data))} (simulated images)"))


def scan(
    out: Path = typer.Option(..., "--out", help="Scene file to write (YAML)."),
    device: str = typer.Option("seagate", "--device", help="The pack's device model the sim builds."),
    layer: str = typer.Option("L1", "--layer", help="Layer to scan; the sim takes the drive apart up to it "
                                                    "first (the reference runner on its ground truth)."),
    detector: str = typer.Option("torch", "--detector", help="torch (default), onnx, or oracle (the sim's "
                                                             "ground truth, labelled as such)."),
    weights: Path | None = typer.Option(None, "--weights", help="Weights (torch) or model file (onnx)."),
    labels: str | None = typer.Option(None, "--labels", help="onnx: class names in the model's order."),
    noise: str = typer.Option("", "--noise", help="oracle: noise model, e.g. centre_px=1.5,miss=0.05."),
    seed: int = typer.Option(0, "--seed", help="World seed."),
    pack: str = typer.Option(HDD, "--pack", help="Pack folder, pack.yaml or bundled pack name."),
    cell: str = typer.Option(DEFAULT_CELL, "--cell", help="Cell file or bundled cell name (its cameras)."),
) -> None:
    """Scan a layer of a simulated drive with the RGB-D camera and write what was perceived as a scene
    file, for 'egrap plan --scene'."""
    from egrap.output_paths import check_outputs, pack_folders
    from egrap.perception.backends import check_detector, make_detector
    from egrap.perception.scan import advance_to_layer, check_layer, scan_layer, scan_scene
    from egrap.perception.scene_file import write_scene
    from egrap.perception.sim_views import label_map
    from engine.cell.loader import load_cell, locate_cell
    from engine.pack.loader import load_pack, locate_pack
    from sim.model import load_device_model
    from sim.testbed import SimWorld
    from sim.world import SimSettings

    pack_file = locate_pack(pack)
    check_outputs({"--out": out}, {"pack": pack_file, "cell": locate_cell(cell),
                                   **({"weights": weights} if weights is not None else {})}, pack_folders(pack_file))
    check_detector(detector, {"weights": weights, "labels": labels, "noise": noise})
    the_pack, the_cell = load_pack(pack), load_cell(cell)
    check_layer(the_pack, layer)
    model = load_device_model(device, the_pack)
    with SimWorld(the_cell, model, seed=seed, settings=SimSettings(render_frames=False)) as world:
        the_detector = make_detector(detector, weights=weights, labels=comma_names(labels) if labels else None,
                                     label_of_body=label_map(world), noise=noise, seed=seed)
        if layer != the_pack.layers[0].name:
            advance_to_layer(world, the_pack, layer)
        result = scan_layer(world, the_detector, the_pack, layer)
    drivers = the_cell.arms_with("screwdriver") or list(the_cell.arms.values())
    source = (f"perceived: {the_detector.describe()}, scan of layer {layer} of device model '{device}' "
              f"({result.frames} RGB-D frames), simulated")
    write_scene(scan_scene(result, the_pack, drivers[0].home, source), the_pack.name, out)
    counts: dict[str, int] = {}
    for part in result.parts:
        counts[part.label] = counts.get(part.label, 0) + 1
    typer.echo(f"{out}: {len(result.parts)} parts ({', '.join(f'{n} {k}' for k, n in sorted(counts.items()))}); "
               f"{source}")
