"""Data sets in the YOLO layout: ``data.yaml``, ``images/<split>/*.png``, ``labels/<split>/*.txt``
with one ``class cx cy w h`` line (normalised to the 640 x 640 canvas) per visible part.

Rendered from simulated teardowns (egrap.perception.sim_views), letterboxed to 640 x 640, with
``augmented`` extra copies of every frame under the paper's augmentations. ``data.yaml`` also
records the device families and that the images are simulated."""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import yaml

from egrap.perception.augment import augment
from egrap.perception.letterbox import letterbox
from egrap.perception.sim_views import View, teardown_views
from egrap.perception.truth_boxes import truth_boxes
from engine.atomic_file import write_bytes_atomic, write_text_atomic
from engine.cell.model import Cell
from engine.errors import UsageError
from engine.pack.model import Pack
from engine.protocols.perception import Detection

CANVAS = 640


def family_fault(name: str) -> str | None:
    """Why ``name`` cannot be a device family of a data set (None: it can). A family names one of
    the pack's device models and starts every image's file name, so it must be a plain name: no
    ``/`` or ``\\``, not ``.`` or ``..``, not absolute (a path would write outside the data set)."""
    if "/" in name or "\\" in name or Path(name).is_absolute():
        return "is a path"
    if name in (".", ".."):
        return f"is '{name}', a folder"
    return None


@dataclass(frozen=True)
class Sample:
    image: Path
    family: str
    boxes: np.ndarray    # (n, 4) x0 y0 x1 y1 on the canvas, px
    classes: np.ndarray  # (n,) class index


def label_lines(boxes: Sequence[Detection], names: Sequence[str]) -> str:
    index = {n: i for i, n in enumerate(names)}
    lines = []
    for d in boxes:
        x0, y0, x1, y1 = d.box
        lines.append(f"{index[d.label]} {(x0 + x1) / 2 / CANVAS:.6f} {(y0 + y1) / 2 / CANVAS:.6f} "
                     f"{(x1 - x0) / CANVAS:.6f} {(y1 - y0) / CANVAS:.6f}")
    return "\n".join(lines) + ("\n" if lines else "")


class DatasetWriter:
    """Writes views into a YOLO data set folder as they come; ``finish()`` writes data.yaml."""

    def __init__(self, out: Path, names: Sequence[str], seed: int | Sequence[int], augmented: int,
                 val_fraction: float = 0.1):
        self.out, self.names, self.augmented, self.val_fraction = out, list(names), augmented, val_fraction
        self.rng = np.random.default_rng(seed)
        self.counts = {"train": 0, "val": 0}
        self.families: list[str] = []
        for split in self.counts:
            (out / "images" / split).mkdir(parents=True, exist_ok=True)
            (out / "labels" / split).mkdir(parents=True, exist_ok=True)

    def write(self, view: View) -> None:
        """The view letterboxed to 640 x 640, and ``augmented`` augmented copies, with their labels,
        all under the data set's folder (a view whose family is not a plain name is refused)."""
        fault = family_fault(view.family)
        if fault is not None:
            raise UsageError(f"device family '{view.family}' {fault}: a data set's images are named by "
                             f"family, under {self.out}; a family is a plain name")
        canvas, _ = letterbox(view.frame.rgb, CANVAS)
        seg, _ = letterbox(view.frame.segmentation, CANVAS, cv2.INTER_NEAREST, pad=-1)
        split = "val" if self.rng.random() < self.val_fraction else "train"
        base = f"{view.family}_{sum(self.counts.values()):06d}"
        if view.family not in self.families:
            self.families.append(view.family)
        for copy in range(self.augmented + 1):
            image, ids = (canvas, seg) if copy == 0 else augment(canvas, seg, self.rng)
            name = f"{base}_{copy}"
            ok, png = cv2.imencode(".png", image[:, :, ::-1])
            if not ok:
                raise RuntimeError(f"could not encode image {name}")
            write_bytes_atomic(self.out / "images" / split / f"{name}.png", png.tobytes())
            boxes = truth_boxes(ids, view.label_of_body)
            write_text_atomic(self.out / "labels" / split / f"{name}.txt", label_lines(boxes, self.names))
        self.counts[split] += self.augmented + 1

    def finish(self, source: str, **extra: object) -> dict[str, int]:
        data = {"path": str(self.out.resolve()), "train": "images/train", "val": "images/val",
                "nc": len(self.names), "names": self.names, "families": self.families,
                "augmented_copies": self.augmented, **extra, "source": source}
        write_text_atomic(self.out / "data.yaml", yaml.safe_dump(data, sort_keys=False))
        return dict(self.counts)


def write_dataset(out: Path, pack: Pack, cell: Cell, devices: Sequence[str], seeds: Sequence[int],
                  per_state: int, augmented: int, val_fraction: float = 0.1) -> dict[str, int]:
    """Render and write a data set; returns image counts per split."""
    writer = DatasetWriter(out, list(pack.labels), list(seeds), augmented, val_fraction)
    for device in devices:
        for seed in seeds:
            teardown_views(pack, cell, device, seed, per_state, writer.write)
    return writer.finish(f"simulated: pybullet renders of pack '{pack.name}' teardowns (sim ground truth "
                         "labels)", seeds=list(seeds))


def read_rgb(image: Path) -> np.ndarray:
    """A data set image as RGB (h, w, 3) uint8."""
    bgr = cv2.imread(str(image))
    if bgr is None:
        raise UsageError(f"{image}: not an image OpenCV can read")
    return np.ascontiguousarray(bgr[:, :, ::-1])


def read_dataset(root: Path, split: str | None = None) -> tuple[list[str], list[Sample]]:
    """Class names and samples of a YOLO data set (both splits unless ``split`` names one)."""
    config = root / "data.yaml"
    if not config.is_file():
        raise UsageError(f"{root}: no data.yaml: not a YOLO data set (make one with 'egrap dataset')")
    data = yaml.safe_load(config.read_text())
    names = list(data["names"].values()) if isinstance(data["names"], dict) else list(data["names"])
    samples = []
    for part in ([split] if split else ["train", "val"]):
        for image in sorted((root / data[part]).glob("*.png")):
            label = root / "labels" / part / f"{image.stem}.txt"
            rows = np.loadtxt(label, ndmin=2) if label.is_file() and label.stat().st_size else np.zeros((0, 5))
            cx, cy, w, h = (rows[:, i] * CANVAS for i in range(1, 5))
            boxes = np.stack([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2], axis=1)
            samples.append(Sample(image, image.stem.rsplit("_", 2)[0], boxes, rows[:, 0].astype(int)))
    return names, samples
