"""Detector back-ends: the registry and its plugins, the ONNX back-end on a YOLO-layout model the
test writes, the oracle (labelled, noise model), the shipped torch detector on a rendered frame."""
from __future__ import annotations

from importlib.metadata import EntryPoint
from pathlib import Path

import numpy as np
import pytest
import torch

from egrap.perception.backends import make_detector
from egrap.perception.centernet import (
    FINE_STRIDE,
    INPUT,
    STRIDE,
    CenterNet,
    decode,
    encode,
    encode_fine,
    fine_classes,
)
from egrap.perception.letterbox import letterbox
from egrap.perception.onnx_detector import OnnxDetector
from egrap.perception.oracle import OracleDetector, OracleNoise
from egrap.perception.registry import ENTRY_POINT_GROUP, load_detector_registry
from egrap.perception.sim_views import label_map
from egrap.perception.torch_detector import WEIGHTS, TorchDetector
from egrap.perception.truth_boxes import truth_boxes
from engine.cell.loader import load_cell
from engine.errors import UsageError
from engine.pack.model import Pack
from engine.protocols.perception import Image, provenance
from sim.cameras import Frame
from sim.model import load_device_model
from sim.testbed import SimWorld
from tests.onnx_writer import yolo_layout_model

LidFrame = tuple[Frame, dict[int, str]]  # a rendered frame and its ground truth: body id -> label


@pytest.fixture(scope="module")
def lid_frame(hdd_pack: Pack) -> LidFrame:
    """An RGB-D frame of the Seagate model's lid layer from the scan height, with its ground truth."""
    with SimWorld(load_cell(), load_device_model("seagate", hdd_pack), seed=1) as world:
        world.move_tool("tooling", (0.0, -0.17, 0.26))
        return world.render("rgbd_camera"), label_map(world)


def test_registry_has_the_builtins_and_reports_every_bad_plugin() -> None:
    registry = load_detector_registry([
        EntryPoint("bright_spot", "tests.detector_plugin_samples:BrightSpotDetector", ENTRY_POINT_GROUP),
        EntryPoint("torch", "tests.detector_plugin_samples:BrightSpotDetector", ENTRY_POINT_GROUP),
        EntryPoint("ghost", "tests.no_such_module:Detector", ENTRY_POINT_GROUP),
        EntryPoint("odd", "tests.detector_plugin_samples:NOT_A_DETECTOR", ENTRY_POINT_GROUP),
    ])
    assert sorted(registry.detectors) == ["bright_spot", "onnx", "oracle", "torch"]
    assert registry.detectors["torch"] is TorchDetector  # the built-in keeps its name
    assert registry.problems[0] == ("detector 'torch' from plugin tests.detector_plugin_samples:BrightSpotDetector "
                                    "is ignored: the name is already taken by built-in")
    assert registry.problems[1].startswith("detector 'ghost' from plugin tests.no_such_module:Detector failed to "
                                           "load: ModuleNotFoundError")
    assert registry.problems[2].startswith("detector 'odd' from plugin tests.detector_plugin_samples:NOT_A_DETECTOR "
                                           "is not a Detector subclass")
    assert len(registry.problems) == 3
    spot = registry.get("bright_spot")()
    image = np.zeros((20, 30, 3), np.uint8)
    image[7, 11] = 255
    assert spot.detect(Image(image))[0].center == (11.0, 7.0)
    with pytest.raises(UsageError, match="no detector 'torh'; did you mean 'torch'"):
        registry.get("torh")


def _yolo_predictions() -> np.ndarray:
    """[1, 4 + 2, N] in canvas px: a screw box twice (NMS keeps the better), a lid, a weak screw."""
    rows = [  # cx, cy, w, h, score screw, score lid
        (100.0, 200.0, 20.0, 10.0, 0.90, 0.05),
        (101.0, 201.0, 20.0, 10.0, 0.80, 0.05),
        (320.0, 320.0, 200.0, 100.0, 0.10, 0.70),
        (500.0, 400.0, 10.0, 10.0, 0.10, 0.02),
    ]
    return np.asarray(rows, np.float32).T[None]


def test_onnx_detector_letterboxes_thresholds_and_suppresses(tmp_path: Path) -> None:
    model = tmp_path / "yolo.onnx"
    model.write_bytes(yolo_layout_model(_yolo_predictions()))
    detector = OnnxDetector(model, ["screw", "lid"])
    found = detector.detect(Image(np.zeros((480, 640, 3), np.uint8)))  # letterboxed: 80 px pad above
    assert [(d.label, round(d.confidence, 2)) for d in found] == [("screw", 0.9), ("lid", 0.7)]
    assert found[0].box == pytest.approx((90.0, 115.0, 110.0, 125.0))
    assert found[1].box == pytest.approx((220.0, 190.0, 420.0, 290.0))
    small = detector.detect(Image(np.zeros((240, 320, 3), np.uint8)))  # scaled by 2 into the canvas
    assert small[0].box == pytest.approx((45.0, 57.5, 55.0, 62.5))


def test_onnx_detector_refuses_a_label_map_that_does_not_fit(tmp_path: Path) -> None:
    model = tmp_path / "yolo.onnx"
    model.write_bytes(yolo_layout_model(_yolo_predictions()))
    with pytest.raises(UsageError, match=r"output shape \[1, 6, 4\] is not the YOLOv8/YOLO11 layout .* the 3 labels"):
        OnnxDetector(model, ["screw", "lid", "pcb"]).detect(Image(np.zeros((64, 64, 3), np.uint8)))
    with pytest.raises(UsageError, match="needs its model file"):
        make_detector("onnx", weights=model)


def test_oracle_is_the_truth_labelled_as_an_oracle(lid_frame: LidFrame) -> None:
    frame, labels = lid_frame
    oracle = OracleDetector(labels)
    truth = truth_boxes(frame.segmentation, labels)
    assert sorted(d.label for d in oracle.detect(frame)) == sorted(d.label for d in truth)
    assert sorted(d.label for d in truth).count("screw") == 7
    assert "oracle" in provenance(oracle) and "not a detector" in oracle.describe()
    assert "oracle" not in TorchDetector().describe()
    with pytest.raises(UsageError, match="needs a simulator frame with its segmentation"):
        oracle.detect(Image(frame.rgb))
    with pytest.raises(UsageError, match="runs only on simulated frames"):
        make_detector("oracle")


def test_oracle_noise_model(lid_frame: LidFrame) -> None:
    frame, labels = lid_frame
    truth = {d.label: d for d in truth_boxes(frame.segmentation, labels) if d.label == "lid"}
    noisy = OracleDetector(labels, OracleNoise(centre_px=2.0), seed=3).detect(frame)
    lid = next(d for d in noisy if d.label == "lid")
    shift = np.subtract(lid.center, truth["lid"].center)
    assert 0 < np.hypot(*shift) < 10
    assert OracleDetector(labels, OracleNoise(miss=1.0)).detect(frame) == []
    assert OracleNoise.parse("centre_px=1.5, miss=0.1") == OracleNoise(centre_px=1.5, miss=0.1)
    with pytest.raises(UsageError, match="expected name=value with name one of"):
        OracleNoise.parse("jitter=2")
    with pytest.raises(UsageError, match="miss must be between 0 and 1"):
        OracleNoise.parse("miss=2")


def test_shipped_torch_detector_is_small_and_finds_the_lid_layer(lid_frame: LidFrame) -> None:
    assert WEIGHTS.stat().st_size < 3 * 1024 * 1024
    frame, labels = lid_frame
    truth = [d for d in truth_boxes(frame.segmentation, labels) if d.label == "screw"]
    found = [d for d in TorchDetector().detect(frame) if d.label == "screw"]
    assert len(found) == len(truth) == 7
    for t in truth:
        nearest = min(np.hypot(*np.subtract(d.center, t.center)) for d in found)
        assert nearest < 3.0
    assert any(d.label == "lid" for d in TorchDetector().detect(frame))


def test_letterbox_maps_boxes_both_ways() -> None:
    canvas, fit = letterbox(np.zeros((480, 640, 3), np.uint8), 640)
    assert canvas.shape == (640, 640, 3) and (fit.pad_x, fit.pad_y, fit.scale) == (0.0, 80.0, 1.0)
    box = (10.0, 20.0, 30.0, 40.0)
    assert fit.to_image(fit.to_canvas(box)) == pytest.approx(box)
    assert canvas[0, 0].tolist() == [114, 114, 114] and canvas[80, 0].tolist() == [0, 0, 0]


def _network_like(boxes: np.ndarray, classes: np.ndarray, scores: list[float], nc: int,
                  fine: tuple[int, ...]) -> tuple[torch.Tensor, torch.Tensor]:
    """The outputs a well-trained network gives for these boxes (input px): each part's heat-map peak
    at its own score over its own spread, exact offsets and sizes, on both grids."""
    coarse = np.zeros((3 * nc + 2, INPUT // STRIDE, INPUT // STRIDE), np.float32)
    fine_out = np.zeros((5 * len(fine), INPUT // FINE_STRIDE, INPUT // FINE_STRIDE), np.float32)
    for box, c, s in zip(boxes, classes, scores, strict=True):
        heat, reg, _ = encode(box[None], np.array([c]), nc)
        coarse[:nc] = np.maximum(coarse[:nc], s * heat)
        coarse[nc:] += reg
        heat, reg, _ = encode_fine(box[None], np.array([c]), fine, INPUT)
        fine_out[:len(fine)] = np.maximum(fine_out[:len(fine)], s * heat)
        fine_out[len(fine):] += reg

    def logits(p: np.ndarray) -> np.ndarray:
        p = np.clip(p, 1e-6, 1 - 1e-6)
        return np.log(p / (1 - p))

    coarse[:nc], fine_out[:len(fine)] = logits(coarse[:nc]), logits(fine_out[:len(fine)])
    return torch.from_numpy(coarse), torch.from_numpy(fine_out)


def test_decoding_tells_apart_screws_10_canvas_px_apart() -> None:
    """The actuator's screws sit about 10 canvas px (5 input px) apart: on the stride-4 grid they fall
    in adjacent cells and the 3 x 3 peak search keeps one; the fine grid keeps both, each boxed at its
    own centre, while a large part with a centre of its own still comes from the coarse grid."""
    nc, screw, lid, fine = 10, 3, 1, (0, 2, 3, 7)
    boxes = np.array([[100.0, 100.0, 104.5, 104.5], [105.0, 100.0, 109.5, 104.5],  # 5 input px apart
                      [40.0, 150.0, 240.0, 290.0]], np.float32)
    classes = np.array([screw, screw, lid])
    coarse, fine_out = _network_like(boxes, classes, [0.9, 0.8, 0.95], nc, fine)
    found = decode(coarse, 0.3, fine_out, fine)
    assert sorted(c for c, _, _ in found) == [lid, screw, screw]
    for (x0, y0, x1, y1), c in zip(boxes, classes, strict=True):
        match = [b for k, _, b in found if k == c and abs((b[0] + b[2]) / 2 - (x0 + x1) / 2) < 0.01]
        assert len(match) == 1 and match[0] == pytest.approx((x0, y0, x1, y1), abs=0.01)
    assert [c for c, _, _ in decode(coarse, 0.3)] == [lid, screw]  # the coarse grid alone merges the two
    assert found == sorted(found, key=lambda d: -d[1])


def test_small_classes_go_on_the_fine_grid_and_old_weights_still_load(tmp_path: Path, lid_frame: LidFrame) -> None:
    sides = [np.array([5.0, 4.0, 6.0]), np.array([100.0, 120.0]), np.array([]), np.array([4.0, 30.0, 30.0])]
    assert fine_classes(sides) == (0,)  # a median under FINE_SIDE; a class never seen stays coarse
    with pytest.raises(ValueError, match="not distinct classes"):
        CenterNet(4, 4, (0, 4))
    names = ["screw", "lid"]
    model = CenterNet(len(names), 4)  # weights written before the fine grid: format 2, no fine classes
    torch.save({"format": "egrap-centernet-2", "names": names, "width": 4, "input": INPUT,
                "state": model.state_dict()}, tmp_path / "old.pt")
    old = TorchDetector(tmp_path / "old.pt", threshold=0.0)
    assert old.model.fine == () and old.labels == tuple(names)
    assert all(d.label in names for d in old.detect(lid_frame[0]))
