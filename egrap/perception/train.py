"""Training the compact detector from scratch on YOLO data sets (CPU, a few threads).

The images are loaded once at the network's input size; every epoch reshuffles them. The weights
file holds the class names, the network's width and whether it reads the full-resolution canvas next
to the parameters (float16: the file stays about 1 MB)."""
from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from egrap.perception.centernet import (
    INPUT,
    STRIDE,
    WEIGHTS_FORMAT,
    CenterNet,
    encode,
    input_side,
    loss,
    shrink,
    to_input,
)
from egrap.perception.yolo_dataset import CANVAS, read_dataset, read_rgb
from engine.atomic_file import atomic_path
from engine.errors import UsageError


@dataclass(frozen=True, slots=True)
class TrainSettings:
    epochs: int = 30
    batch: int = 16
    learning_rate: float = 3e-3
    width: int = 16
    threads: int = 1
    seed: int = 0
    time_limit_s: float | None = None  # stop at the step that passes it; the schedule follows it
    crop: int = 192                     # training crops (working px, a multiple of the stride)
    full_resolution: bool = True        # the network reads the 640 canvas, not the canvas halved


def load_training_set(roots: Sequence[Path], side: int = INPUT
                      ) -> tuple[list[str], np.ndarray, list[tuple[np.ndarray, np.ndarray]]]:
    """Class names, images (n, side, side, 3) uint8, and (boxes in working px, classes) per image,
    from every split of every data set in ``roots`` (their class lists must agree)."""
    names: list[str] | None = None
    images, targets = [], []
    scale = INPUT / CANVAS
    for root in roots:
        found, samples = read_dataset(root)
        if names is not None and found != names:
            raise UsageError(f"{root}: classes {found} differ from the first data set's {names}")
        names = found
        for s in samples:
            images.append(shrink(read_rgb(s.image), side))
            targets.append((s.boxes * scale, s.classes))
    if not images or names is None:
        raise UsageError(f"no images in {', '.join(map(str, roots))}")
    return names, np.stack(images), targets


def train(roots: Sequence[Path], out: Path, settings: TrainSettings = TrainSettings(),
          report: Callable[[str], None] = print) -> dict[str, float]:
    """Train from scratch and write the weights to ``out`` (atomically); returns a summary."""
    torch.manual_seed(settings.seed)
    torch.set_num_threads(settings.threads)
    names, images, targets = load_training_set(roots, input_side(settings.full_resolution))
    nc = len(names)
    model = CenterNet(nc, settings.width, settings.full_resolution)
    optimiser = torch.optim.AdamW(model.parameters(), lr=settings.learning_rate, weight_decay=1e-4)
    per_epoch = max(1, len(images) // settings.batch)
    steps = settings.epochs * per_epoch
    rng = np.random.default_rng(settings.seed)
    started, last, done, epoch = time.perf_counter(), float("nan"), 0, 0
    out_of_time = False
    while not out_of_time and done < steps:
        order = rng.permutation(len(images))
        model.train()
        total, taken = 0.0, 0
        for i in range(per_epoch):
            elapsed = time.perf_counter() - started
            if settings.time_limit_s is not None and elapsed >= settings.time_limit_s:
                out_of_time = True
                break
            done_by_time = elapsed / settings.time_limit_s if settings.time_limit_s else 0.0
            for group in optimiser.param_groups:
                group["lr"] = learning_rate(max(done / steps, done_by_time), settings.learning_rate)
            pick = order[i * settings.batch:(i + 1) * settings.batch]
            x, h, r, m = _crops(rng, pick, images, targets, nc, settings.crop)
            value = loss(model(to_input(x)), h, r, m)
            optimiser.zero_grad()
            value.backward()
            optimiser.step()
            done += 1
            taken += 1
            total += float(value.detach())
        if taken:
            epoch += 1
            last = total / taken
            part = "" if taken == per_epoch else f" ({taken} of {per_epoch} steps)"
            report(f"epoch {epoch}/{settings.epochs}{part}: loss {last:.3f}, {time.perf_counter() - started:.0f} s")
        if out_of_time:
            report(f"time limit {settings.time_limit_s:.0f} s reached after {done} steps (the learning rate "
                   "followed the time left)")
    save_weights(model, names, settings, out)
    return {"images": float(len(images)), "loss": last, "seconds": time.perf_counter() - started}


def learning_rate(progress: float, peak: float) -> float:
    """A short linear warm-up, then a cosine down to 2 % of ``peak`` at ``progress`` 1."""
    if progress < 0.05:
        return peak * (0.1 + 0.9 * progress / 0.05)
    return peak * (0.02 + 0.98 * 0.5 * (1 + math.cos(math.pi * min(1.0, (progress - 0.05) / 0.95))))


def _crops(rng: np.random.Generator, pick: np.ndarray, images: np.ndarray,
           targets: Sequence[tuple[np.ndarray, np.ndarray]], nc: int, crop: int
           ) -> tuple[np.ndarray, torch.Tensor, torch.Tensor, torch.Tensor]:
    """A ``crop`` x ``crop`` (working px) window of each picked image around a random part's centre,
    and its targets (the network is fully convolutional; a window costs a fraction of the whole
    image). The images may be at a multiple of the working resolution (a full-resolution network's
    input); windows start on the grid."""
    g, n = INPUT // STRIDE, crop // STRIDE
    px = STRIDE * images.shape[1] // INPUT  # image px per grid cell
    xs, encoded = [], []
    for k in pick:
        boxes, classes = targets[k]
        if len(boxes):
            x0, y0, x1, y1 = boxes[rng.integers(len(boxes))]
            ix, iy = int((x0 + x1) / 2 / STRIDE), int((y0 + y1) / 2 / STRIDE)
        else:
            ix = iy = g // 2
        oy = int(np.clip(iy - rng.integers(0, n), 0, g - n))
        ox = int(np.clip(ix - rng.integers(0, n), 0, g - n))
        xs.append(images[k, oy * px:(oy + n) * px, ox * px:(ox + n) * px])
        encoded.append(encode(boxes - STRIDE * np.array([ox, oy, ox, oy]), classes, nc, n))
    heat, reg, mask = (torch.from_numpy(np.stack([e[i] for e in encoded])) for i in range(3))
    return np.stack(xs), heat, reg, mask


def save_weights(model: CenterNet, names: Sequence[str], settings: TrainSettings, out: Path) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    state = {k: (v.half() if v.is_floating_point() else v) for k, v in model.state_dict().items()}
    with atomic_path(out) as temporary:
        torch.save({"format": WEIGHTS_FORMAT, "names": list(names), "width": settings.width, "input": INPUT,
                    "full_resolution": settings.full_resolution, "state": state}, temporary)
