"""Data set export (YOLO layout, augmentations re-labelled from the segmentation), metrics, and a
tiny training run whose weights the torch back-end loads."""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from egrap.perception.augment import Augmentation, augment
from egrap.perception.evaluate import evaluate
from egrap.perception.metrics import Scored, average_precision, score
from egrap.perception.sim_views import View, device_label_map, label_map
from egrap.perception.torch_detector import TorchDetector
from egrap.perception.train import TrainSettings, train
from egrap.perception.truth_boxes import truth_boxes
from egrap.perception.yolo_dataset import CANVAS, DatasetWriter, read_dataset
from engine.cell.loader import load_cell
from engine.errors import UsageError
from engine.pack.model import Pack
from sim.model import load_device_model
from sim.testbed import SimWorld


@pytest.fixture(scope="module")
def views(hdd_pack: Pack) -> list[View]:
    out = []
    with SimWorld(load_cell(), load_device_model("samsung", hdd_pack), seed=4) as world:
        labels = label_map(world)
        for tip in ((0.0, -0.17, 0.26), (0.03, -0.2, 0.3)):
            world.move_tool("tooling", tip)
            out.append(View("samsung", world.render("rgbd_camera"), labels, "start"))
    return out


def test_dataset_is_in_the_yolo_layout(tmp_path: Path, views: list[View], hdd_pack: Pack) -> None:
    writer = DatasetWriter(tmp_path, list(hdd_pack.labels), 0, augmented=2, val_fraction=0.0)
    for view in views:
        writer.write(view)
    assert writer.finish("simulated: test") == {"train": 6, "val": 0}
    names, samples = read_dataset(tmp_path)
    assert names == list(hdd_pack.labels) and len(samples) == 6
    assert sorted(p.name for p in (tmp_path / "labels" / "train").iterdir())[:3] == [
        "samsung_000000_0.txt", "samsung_000000_1.txt", "samsung_000000_2.txt"]
    rows = np.loadtxt(tmp_path / "labels" / "train" / "samsung_000000_0.txt", ndmin=2)
    assert ((rows[:, 1:] >= 0) & (rows[:, 1:] <= 1)).all()
    truth = truth_boxes(views[0].frame.segmentation, views[0].label_of_body)
    plain = samples[0]
    assert sorted(names[c] for c in plain.classes) == sorted(d.label for d in truth)
    lid = next(d for d in truth if d.label == "lid")
    got = plain.boxes[list(plain.classes).index(names.index("lid"))]
    assert got == pytest.approx(np.add(lid.box, (0, 80, 0, 80)), abs=0.01)  # letterboxed: 80 px pad above
    with pytest.raises(UsageError, match=r"no data\.yaml: not a YOLO data set"):
        read_dataset(tmp_path / "images")


@pytest.mark.parametrize("family", ["../escape", "/tmp/elsewhere/model.yaml", "..", "a\\b"])
def test_the_writer_refuses_a_family_that_would_write_outside_its_folder(tmp_path: Path, views: list[View],
                                                                         hdd_pack: Pack, family: str) -> None:
    out = tmp_path / "out"
    writer = DatasetWriter(out, list(hdd_pack.labels), 0, augmented=0, val_fraction=0.0)
    with pytest.raises(UsageError, match="a family is a plain name"):
        writer.write(replace(views[0], family=family))
    assert [p.name for p in tmp_path.iterdir()] == ["out"]
    assert not [p for p in out.rglob("*") if p.is_file()]


def test_only_the_parts_still_in_the_device_are_labelled(hdd_pack: Pack) -> None:
    with SimWorld(load_cell(), load_device_model("samsung", hdd_pack), seed=4) as world:
        everything = label_map(world)
        assert device_label_map(world) == everything  # nothing taken off yet
        screws = sorted(p for p, part in world.model.parts.items() if part.label == "screw")[:2]
        for part in screws:
            world.put_in_bin(part, "screws")
        binned = {world.body_of[p] for p in screws}
        labelled = device_label_map(world)
        assert binned <= set(label_map(world)) and binned.isdisjoint(labelled)
        assert labelled == {b: label for b, label in everything.items() if b not in binned}


def test_augmentations_stay_in_the_papers_ranges(views: list[View]) -> None:
    canvas = np.full((CANVAS, CANVAS, 3), 114, np.uint8)
    canvas[80:560] = views[0].frame.rgb
    seg = np.full((CANVAS, CANVAS), -1, np.int32)
    seg[80:560] = views[0].frame.segmentation
    rng = np.random.default_rng(5)
    flips_only = Augmentation(0.0, 0.0, 0.0, 0.0, 0.0)
    seen = set()
    for _ in range(12):
        image, ids = augment(canvas, seg, rng, flips_only)
        match = [k for k, f in enumerate((canvas, canvas[:, ::-1], canvas[::-1], canvas[::-1, ::-1]))
                 if np.array_equal(image, f)]
        assert len(match) == 1
        seen.add(match[0])
        assert np.array_equal(ids, (seg, seg[:, ::-1], seg[::-1], seg[::-1, ::-1])[match[0]])
    assert seen == {0, 1, 2, 3}
    image, ids = augment(canvas, seg, rng, Augmentation(0.0, 0.0, 0.0, 0.0, 0.0097))
    flipped = [f for f in (canvas, canvas[:, ::-1], canvas[::-1], canvas[::-1, ::-1]) if np.array_equal(
        np.asarray([f[0, 0]]), np.asarray([image[0, 0]]))]
    changed = min(float((f != image).any(axis=2).mean()) for f in flipped)
    assert changed <= 0.0097
    image, ids = augment(canvas, seg, rng)  # every augmentation: the parts near the middle stay labelled
    before = {d.label for d in truth_boxes(seg, views[0].label_of_body)}
    assert {d.label for d in truth_boxes(ids, views[0].label_of_body)} == before
    assert 0.75 < image.mean() / canvas.mean() < 1.25


def _scored(pred: Sequence[tuple[float, ...]], truth: Sequence[tuple[float, ...]]) -> Scored:
    p = np.array([b[:4] for b in pred]).reshape(-1, 4)
    return Scored(p, np.array([int(b[4]) for b in pred], dtype=int), np.array([b[5] for b in pred]),
                  np.array([b[:4] for b in truth]).reshape(-1, 4), np.array([int(b[4]) for b in truth]))


def test_metrics_count_hits_misses_and_centre_errors() -> None:
    truth = [(0, 0, 10, 10, 0), (20, 20, 30, 30, 0), (50, 50, 90, 70, 1)]
    perfect = score([_scored([(*t, 0.9) for t in truth], truth)], ["screw", "lid"])
    assert (perfect.precision, perfect.recall, perfect.map50, perfect.localisation_px) == (1.0, 1.0, 1.0, 0.0)
    pred = [(1, 0, 11, 10, 0, 0.9), (20, 23, 30, 33, 0, 0.8),  # hits, 1 px and 3 px off
            (60, 60, 70, 70, 0, 0.95),                         # a false screw, ranked first
            (50, 50, 90, 70, 0, 0.5)]                          # the lid as a screw: wrong class
    m = score([_scored(pred, truth)], ["screw", "lid"])
    assert m.precision == pytest.approx(2 / 4) and m.recall == pytest.approx(2 / 3)
    assert m.localisation_px == pytest.approx(2.0)
    assert m.per_class_ap["lid"] == 0.0
    assert m.per_class_ap["screw"] == pytest.approx(2 / 3)  # the precision envelope: 2/3 at both recalls
    assert average_precision([], 3) == 0.0


@pytest.mark.slow
def test_tiny_training_writes_weights_the_detector_loads(tmp_path: Path, views: list[View], hdd_pack: Pack) -> None:
    data = tmp_path / "data"
    writer = DatasetWriter(data, list(hdd_pack.labels), 0, augmented=1, val_fraction=0.0)
    for view in views:
        writer.write(view)
    writer.finish("simulated: test")
    losses: list[float] = []

    def report(line: str) -> None:
        if line.startswith("epoch"):
            losses.append(float(line.split("loss ")[1].split(",")[0]))

    weights = tmp_path / "w.pt"
    train([data], weights, TrainSettings(epochs=6, batch=2, seed=1), report)
    assert len(losses) == 6 and losses[-1] < losses[0]
    detector = TorchDetector(weights)
    assert detector.labels == tuple(hdd_pack.labels)
    labels = list(hdd_pack.labels)  # the lid's screws are learnt on the fine grid, the lid on the coarse one
    assert labels.index("screw") in detector.model.fine and labels.index("lid") not in detector.model.fine
    metrics = evaluate(detector, [data])
    assert set(metrics) == {"samsung", "all"} and metrics["all"].images == 4
    with pytest.raises(UsageError, match="not a weights file"):
        (tmp_path / "bad.pt").write_text("no")
        TorchDetector(tmp_path / "bad.pt")
    lines: list[str] = []
    train([data], tmp_path / "timed.pt", TrainSettings(epochs=10_000, batch=2, seed=1, time_limit_s=1.0), lines.append)
    assert lines[-1].startswith("time limit 1 s reached after ")  # mid-run, not after 10,000 epochs
    assert TorchDetector(tmp_path / "timed.pt").labels == tuple(hdd_pack.labels)
