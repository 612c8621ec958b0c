"""The bench's Table 1: a detector scored on views rendered for a trial's device and seed.

A fresh world of the trial's device (the trial's seed) is shown to the eye-in-hand camera layer by
layer: ``views`` random views (pose and light from the seed) with every part of the earlier layers
taken out (each straight into its bin, the device turned over for a layer of the other side), so
every layer's parts are seen as a teardown meets them. Each frame's truth is the segmentation's
visible boxes (``egrap.perception.truth_boxes``) of the parts still in the device; a detection of a
part already out (in a bin, lying loose) is left out of the scoring (``egrap.perception.metrics``).
"""
from __future__ import annotations

from typing import Any

import numpy as np

from egrap.perception.backends import make_detector
from egrap.perception.metrics import IOU_MATCH, Scored, iou
from egrap.perception.sim_views import exposed_layers, label_map, random_view
from egrap.perception.truth_boxes import truth_boxes
from engine.cell.loader import load_cell
from engine.pack.loader import load_pack
from engine.protocols.perception import Detection
from sim.model import load_device_model
from sim.testbed import SimWorld
from sim.world import SimSettings

MAX_TRIES = 5  # random poses tried per wanted view (a pose out of reach gives none)


def detection_views(pack_name: str, cell_name: str, device: str, seed: int, views: int,
                    detector_name: str) -> dict[str, Any]:
    """Per image of the trial's views: the detector's boxes and the truth (JSON-ready), with the
    detector's description and whether it is an oracle."""
    pack, cell = load_pack(pack_name), load_cell(cell_name)
    names = list(pack.labels)
    index = {n: i for i, n in enumerate(names)}
    rng = np.random.default_rng(seed)
    images: list[dict[str, Any]] = []
    with SimWorld(cell, load_device_model(device, pack), seed=seed, settings=SimSettings(render_frames=False)) as world:
        labels = label_map(world)
        detector = make_detector(detector_name, label_of_body=labels, seed=seed)
        for layer in exposed_layers(world, pack):
            for _ in range(views):
                frame = next((f for f in (random_view(world, rng) for _ in range(MAX_TRIES)) if f is not None), None)
                if frame is None:
                    continue
                inside = {b: label for b, label in labels.items() if world.location(world.part_of[b]) == "device"}
                truth = truth_boxes(frame.segmentation, inside)
                away = truth_boxes(frame.segmentation, {b: n for b, n in labels.items() if b not in inside})
                found = _off_the_device([d for d in detector.detect(frame) if d.label in index], truth, away)
                images.append({"layer": layer.name,
                               "pred": [[*d.box, index[d.label], d.confidence] for d in found],
                               "true": [[*t.box, index[t.label]] for t in truth]})
    return {"detector": detector.describe(), "oracle": detector.oracle, "classes": names, "images": images}


def _off_the_device(found: list[Detection], truth: list[Detection], away: list[Detection]) -> list[Detection]:
    """The detections less those of parts already out of the device (in a bin, lying loose):
    right, but not what the device's table scores."""
    if not found or not away:
        return found
    boxes = np.array([d.box for d in found])
    near_away = iou(boxes, np.array([a.box for a in away])).max(axis=1)
    near_truth = iou(boxes, np.array([t.box for t in truth])).max(axis=1) if truth else np.zeros(len(found))
    return [d for d, a, t in zip(found, near_away, near_truth, strict=True) if not (a >= IOU_MATCH and a > t)]


def scored(images: list[dict[str, Any]]) -> list[Scored]:
    """The JSON images back as ``metrics.Scored``."""
    out = []
    for image in images:
        pred = np.array(image["pred"], dtype=float).reshape(-1, 6)
        true = np.array(image["true"], dtype=float).reshape(-1, 5)
        out.append(Scored(pred[:, :4], pred[:, 4].astype(int), pred[:, 5], true[:, :4], true[:, 4].astype(int)))
    return out
