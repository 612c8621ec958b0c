"""Camera frames: sizes, intrinsics, poses that project the world where it is seen, metric depth."""
from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
import pytest

from engine.cell.loader import load_cell
from engine.cell.model import Cell
from engine.geometry import Vec3
from engine.pack.model import Pack
from sim.cameras import MAX_DEFOCUS_RADIUS, Frame, Window
from sim.faults import SimFaults
from sim.model import DeviceModel, load_device_model
from sim.testbed import SimWorld


@pytest.fixture(scope="module")
def cell() -> Cell:
    return load_cell()


@pytest.fixture(scope="module")
def model(hdd_pack: Pack) -> DeviceModel:
    return load_device_model("western_digital", hdd_pack)


def _project(frame: Frame, point: Vec3) -> tuple[int, int, float]:
    world_to_camera = np.linalg.inv(frame.camera_to_world)
    x, y, z = (world_to_camera @ np.append(point, 1.0))[:3]
    u, v, _ = frame.intrinsics @ np.array([x / z, y / z, 1.0])
    return round(u), round(v), float(z)


def test_rgbd_frame_shapes_intrinsics_and_metric_depth(cell: Cell, model: DeviceModel) -> None:
    with SimWorld(cell, model, seed=2) as world:
        world.move_tool("tooling", (0.0, -0.20, 0.30))
        frame = world.render("rgbd_camera")
        screw = world.part_position("lid_screw_5")
        lid_body = world.body_of["lid"]
        screw_body = world.body_of["lid_screw_5"]
    assert frame.rgb.shape == (480, 640, 3) and frame.rgb.dtype == np.uint8
    assert frame.depth is not None and frame.depth.shape == (480, 640) and frame.depth.dtype == np.float32
    fx = 320 / math.tan(math.radians(69.4 / 2))
    assert frame.intrinsics[0, 0] == pytest.approx(fx) and frame.intrinsics[1, 1] == pytest.approx(fx)
    assert frame.intrinsics[0, 2] == pytest.approx(319.5) and frame.intrinsics[1, 2] == pytest.approx(239.5)
    assert screw is not None
    u, v, _ = _project(frame, screw)
    assert 0 <= u < 640 and 0 <= v < 480
    assert screw_body in frame.segmentation[v - 2:v + 3, u - 2:u + 3]
    lid = frame.segmentation == lid_body
    assert lid.mean() > 0.05
    # depth on the lid: the z of each lid pixel's ray meeting the lid plane, within the sensor noise
    vs, us = np.nonzero(lid & (frame.depth > 0))
    rays = np.linalg.inv(frame.intrinsics) @ np.vstack([us, vs, np.ones_like(us)])
    rotation, eye = frame.camera_to_world[:3, :3], frame.camera_to_world[:3, 3]
    world_rays = rotation @ rays
    top = model.parts["lid"].center[2] + model.parts["lid"].size[2] / 2
    expected = (top - eye[2]) / world_rays[2]
    assert np.median(np.abs(frame.depth[vs, us] - expected)) < 0.002
    dropout = (frame.depth[lid] == 0).mean()
    assert 0.15 < dropout < 0.35  # stainless steel lid: about a quarter of the pattern lost


def _signed_depth_error(frame: Frame, body: int, top: float) -> float:
    """Median over ``body``'s pixels of how much nearer the camera the frame's depth puts it than the
    horizontal plane z = ``top`` (m): 0 for a face drawn where it is."""
    assert frame.depth is not None
    vs, us = np.nonzero((frame.segmentation == body) & (frame.depth > 0))
    rays = np.linalg.inv(frame.intrinsics) @ np.vstack([us, vs, np.ones_like(us)])
    world_rays = frame.camera_to_world[:3, :3] @ rays
    expected = (top - frame.camera_to_world[2, 3]) / world_rays[2]
    return float(np.median(expected - frame.depth[vs, us]))


def test_round_parts_are_drawn_where_their_bodies_are(cell: Cell, model: DeviceModel) -> None:
    """A screw head's top face in the depth where its body ends, within a fifth of a millimetre, and its
    outline as big as the head (pybullet's own visual cylinder is drawn about 0.9 mm taller and wider)."""
    with SimWorld(cell, model, seed=2) as world:
        part = model.parts["lid_screw_5"]
        centre = np.asarray(world.part_position("lid_screw_5"))
        top = centre[2] + part.size[2] / 2
        world.move_tool("tooling", (centre[0], centre[1] - 0.13, 0.22))
        frame = world.render("rgbd_camera")
        body = world.body_of["lid_screw_5"]
    assert abs(_signed_depth_error(frame, body, top)) < 0.0002
    around = np.linspace(0.0, 2 * np.pi, 64, endpoint=False)
    radius = part.size[0] / 2
    rim = [(centre[0] + radius * math.cos(a), centre[1] + radius * math.sin(a), top) for a in around]
    outline = np.zeros(frame.segmentation.shape, np.uint8)
    cv2.fillPoly(outline, [np.array([_project(frame, p)[:2] for p in rim], np.int32)], 1)
    drawn = float((frame.segmentation == body).sum())
    assert 0.8 < drawn / outline.sum() < 1.2


def test_depth_noise_grows_with_distance(cell: Cell, model: DeviceModel) -> None:
    spread = []
    with SimWorld(cell, model, seed=2) as world:
        for height in (0.25, 0.55):
            world.move_tool("tooling", (0.0, -0.20, height))
            frame = world.render("rgbd_camera")
            assert frame.depth is not None
            lid = (frame.segmentation == world.body_of["lid"]) & (frame.depth > 0)
            rows = np.nonzero(lid.any(axis=1))[0]
            row = rows[len(rows) // 2]
            values = frame.depth[row][lid[row]]
            spread.append(float(np.std(np.diff(values))))
    assert spread[1] > 2 * spread[0]


def test_micro_camera_frame_and_dim_light(cell: Cell, model: DeviceModel) -> None:
    with SimWorld(cell, model, seed=2) as world:
        screw = world.part_position("lid_screw_1")
        assert screw is not None
        world.move_tool("tooling", (screw[0], screw[1], screw[2] + 0.02))
        frame = world.render("micro_camera")
        dim = world.render("micro_camera", light=0.1)
    assert frame.rgb.shape == (480, 640, 3) and frame.depth is None
    assert frame.intrinsics[0, 0] == pytest.approx(320 / math.tan(math.radians(67 / 2)))
    u, v, z = _project(frame, screw)
    assert abs(u - 319.5) < 40 and abs(v - 239.5) < 40  # aimed at the screw under the bit
    assert 0.03 <= z <= 0.10  # inside the focus range
    assert dim.rgb.mean() < 0.4 * frame.rgb.mean()


def test_reflections_fault_flares_the_frame(cell: Cell, model: DeviceModel) -> None:
    with SimWorld(cell, model, seed=2, faults=SimFaults.parse(["reflections=1"])) as world:
        world.move_tool("tooling", (0.0, -0.20, 0.30))
        frame = world.render("rgbd_camera")
    assert (frame.rgb == 255).all(axis=2).mean() > 0.02


@pytest.mark.parametrize("faults,blurred", [([], False), (["reflections=1"], True)])
def test_a_window_renders_the_full_frames_pixels(cell: Cell, model: DeviceModel, faults: list[str],
                                                 blurred: bool) -> None:
    """A centred window is the full frame's crop, pixel for pixel (flared or not), seen through the
    same camera with K shifted to the window; blurred out of focus, so is its centre, inside the
    widest blur's margin."""
    with SimWorld(cell, model, seed=2, faults=SimFaults.parse(faults)) as world:
        if blurred:  # a focus range the bit's distance misses: the widest blur
            spec = world.cameras["micro_camera"]
            world.cameras["micro_camera"] = dataclasses.replace(spec, focus=(1.0, 2.0))
        screw = world.part_position("lid_screw_1")
        assert screw is not None
        world.move_tool("tooling", (screw[0] + 0.001, screw[1], screw[2] + 0.02))
        state = world.rng.bit_generator.state
        full = world.render("micro_camera")
        world.rng.bit_generator.state = state  # the same draws for the flare
        window = Window.centred(world.cameras["micro_camera"], 144)
        part = world.render("micro_camera", window=window)
    rows, cols = slice(window.top, window.top + 144), slice(window.left, window.left + 144)
    assert (window.left, window.top) == (248, 168) and part.rgb.shape == (144, 144, 3)
    margin = MAX_DEFOCUS_RADIUS if blurred else 0
    inner = (slice(margin, 144 - margin), slice(margin, 144 - margin))
    difference = np.abs(part.rgb[inner].astype(int) - full.rgb[rows, cols][inner])
    assert difference.max() <= (1 if blurred else 0)  # the blur's float sums round a level apart at most
    assert np.array_equal(part.segmentation, full.segmentation[rows, cols])
    if faults:
        assert (part.rgb == 255).all(axis=2).any()  # the flare shows in the window too
    u, v, _ = _project(full, screw)
    u_window, v_window, _ = _project(part, screw)
    assert (u_window, v_window) == (u - window.left, v - window.top)


def test_depth_drop_out_by_body_is_that_of_a_mask_per_body_for_any_id() -> None:
    """The drop-out chance looked up by body id is the one a mask per listed body gives: the background
    (-1) and an unlisted body keep their depth's chance 0, an id far past the listed ones (a link index
    in its high bits, as pybullet writes with ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX) too, and the
    table stays the size of the listed ids."""
    from sim.cameras import _dropout_table, _sensor_depth
    big = 3 + (5 << 24)
    body = np.array([[-1, 0, 1, 2], [3, 7, big, np.iinfo(np.int32).max]], dtype=np.int32)
    dropout_of = {1: 0.5, 3: 0.9, 2: 0.0, 9: 0.4, -1: 0.0}
    for glare in (False, True):
        assert len(_dropout_table(dropout_of, glare)) == 12  # ids -1..9 and the 0 past them
        z = np.full(body.shape, 0.5, dtype=np.float32)
        got = _sensor_depth(z, body, np.random.default_rng(4), dropout_of, glare)
        want = _reference_sensor_depth(z, body, np.random.default_rng(4), dropout_of, glare)  # same draws
        np.testing.assert_array_equal(got, want)
    always = {-1: 1.0, 7: 1.0}
    lost = _sensor_depth(np.full(body.shape, 0.5, dtype=np.float32), body, np.random.default_rng(0), always, False)
    assert (lost == 0).tolist() == np.isin(body, [-1, 7]).tolist()


def _reference_sensor_depth(z: np.ndarray, body: np.ndarray, rng: np.random.Generator,
                            dropout_of: dict[int, float], glare: bool) -> np.ndarray:
    """The drop-out as it was: a mask per listed body."""
    from sim.cameras import DEPTH_NOISE_PER_M2, DEPTH_RANGE
    z = z + rng.normal(0.0, 1.0, z.shape).astype(np.float32) * DEPTH_NOISE_PER_M2 * z * z
    chance = np.zeros(z.shape, dtype=np.float32)
    for body_id, p in dropout_of.items():
        if p > 0:
            chance[body == body_id] = min(1.0, p * (3.0 if glare else 1.0))
    lost = rng.random(z.shape) < chance
    lost |= (z < DEPTH_RANGE[0]) | (z > DEPTH_RANGE[1]) | ~np.isfinite(z)
    z[lost] = 0.0
    return z


def test_painting_the_background_sets_the_masked_pixels_only() -> None:
    """The bench's colour goes on exactly the pixels the mask marks, all three channels, as a
    store a channel at a time would put it; the other pixels keep their bytes."""
    from sim.cameras import _paint
    rng = np.random.default_rng(1)
    rgb = rng.integers(0, 256, (5, 7, 3), dtype=np.uint8)
    where = rng.random((5, 7)) < 0.5
    colour = np.array([140, 128, 108], dtype=np.uint8)
    want = rgb.copy()
    want[where] = colour
    _paint(rgb, where, colour)
    np.testing.assert_array_equal(rgb, want)
