"""Training the compact detector from scratch on YOLO data sets (CPU, a few threads).

The images are loaded once at the network's input size; every epoch reshuffles them. The small
classes (the median box under ``FINE_SIDE``) are learnt on the fine grid. The weights file holds the
class names, the fine classes, the network's width and input size next to the parameters (float16:
the file stays about 1 MB)."""
from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from egrap.perception.centernet import (
    FORMAT,
    INPUT,
    STRIDE,
    CenterNet,
    encode,
    encode_fine,
    fine_classes,
    fine_loss,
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
    crop: int = 192                     # training crops (input px, a multiple of the stride)


def load_training_set(roots: Sequence[Path]) -> tuple[list[str], np.ndarray, list[tuple[np.ndarray, np.ndarray]]]:
    """Class names, images (n, INPUT, INPUT, 3) uint8, and (boxes in input px, classes) per image,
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
            images.append(shrink(read_rgb(s.image)))
            targets.append((s.boxes * scale, s.classes))
    if not images or names is None:
        raise UsageError(f"no images in {', '.join(map(str, roots))}")
    return names, np.stack(images), targets


def train(roots: Sequence[Path], out: Path, settings: TrainSettings = TrainSettings(),
          report: Callable[[str], None] = print) -> dict[str, float]:
    """Train from scratch and write the weights to ``out`` (atomically); returns a summary."""
    torch.manual_seed(settings.seed)
    torch.set_num_threads(settings.threads)
    names, images, targets = load_training_set(roots)
    nc = len(names)
    encoded = [encode(b, c, nc) for b, c in targets]
    heat = torch.from_numpy(np.stack([e[0] for e in encoded]))
    reg = torch.from_numpy(np.stack([e[1] for e in encoded]))
    mask = torch.from_numpy(np.stack([e[2] for e in encoded]))
    boxes = np.concatenate([b for b, _ in targets]).reshape(-1, 4)
    labels = np.concatenate([c for _, c in targets]).astype(int)
    sides = np.minimum(boxes[:, 2] - boxes[:, 0], boxes[:, 3] - boxes[:, 1])
    fine = fine_classes([sides[labels == c] for c in range(nc)])
    report(f"fine grid for {', '.join(names[c] for c in fine) or 'no class'}")
    model = CenterNet(nc, settings.width, fine)
    model.to(memory_format=torch.channels_last)  # type: ignore[call-overload]  # a fifth faster; not in the stubs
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
            x, h, r, m, origins = _crops(rng, pick, images, heat, reg, mask, settings.crop)
            coarse, fine_output = model(to_input(x).contiguous(memory_format=torch.channels_last))
            value = loss(coarse, h, r, m)
            if fine_output is not None:
                value = value + fine_loss(fine_output, *_fine_targets(pick, origins, targets, fine, settings.crop))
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
    save_weights(model, names, settings.width, out)
    return {"images": float(len(images)), "loss": last, "seconds": time.perf_counter() - started}


def learning_rate(progress: float, peak: float) -> float:
    """A short linear warm-up, then a cosine down to 2 % of ``peak`` at ``progress`` 1."""
    if progress < 0.05:
        return peak * (0.1 + 0.9 * progress / 0.05)
    return peak * (0.02 + 0.98 * 0.5 * (1 + math.cos(math.pi * min(1.0, (progress - 0.05) / 0.95))))


def _crops(rng: np.random.Generator, pick: np.ndarray, images: np.ndarray, heat: torch.Tensor, reg: torch.Tensor,
           mask: torch.Tensor, crop: int,
           ) -> tuple[np.ndarray, torch.Tensor, torch.Tensor, torch.Tensor, list[tuple[int, int]]]:
    """A ``crop`` x ``crop`` window of each picked image and its targets, around a random part's
    centre (the network is fully convolutional; a window costs a fraction of the whole image), and
    each window's corner (x, y input px)."""
    g, n = INPUT // STRIDE, crop // STRIDE
    xs, hs, rs, ms, origins = [], [], [], [], []
    for k in pick:
        cells = torch.nonzero(mask[k, 0])
        iy, ix = cells[rng.integers(len(cells))].tolist() if len(cells) else (g // 2, g // 2)
        oy = int(np.clip(iy - rng.integers(0, n), 0, g - n))
        ox = int(np.clip(ix - rng.integers(0, n), 0, g - n))
        xs.append(images[k, oy * STRIDE:(oy + n) * STRIDE, ox * STRIDE:(ox + n) * STRIDE])
        hs.append(heat[k, :, oy:oy + n, ox:ox + n])
        rs.append(reg[k, :, oy:oy + n, ox:ox + n])
        ms.append(mask[k, :, oy:oy + n, ox:ox + n])
        origins.append((ox * STRIDE, oy * STRIDE))
    return np.stack(xs), torch.stack(hs), torch.stack(rs), torch.stack(ms), origins


def _fine_targets(pick: np.ndarray, origins: list[tuple[int, int]], targets: list[tuple[np.ndarray, np.ndarray]],
                  fine: tuple[int, ...], crop: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The fine grid's targets of each window (encoded per window: the whole images' would not fit
    in memory)."""
    encoded = []
    for k, (x, y) in zip(pick, origins, strict=True):
        boxes, classes = targets[k]
        encoded.append(encode_fine(boxes - np.array([x, y, x, y], np.float32), classes, fine, crop))
    heat, reg, mask = (torch.from_numpy(np.stack(parts)) for parts in zip(*encoded, strict=True))
    return heat, reg, mask


def save_weights(model: CenterNet, names: Sequence[str], width: int, out: Path) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    state = {k: (v.half() if v.is_floating_point() else v) for k, v in model.state_dict().items()}
    with atomic_path(out) as temporary:
        torch.save({"format": FORMAT, "names": list(names), "fine": list(model.fine), "width": width,
                    "input": INPUT, "state": state}, temporary)
