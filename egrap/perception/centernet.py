"""The project's compact detector: a CenterNet-style head on a tiny convolutional backbone.

The 640 x 640 letterboxed frame is scaled to ``INPUT`` pixels; the network predicts, on a grid of
stride ``STRIDE``, one centre heat map per class, a sub-cell offset of the centre and, per class, the
box size (log pixels of the input). Peaks of the heat map (a 3 x 3 max-pool keeps local maxima) are the
detections, so no separate non-maximum suppression is needed.
"""
from __future__ import annotations

import math

import cv2
import numpy as np
import torch
from torch import nn
from torch.nn.utils.fusion import fuse_conv_bn_eval

from engine.perception import PixelBox

INPUT = 320   # network input, px (the 640 canvas halved)
STRIDE = 4    # output grid stride, input px


def _block(cin: int, cout: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, 3, stride, 1, bias=False), nn.BatchNorm2d(cout), nn.ReLU(inplace=True))


def _separable(channels: int) -> nn.Sequential:
    """Depthwise 3 x 3 then pointwise: the cheap block for the fine, stride-4 grid."""
    return nn.Sequential(nn.Conv2d(channels, channels, 3, 1, 1, groups=channels, bias=False),
                         nn.Conv2d(channels, channels, 1, bias=False), nn.BatchNorm2d(channels),
                         nn.ReLU(inplace=True))


class CenterNet(nn.Module):
    """Backbone to stride 32, a top-down path back to stride 4, then the three heads."""

    def __init__(self, classes: int, width: int = 16):
        super().__init__()
        w = width
        self.classes = classes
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
        with torch.no_grad():  # heat maps start near 1 % (CenterNet's prior), offsets and sizes near 0
            bias.zero_()
            bias[:classes] = -4.6

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        c4 = self.stem(x)
        c8 = self.down8(c4)
        c16 = self.down16(c8)
        c32 = self.down32(c16)
        up = nn.functional.interpolate
        p16 = self.smooth16(self.lat16(c16) + up(self.top(c32), scale_factor=2.0, mode="nearest"))
        p8 = self.smooth8(self.lat8(c8) + up(p16, scale_factor=2.0, mode="nearest"))
        p4 = self.smooth4(self.lat4(c4) + up(self.down_from8(p8), scale_factor=2.0, mode="nearest"))
        return self.head(p4)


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


def gaussian_sigma(w: float, h: float) -> float:
    """Heat-map spread (grid cells) for a box of w x h input px: a third of its smaller half-side,
    at least half a cell."""
    return max(0.5, min(w, h) / STRIDE / 6)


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


def loss(output: torch.Tensor, heat: torch.Tensor, reg: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """CenterNet's penalty-reduced focal loss on the heat maps plus L1 on offsets and log sizes."""
    nc = heat.shape[1]
    pred = output[:, :nc].sigmoid().clamp(1e-4, 1 - 1e-4)
    positive = heat.eq(1).float()
    pos_loss = torch.log(pred) * (1 - pred) ** 2 * positive
    neg_loss = torch.log(1 - pred) * pred ** 2 * (1 - heat) ** 4 * (1 - positive)
    n = positive.sum().clamp(min=1.0)
    focal = -(pos_loss.sum() + neg_loss.sum()) / n
    m = torch.cat([mask[:, :1].expand(-1, 2, -1, -1), mask[:, 1:].repeat_interleave(2, dim=1)], dim=1)
    l1 = nn.functional.l1_loss(output[:, nc:] * m, reg * m, reduction="sum") / mask[:, 0].sum().clamp(min=1.0)
    return focal + l1


def decode(output: torch.Tensor, threshold: float, top_k: int = 100) -> list[tuple[int, float, PixelBox]]:
    """Detections of one image's output (3 nc + 2, g, g) as (class, score, box in input px)."""
    nc = (output.shape[0] - 2) // 3
    heat = output[:nc].sigmoid()
    peaks = heat * (nn.functional.max_pool2d(heat[None], 3, 1, 1)[0] == heat)
    g = heat.shape[-1]
    scores, index = peaks.flatten().topk(min(top_k, peaks.numel()))
    out: list[tuple[int, float, PixelBox]] = []
    for score, i in zip(scores.tolist(), index.tolist(), strict=True):
        if score < threshold:
            break
        c, rest = divmod(i, g * g)
        iy, ix = divmod(rest, g)
        ox, oy = output[nc:nc + 2, iy, ix].tolist()
        lw, lh = output[nc + 2 + 2 * c:nc + 4 + 2 * c, iy, ix].tolist()
        cx, cy = (ix + ox) * STRIDE, (iy + oy) * STRIDE
        w, h = math.exp(min(lw, 8.0)), math.exp(min(lh, 8.0))
        out.append((c, score, (cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2)))
    return out
