"""The onnx detector on a model as a user brings one: a YOLOv8-shaped network (convolutions down to
a stride-32 grid, a box and a class head, the boxes decoded against the grid's anchors into the
``[1, 4 + nc, N]`` layout) exported by ``torch.onnx.export`` at a current opset, read by OpenCV.

The network's weights are set by hand so that what it sees decides what it finds: the first
convolution takes each 32 x 32 cell's mean brightness, the class head turns a bright cell into a
confident ``lid`` (and nothing else), and the box head puts a 96 x 96 px box on the cell's centre."""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest
import torch
from torch import nn

from egrap.perception.onnx_detector import OnnxDetector

pytestmark = pytest.mark.slow  # torch's ONNX exporter traces the network: seconds

LABELS = ("screw", "lid", "pcb")
SIZE, STRIDE, BOX_PX = 640, 32, 96.0


class YoloShaped(nn.Module):
    """Backbone to a stride-32 grid, box and class heads, YOLOv8's decode: [1, 4 + nc, N]."""

    def __init__(self, classes: int) -> None:
        super().__init__()
        self.cell_mean = nn.Conv2d(3, 1, STRIDE, STRIDE)
        self.box = nn.Conv2d(1, 4, 1)
        self.cls = nn.Conv2d(1, classes, 1)
        cells = SIZE // STRIDE
        ys, xs = torch.meshgrid(torch.arange(cells), torch.arange(cells), indexing="ij")
        self.register_buffer("anchors", torch.stack([xs, ys]).reshape(2, -1).float() + 0.5)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        features = torch.relu(self.cell_mean(images))
        box = self.box(features).flatten(2)
        scores = self.cls(features).flatten(2).sigmoid()
        centre = (self.anchors + box[:, :2].tanh()) * STRIDE
        extent = box[:, 2:].exp() * STRIDE
        return torch.cat([centre, extent, scores], 1)


def _bright_cell_finds_a_lid(model: YoloShaped) -> YoloShaped:
    side = math.log(BOX_PX / STRIDE)
    with torch.no_grad():
        _set(model.cell_mean.weight, torch.full((1, 3, STRIDE, STRIDE), 1.0 / (3 * STRIDE * STRIDE)))  # 0..1
        _set(model.cell_mean.bias, torch.zeros(1))
        _set(model.box.weight, torch.zeros(4, 1, 1, 1))
        _set(model.box.bias, torch.tensor([0.0, 0.0, side, side]))
        _set(model.cls.weight, torch.tensor([-20.0, 20.0, -20.0]).reshape(3, 1, 1, 1))
        _set(model.cls.bias, torch.full((3,), -15.0))  # grey padding (0.45) and dark cells: no class; white: lid
    return model.eval()


def _set(parameter: torch.Tensor | None, value: torch.Tensor) -> None:
    assert parameter is not None
    parameter.copy_(value)


@pytest.fixture(scope="module")
def exported(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("onnx") / "yolo_shaped.onnx"
    torch.onnx.export(_bright_cell_finds_a_lid(YoloShaped(len(LABELS))), (torch.rand(1, 3, SIZE, SIZE),), path,
                      opset_version=18, input_names=["images"], output_names=["output0"])
    return path


@dataclass(frozen=True)
class Frame:
    rgb: np.ndarray


def _frame_with_white(x0: int, y0: int) -> Frame:
    """A black 640 x 480 frame (letterboxed with 80 px above: a grid cell starts at a frame row
    32 k + 16) with one white 32 px square at (x0, y0)."""
    rgb = np.zeros((480, 640, 3), np.uint8)
    rgb[y0:y0 + STRIDE, x0:x0 + STRIDE] = 255
    return Frame(rgb)


def test_an_exported_yolo_network_finds_what_it_sees_where_it_sees_it(exported: Path) -> None:
    detector = OnnxDetector(exported, LABELS)
    assert detector.detect(Frame(np.zeros((480, 640, 3), np.uint8))) == []
    (found,) = detector.detect(_frame_with_white(320, 176))  # canvas row 256: a grid cell
    assert found.label == "lid" and found.confidence > 0.99
    assert found.box == pytest.approx((288.0, 144.0, 384.0, 240.0), abs=0.01)  # 96 px on the cell's centre


def test_a_box_that_reaches_past_the_frame_is_cut_to_it(exported: Path) -> None:
    detector = OnnxDetector(exported, LABELS)
    (corner,) = detector.detect(_frame_with_white(608, 16))  # by the top right corner: its box reaches 32 px
    assert corner.box == pytest.approx((576.0, 0.0, 640.0, 80.0), abs=0.01)  # past the right edge, 16 above
