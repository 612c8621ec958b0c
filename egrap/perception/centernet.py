"""The project's compact detector: a CenterNet-style head on a tiny convolutional backbone.

The 640 x 640 letterboxed frame is scaled to ``INPUT`` pixels; the network predicts, on a grid of
stride ``STRIDE``, one centre heat map per class, a sub-cell offset of the centre and, per class, the
box size (log pixels of the input). The small classes (``fine`` ones: screws) are found instead on a
second grid of stride ``FINE_STRIDE`` with an offset and a size per class, so that screws a cell of the
coarse grid apart are told apart. Peaks of the heat maps (a 3 x 3 max-pool keeps local maxima) are the
detections, so no separate non-maximum suppression is needed.
"""
from __future__ import annotations

import math
from collections.abc import Sequence

import cv2
import numpy as np
import torch
from torch import nn
from torch.nn.utils.fusion import fuse_conv_bn_eval

from engine.protocols.perception import PixelBox

INPUT = 320   # network input, px (the 640 canvas halved)
STRIDE = 4    # output grid stride, input px
FINE_STRIDE = 2   # the small classes' grid stride, input px
FINE_SIDE = 12.0  # a class whose boxes' median smaller side (input px) is under it goes on the fine grid
Box = tuple[float, float, float, float]
FORMAT = "egrap-centernet-3"  # of the weights files


def _block(cin: int, cout: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


def _separable(channels: int) -> nn.Sequential:
    """Depthwise 3 x 3 then pointwise: the cheap block for the fine, stride-4 grid."""
    return nn.Sequential(nn.Conv2d(channels, channels, 3, 1, 1, groups=channels, bias=False),
                         nn.Conv2d(channels, channels, 1, bias=False), nn.BatchNorm2d(channels),
                         nn.ReLU(inplace=True))


class CenterNet(nn.Module):
    """Backbone to stride 32, a top-down path back to stride 4, then the three heads; with ``fine``
    classes, a sub-pixel head gives their heat maps, offsets and sizes on the stride-2 grid."""

    def __init__(self, classes: int, width: int = 16, fine: Sequence[int] = ()):
        super().__init__()
        w = width
        self.classes = classes
        self.fine = tuple(fine)
        if any(not 0 <= c < classes for c in self.fine) or len(set(self.fine)) != len(self.fine):
            raise ValueError(f"fine classes {self.fine} are not distinct classes of 0..{classes - 1}")
        self.stem = nn.Sequential(_block(3, w, 2), _block(w, 2 * w, 2), _separable(2 * w))        # /4
        self.down8 = nn.Sequential(_block(2 * w, 4 * w, 2), _block(4 * w, 4 * w))               # /8
        self.down16 = nn.Sequential(_block(4 * w, 6 * w, 2), _block(6 * w, 6 * w))              # /16
        self.down32 = nn.Sequential(_block(6 * w, 8 * w, 2), _block(8 * w, 8 * w))              # /32
        self.top, self.lat16, self.lat8 = nn.Conv2d(8 * w, 3 * w, 1), nn.Conv2d(6 * w, 3 * w, 1), \
            nn.Conv2d(4 * w, 3 * w, 1)
        self.smooth16, self.smooth8 = _block(3 * w, 3 * w), _block(3 * w, 3 * w)
        self.lat4, self.down_from8 = nn.Conv2d(2 * w, 2 * w, 1), nn.Conv2d(3 * w, 2 * w, 1)
        self.smooth4 = nn.Sequential(_separable(2 * w), _separable(2 * w))
        self.head = nn.Conv2d(2 * w, 3 * classes + 2, 1)  # heat maps, offset, a size per class
        bias = self.head.bias
        if bias is None:
            raise ValueError("the head convolution has no bias")
        _prior(bias, classes)
        self.fine_head: nn.Conv2d | None = None
        if self.fine:  # each stride-4 cell predicts its 2 x 2 fine cells: heat maps, an offset and a size per class
            self.fine_head = nn.Conv2d(2 * w, 4 * 5 * len(self.fine), 1)
            if self.fine_head.bias is None:
                raise ValueError("the fine head convolution has no bias")
            _prior(self.fine_head.bias, 4 * len(self.fine))

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor | None]:
        """The stride-4 output (3 classes + 2 channels) and, with fine classes, the stride-2 one
        (5 fine classes channels)."""
        c4 = self.stem(x)
        c8 = self.down8(c4)
        c16 = self.down16(c8)
        c32 = self.down32(c16)
        up = nn.functional.interpolate
        p16 = self.smooth16(self.lat16(c16) + up(self.top(c32), scale_factor=2.0, mode="nearest"))
        p8 = self.smooth8(self.lat8(c8) + up(p16, scale_factor=2.0, mode="nearest"))
        p4 = self.smooth4(self.lat4(c4) + up(self.down_from8(p8), scale_factor=2.0, mode="nearest"))
        if self.fine_head is None:
            return self.head(p4), None
        return self.head(p4), nn.functional.pixel_shuffle(self.fine_head(p4), STRIDE // FINE_STRIDE)


def _prior(bias: torch.Tensor, heat_maps: int) -> None:
    """Heat maps start near 1 % (CenterNet's prior), offsets and sizes near 0."""
    with torch.no_grad():
        bias.zero_()
        bias[:heat_maps] = -4.6


def fine_classes(sides: Sequence[np.ndarray]) -> tuple[int, ...]:
    """The classes whose boxes' median smaller side (input px; ``sides[c]`` for class ``c``) is under
    ``FINE_SIDE``: those found on the fine grid."""
    return tuple(c for c, s in enumerate(sides) if len(s) and float(np.median(s)) < FINE_SIDE)


def fused(model: CenterNet) -> CenterNet:
    """``model`` (in eval mode) with every batch norm folded into the convolution before it, for
    inference: the same outputs, fewer operations."""
    model.eval()
    for block in model.modules():
        if not isinstance(block, nn.Sequential):
            continue
        layers = list(block)
        for i in range(1, len(layers)):
            conv, norm = layers[i - 1], layers[i]
            if isinstance(norm, nn.BatchNorm2d) and isinstance(conv, nn.Conv2d):
                block[i - 1] = fuse_conv_bn_eval(conv, norm)
                block[i] = nn.Identity()
    return model


def shrink(canvas: np.ndarray) -> np.ndarray:
    """A square uint8 canvas scaled to the network's ``INPUT`` side."""
    if canvas.shape[0] == INPUT:
        return canvas
    return cv2.resize(canvas, (INPUT, INPUT), interpolation=cv2.INTER_AREA)


def to_input(batch: np.ndarray) -> torch.Tensor:
    """(n, INPUT, INPUT, 3) uint8 RGB as the network's normalised float input."""
    t = torch.from_numpy(np.ascontiguousarray(batch)).permute(0, 3, 1, 2).float()
    return t.mul_(1 / 63.75).sub_(2.0)  # (x / 255 - 0.5) / 0.25


def gaussian_sigma(w: float, h: float, stride: int = STRIDE) -> float:
    """Heat-map spread (cells of a grid of ``stride``) for a box of w x h input px: a third of its
    smaller half-side, at least half a cell."""
    return max(0.5, min(w, h) / stride / 6)


def encode(boxes: np.ndarray, classes: np.ndarray, nc: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Targets for boxes (n, 4: x0 y0 x1 y1 in input px): heat maps (nc, g, g), regression (2 + 2 nc,
    g, g: the centre's sub-cell offset, then log w and log h per class) and masks (1 + nc, g, g: cells
    that carry a centre, then those that carry one of each class). Sizes are per class, because parts
    of different classes share a centre (a platter and its clamp, a lid and its case)."""
    g = INPUT // STRIDE
    heat = np.zeros((nc, g, g), np.float32)
    reg = np.zeros((2 + 2 * nc, g, g), np.float32)
    mask = np.zeros((1 + nc, g, g), np.float32)
    ys, xs = np.mgrid[0:g, 0:g]
    for (x0, y0, x1, y1), c in zip(boxes, classes, strict=True):
        w, h = x1 - x0, y1 - y0
        if w <= 0 or h <= 0:
            continue
        cx, cy = (x0 + x1) / 2 / STRIDE, (y0 + y1) / 2 / STRIDE
        ix, iy = min(g - 1, int(cx)), min(g - 1, int(cy))
        s = gaussian_sigma(w, h)
        heat[c] = np.maximum(heat[c], np.exp(-((xs - ix) ** 2 + (ys - iy) ** 2) / (2 * s * s)))
        heat[c, iy, ix] = 1.0
        reg[0:2, iy, ix] = (cx - ix, cy - iy)
        reg[2 + 2 * c:4 + 2 * c, iy, ix] = (math.log(w), math.log(h))
        mask[0, iy, ix] = mask[1 + c, iy, ix] = 1.0
    return heat, reg, mask


def encode_fine(boxes: np.ndarray, classes: np.ndarray, fine: Sequence[int], side: int,
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fine-grid targets for the boxes of the ``fine`` classes (n, 4: x0 y0 x1 y1 in px of a window
    ``side`` input px wide): heat maps (nf, s, s) on the grid of ``FINE_STRIDE``, regression (4 nf, s,
    s: per fine class the centre's sub-cell offset, then log w and log h) and masks (nf, s, s). A box
    whose centre lies outside the window adds only its heat map's tail."""
    g, slot = side // FINE_STRIDE, {c: k for k, c in enumerate(fine)}
    heat = np.zeros((len(fine), g, g), np.float32)
    reg = np.zeros((4 * len(fine), g, g), np.float32)
    mask = np.zeros((len(fine), g, g), np.float32)
    for (x0, y0, x1, y1), c in zip(boxes, classes, strict=True):
        w, h, k = x1 - x0, y1 - y0, slot.get(int(c))
        if k is None or w <= 0 or h <= 0:
            continue
        cx, cy = (x0 + x1) / 2 / FINE_STRIDE, (y0 + y1) / 2 / FINE_STRIDE
        ix, iy = math.floor(cx), math.floor(cy)
        s = gaussian_sigma(w, h, FINE_STRIDE)
        r = math.ceil(3 * s)
        ya, yb, xa, xb = max(0, iy - r), min(g, iy + r + 1), max(0, ix - r), min(g, ix + r + 1)
        if ya >= yb or xa >= xb:
            continue
        ys, xs = np.mgrid[ya:yb, xa:xb]
        spot = np.exp(-((xs - ix) ** 2 + (ys - iy) ** 2) / (2 * s * s))
        heat[k, ya:yb, xa:xb] = np.maximum(heat[k, ya:yb, xa:xb], spot)
        if 0 <= ix < g and 0 <= iy < g:
            heat[k, iy, ix] = 1.0
            reg[4 * k:4 * k + 4, iy, ix] = (cx - ix, cy - iy, math.log(w), math.log(h))
            mask[k, iy, ix] = 1.0
    return heat, reg, mask


def _focal(logits: torch.Tensor, heat: torch.Tensor) -> torch.Tensor:
    """CenterNet's penalty-reduced focal loss, over the positives' count."""
    pred = logits.sigmoid().clamp(1e-4, 1 - 1e-4)
    positive = heat.eq(1).float()
    pos_loss = torch.log(pred) * (1 - pred) ** 2 * positive
    neg_loss = torch.log(1 - pred) * pred ** 2 * (1 - heat) ** 4 * (1 - positive)
    return -(pos_loss.sum() + neg_loss.sum()) / positive.sum().clamp(min=1.0)


def loss(output: torch.Tensor, heat: torch.Tensor, reg: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """CenterNet's penalty-reduced focal loss on the heat maps plus L1 on offsets and log sizes."""
    nc = heat.shape[1]
    m = torch.cat([mask[:, :1].expand(-1, 2, -1, -1), mask[:, 1:].repeat_interleave(2, dim=1)], dim=1)
    l1 = nn.functional.l1_loss(output[:, nc:] * m, reg * m, reduction="sum") / mask[:, 0].sum().clamp(min=1.0)
    return _focal(output[:, :nc], heat) + l1


def fine_loss(output: torch.Tensor, heat: torch.Tensor, reg: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """The same losses on the fine grid's output (5 nf channels) and ``encode_fine``'s targets."""
    nf = heat.shape[1]
    m = mask.repeat_interleave(4, dim=1)
    l1 = nn.functional.l1_loss(output[:, nf:] * m, reg * m, reduction="sum") / mask.sum().clamp(min=1.0)
    return _focal(output[:, :nf], heat) + l1


_AROUND = torch.tensor([(dy, dx) for dy in (-1, 0, 1) for dx in (-1, 0, 1)])


def _peaks(heat: torch.Tensor, threshold: float, top_k: int) -> list[tuple[int, int, int, float]]:
    """Local maxima (none higher in their 3 x 3 neighbourhood) of heat maps (c, g, g) at or over
    ``threshold``, best first, as (map, row, column, score). Only the cells over the threshold are
    looked at: a max-pool over the whole fine grid costs more than the rest of the decoding."""
    cells = torch.nonzero(heat >= threshold)
    if not len(cells):
        return []
    padded = nn.functional.pad(heat, (1, 1, 1, 1), value=-1.0)
    c, y, x = cells.unbind(1)
    around = padded[c[:, None], y[:, None] + 1 + _AROUND[:, 0], x[:, None] + 1 + _AROUND[:, 1]]
    scores = heat[c, y, x]
    keep = scores >= around.max(dim=1).values
    scores, order = scores[keep].sort(descending=True)
    cells = cells[keep][order[:top_k]]
    return [(k, i, j, s) for (k, i, j), s in zip(cells.tolist(), scores[:top_k].tolist(), strict=True)]


def _box(cx: float, cy: float, lw: float, lh: float) -> Box:
    w, h = math.exp(min(lw, 8.0)), math.exp(min(lh, 8.0))
    return cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2


def decode(output: torch.Tensor, threshold: float, fine_output: torch.Tensor | None = None,
           fine: Sequence[int] = (), top_k: int = 100) -> list[tuple[int, float, PixelBox]]:
    """Detections of one image's outputs as (class, score, box in input px), best first: the
    coarse output (3 nc + 2, g, g) gives every class but the ``fine`` ones, which come from the fine
    output (5 nf, 2 g, 2 g), peaks a fine cell apart (``FINE_STRIDE`` input px) kept apart."""
    nc = (output.shape[0] - 2) // 3
    heat = output[:nc].sigmoid()
    if fine_output is not None and fine:
        heat[list(fine)] = 0.0
    out: list[tuple[int, float, PixelBox]] = []
    for c, iy, ix, score in _peaks(heat, threshold, top_k):
        ox, oy = output[nc:nc + 2, iy, ix].tolist()
        lw, lh = output[nc + 2 + 2 * c:nc + 4 + 2 * c, iy, ix].tolist()
        out.append((c, score, _box((ix + ox) * STRIDE, (iy + oy) * STRIDE, lw, lh)))
    if fine_output is not None and fine:
        nf = len(fine)
        for k, iy, ix, score in _peaks(fine_output[:nf].sigmoid(), threshold, top_k):
            ox, oy, lw, lh = fine_output[nf + 4 * k:nf + 4 * k + 4, iy, ix].tolist()
            out.append((fine[k], score, _box((ix + ox) * FINE_STRIDE, (iy + oy) * FINE_STRIDE, lw, lh)))
        out.sort(key=lambda d: -d[1])
    return out[:top_k]
