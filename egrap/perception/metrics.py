"""Detection metrics as the paper reports them: precision, recall, mAP@0.5 and the mean 2D
localisation error (px between the centres of matched boxes), from per-image predictions and truth."""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

IOU_MATCH = 0.5


@dataclass(frozen=True, slots=True)
class Scored:
    """Predictions and truth of one image: boxes (n, 4) x0 y0 x1 y1, classes, scores."""

    pred_boxes: np.ndarray
    pred_classes: np.ndarray
    pred_scores: np.ndarray
    true_boxes: np.ndarray
    true_classes: np.ndarray


@dataclass(frozen=True, slots=True)
class Metrics:
    images: int
    instances: int
    precision: float
    recall: float
    map50: float
    localisation_px: float
    per_class_ap: dict[str, float]


def iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of every box in ``a`` (n, 4) with every box in ``b`` (m, 4)."""
    lo = np.maximum(a[:, None, :2], b[None, :, :2])
    hi = np.minimum(a[:, None, 2:], b[None, :, 2:])
    inter = np.prod(np.clip(hi - lo, 0, None), axis=2)
    area_a = np.prod(a[:, 2:] - a[:, :2], axis=1)
    area_b = np.prod(b[:, 2:] - b[:, :2], axis=1)
    return inter / np.maximum(area_a[:, None] + area_b[None, :] - inter, 1e-9)


def _match(image: Scored, c: int) -> tuple[list[tuple[float, bool]], list[float], int]:
    """(score, is true positive) per prediction of class ``c``, centre errors of the matches, truth count."""
    p = np.nonzero(image.pred_classes == c)[0]
    t = np.nonzero(image.true_classes == c)[0]
    p = p[np.argsort(-image.pred_scores[p], kind="stable")]
    overlaps = iou(image.pred_boxes[p], image.true_boxes[t]) if len(p) and len(t) else np.zeros((len(p), len(t)))
    taken = np.zeros(len(t), bool)
    marks, errors = [], []
    for row, i in enumerate(p):
        candidates = np.where(~taken, overlaps[row], -1.0) if len(t) else np.zeros(0)
        j = int(np.argmax(candidates)) if len(t) else -1
        hit = j >= 0 and candidates[j] >= IOU_MATCH
        if hit:
            taken[j] = True
            pc = (image.pred_boxes[i, :2] + image.pred_boxes[i, 2:]) / 2
            tc = (image.true_boxes[t[j], :2] + image.true_boxes[t[j], 2:]) / 2
            errors.append(float(np.linalg.norm(pc - tc)))
        marks.append((float(image.pred_scores[i]), bool(hit)))
    return marks, errors, len(t)


def average_precision(marks: Sequence[tuple[float, bool]], truths: int) -> float:
    """Area under the precision envelope of the ranked predictions (all-point interpolation)."""
    if truths == 0:
        return float("nan")
    ranked = sorted(marks, key=lambda m: -m[0])
    hits = np.cumsum([m[1] for m in ranked]) if ranked else np.zeros(0)
    recall = np.concatenate([[0.0], hits / truths, [1.0]]) if ranked else np.array([0.0, 1.0])
    precision = np.concatenate([[1.0], hits / np.arange(1, len(ranked) + 1), [0.0]]) if ranked \
        else np.array([1.0, 0.0])
    precision = np.maximum.accumulate(precision[::-1])[::-1]
    return float(np.sum((recall[1:] - recall[:-1]) * precision[1:]))


def score(images: Sequence[Scored], names: Sequence[str]) -> Metrics:
    """Metrics over ``images`` (predictions above the detector's own threshold)."""
    tp = fp = truths = 0
    errors: list[float] = []
    aps: dict[str, float] = {}
    for c, name in enumerate(names):
        marks: list[tuple[float, bool]] = []
        count = 0
        for image in images:
            m, e, n = _match(image, c)
            marks += m
            errors += e
            count += n
        if count:
            aps[name] = average_precision(marks, count)
        tp += sum(hit for _, hit in marks)
        fp += sum(not hit for _, hit in marks)
        truths += count
    return Metrics(len(images), truths, tp / max(tp + fp, 1), tp / max(truths, 1),
                   float(np.mean(list(aps.values()))) if aps else float("nan"),
                   float(np.mean(errors)) if errors else float("nan"), aps)
