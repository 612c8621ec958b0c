"""Fine alignment on the micro-camera frame, against the sim's truth: a tool a few millimetres off a
lid screw is brought within the capture tolerance; a view with no head in it gives no correction;
the world's align step measuring from the frames (the recess locator) engages a screw whose coarse
pose is several millimetres off, where coarse-only cams out; heads lighter than what they stand on
(the platter clamp's, the board's after the flip) and heads in a row are measured as well."""
from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import replace
from types import MappingProxyType

import numpy as np
import pytest

from egrap.perception.fine_align import MicroCameraLocator, align, bit_outline, correction
from egrap.perception.sim_views import exposed_layers
from engine.actions.factory import ActionFactory
from engine.cell.loader import load_cell
from engine.pack.model import Pack
from engine.scene.model import PartInstance
from sim.cameras import Frame, Window
from sim.events import SimEvent
from sim.model import load_device_model
from sim.testbed import SimWorld
from sim.world import SimSettings
from tests.conftest import screw_variant


@pytest.fixture(scope="module")
def world(hdd_pack: Pack) -> Iterator[SimWorld]:
    with SimWorld(load_cell(), load_device_model("seagate", hdd_pack), seed=0) as w:
        yield w


def _head_top(world: SimWorld, screw: str) -> tuple[np.ndarray, float]:
    centre = np.array(world.part_position(screw))
    return centre, float(centre[2] + world.model.parts[screw].size[2] / 2)


@pytest.mark.parametrize("screw, start", [("lid_screw_5", (0.0025, 0.0015)), ("lid_screw_6", (-0.002, 0.002)),
                                          ("lid_screw_5", (-0.003, -0.001))])
def test_alignment_brings_a_coarse_pose_within_capture(world: SimWorld, screw: str, start: tuple[float, float]) -> None:
    centre, top = _head_top(world, screw)
    world.move_tool("tooling", (centre[0] + start[0], centre[1] + start[1], top + 0.02))

    def frame_at() -> tuple[Frame, np.ndarray]:
        return world.render("micro_camera"), np.array(world.tool_tip("tooling"))

    def move(shift: np.ndarray) -> None:
        tip = world.tool_tip("tooling")
        world.move_tool("tooling", (tip[0] + shift[0], tip[1] + shift[1], tip[2]))

    result = align(frame_at, move, top, tolerance=0.0003, tries=6)
    assert result.aligned and result.iterations >= 2  # it had to move at least once
    off = np.hypot(*(np.array(world.tool_tip("tooling"))[:2] - centre[:2]))  # the world's truth
    assert off <= screw_variant(world.model.parts[screw]).capture_tolerance
    assert off < 0.0003


@pytest.mark.slow
def test_the_measured_offset_matches_the_truth(world: SimWorld) -> None:
    centre, top = _head_top(world, "lid_screw_5")
    for dx, dy in ((0.0, 0.0), (0.0015, 0.0), (-0.0015, -0.001)):
        world.move_tool("tooling", (centre[0] + dx, centre[1] + dy, top + 0.02))
        tip = np.array(world.tool_tip("tooling"))
        shift = correction(world.render("micro_camera"), tip, top)
        assert shift is not None
        assert np.hypot(*(shift - (centre[:2] - tip[:2]))) < 0.00015


@pytest.mark.slow
@pytest.mark.parametrize("screw", ["lid_screw_1", "lid_screw_2", "lid_screw_3", "lid_screw_4", "lid_screw_7"])
def test_a_head_by_the_lid_edge_is_found(world: SimWorld, screw: str) -> None:
    """The corner and edge screws: the darker bench a few millimetres past the lid's edge is in view
    and the head's rim runs into the edge's shade; the correction still matches the truth."""
    centre, top = _head_top(world, screw)
    for dx, dy in ((0.0, 0.0), (0.001, -0.001), (-0.002, 0.001), (0.0, 0.002), (-0.0015, -0.0015)):
        world.move_tool("tooling", (centre[0] + dx, centre[1] + dy, top + 0.02))
        tip = np.array(world.tool_tip("tooling"))
        shift = correction(world.render("micro_camera"), tip, top)
        assert shift is not None, (dx, dy)
        assert np.hypot(*(shift - (centre[:2] - tip[:2]))) < 0.0003, (dx, dy)


def test_no_head_in_view_gives_no_correction(world: SimWorld) -> None:
    world.move_tool("tooling", (0.0, -0.09, 0.05))  # over the bench in front of the drive
    assert correction(world.render("micro_camera"), np.array(world.tool_tip("tooling")), 0.0) is None
    assert align(lambda: (world.render("micro_camera"), np.array(world.tool_tip("tooling"))),
                 lambda shift: None, 0.0).aligned is False


def _unscrew_from(hdd_pack: Pack, world: SimWorld, screw: str, off: tuple[float, float]) -> SimEvent:
    """The pack's unscrew, for a perceived screw (an id the model does not know) whose coarse pose is
    ``off`` (m) from the head; run to its end in ``world``."""
    centre, top = _head_top(world, screw)
    coarse = PartInstance.make("screw#1", "screw", (centre[0] + off[0], centre[1] + off[1], top), (0.006, 0.006))
    action = ActionFactory(hdd_pack, world.cell.bins).resolve(hdd_pack.templates["unscrew"], coarse)
    return world.run("tooling", action)


# the micro-camera sits on the +x side of the bit: from about 2 mm that way the bit hides the head and
# the locator finds none (docs/perception.md) until the alignment looks again from past the bit
@pytest.mark.slow
@pytest.mark.parametrize("off", [(-0.003, 0.0), (0.0, 0.0025), (-0.002, -0.0015), (0.0025, 0.0)])
def test_image_measured_alignment_engages_a_screw_several_mm_off(hdd_pack: Pack, off: tuple[float, float]) -> None:
    cell, model = load_cell(), load_device_model("seagate", hdd_pack)
    with SimWorld(cell, model, seed=3, recess_locator=MicroCameraLocator()) as world:
        event = _unscrew_from(hdd_pack, world, "lid_screw_5", off)
        assert event.success, event.detail  # aligned from the frames, seated, backed out
        assert world.location("lid_screw_5") == "tool:tooling"
    with SimWorld(cell, model, seed=3, settings=SimSettings(coarse_only=True)) as world:
        event = _unscrew_from(hdd_pack, world, "lid_screw_5", off)
        assert not event.success and "off the screw axis" in event.detail  # the same pose, no alignment
        assert world.screw_held("lid_screw_5")


def _without_trust(pack: Pack) -> Pack:
    """``pack`` whose unscrew measures every correction again (no ``trust_within``)."""
    unscrew = pack.templates["unscrew"]
    steps = tuple(replace(s, params=MappingProxyType({k: v for k, v in s.params.items() if k != "trust_within"}))
                  for s in unscrew.steps)
    return replace(pack, templates=MappingProxyType({**pack.templates, "unscrew": replace(unscrew, steps=steps)}))


@pytest.mark.slow
def test_a_correction_within_trust_takes_one_frame_a_larger_one_is_measured_again(hdd_pack: Pack) -> None:
    cell, model = load_cell(), load_device_model("seagate", hdd_pack)
    frames = {}
    for name, pack, off in (("near", hdd_pack, (0.0, -0.0004)), ("far", hdd_pack, (-0.0025, 0.0)),
                            ("near, no trust", _without_trust(hdd_pack), (0.0, -0.0004))):
        with SimWorld(cell, model, seed=3, settings=SimSettings(coarse_error=0.0),
                      recess_locator=MicroCameraLocator()) as world:  # the coarse pose exactly ``off``
            event = _unscrew_from(pack, world, "lid_screw_5", off)
            assert event.success, f"{name}: {event.detail}"  # seated and backed out either way
            frames[name] = event.frames
    # 0.4 mm off: corrected and seated, 1.2 mm trusted; 2.5 mm off: corrected, then measured again
    assert frames == {"near": 1, "far": 2, "near, no trust": 2}


def test_a_locator_that_finds_no_head_leaves_the_coarse_pose(hdd_pack: Pack) -> None:
    calls: list[tuple[int, ...]] = []

    class Blind:
        window_side: int | None = None  # the whole frame

        def __call__(self, frame: Frame, tip: np.ndarray, head_z: float) -> None:
            calls.append(frame.rgb.shape)
            return None

    with SimWorld(load_cell(), load_device_model("seagate", hdd_pack), seed=3, recess_locator=Blind()) as world:
        event = _unscrew_from(hdd_pack, world, "lid_screw_5", (0.0025, 0.0))
        assert not event.success and "off the screw axis" in event.detail
        # no head from here nor from past the bit: no more frames, the seat goes at the coarse pose
        assert calls == [(480, 640, 3)] * 2


@pytest.mark.slow
def test_a_head_the_bit_hides_is_found_from_past_the_bit(hdd_pack: Pack) -> None:
    """A clamp head 2 mm off on the camera's side of the bit lies behind the bit in the first frame;
    the alignment looks again from past the bit, finds it and seats (coarse pose exactly that off)."""
    with SimWorld(load_cell(), load_device_model("seagate", hdd_pack), seed=3, settings=SimSettings(coarse_error=0.0),
                  recess_locator=MicroCameraLocator()) as world:
        _at_layer(world, hdd_pack, "L2")
        centre, top = _head_top(world, "holder_screw_2")
        world.move_tool("tooling", (centre[0] + 0.002, centre[1], top + 0.02))
        assert MicroCameraLocator()(world.render("micro_camera"), np.array(world.tool_tip("tooling")), top) is None
        event = _unscrew_from(hdd_pack, world, "holder_screw_2", (0.002, 0.0))
    assert event.success, event.detail
    assert event.frames >= 2


def _at_layer(world: SimWorld, pack: Pack, name: str) -> None:
    """``world`` as a teardown finds layer ``name``: earlier layers' parts out, the layer's side up."""
    assert any(layer.name == name for layer in exposed_layers(world, pack))


def _measurement_errors(world: SimWorld, label: str,
                        offsets: Iterable[tuple[float, float]]) -> dict[tuple[str, tuple[float, float]], float | None]:
    """Per screw of ``label`` and tool offset: how far (m) the measured correction lies from the truth
    (None: no head found)."""
    errors: dict[tuple[str, tuple[float, float]], float | None] = {}
    for screw in sorted(p for p, part in world.model.parts.items() if part.label == label):
        centre, top = _head_top(world, screw)
        for dx, dy in offsets:
            world.move_tool("tooling", (centre[0] + dx, centre[1] + dy, top + 0.02))
            tip = np.array(world.tool_tip("tooling"))
            shift = correction(world.render("micro_camera"), tip, top)
            errors[(screw, (dx, dy))] = None if shift is None else float(np.hypot(*(shift - (centre[:2] - tip[:2]))))
    return errors


OFFSETS = ((0.0, 0.0), (0.001, -0.001), (-0.002, 0.001), (0.0, 0.002), (0.0015, 0.0), (-0.003, 0.0))


@pytest.mark.slow
@pytest.mark.parametrize("family", ["samsung", "seagate"])
def test_a_clamp_screw_lighter_than_its_clamp_is_found(hdd_pack: Pack, family: str) -> None:
    """The platter clamp's heads are lighter than the clamp ring, and the ring's other heads stand
    around them; each is measured within its capture tolerance from every offset."""
    with SimWorld(load_cell(), load_device_model(family, hdd_pack), seed=0) as world:
        _at_layer(world, hdd_pack, "L2")
        errors = _measurement_errors(world, "platter_holder_screw", OFFSETS)
    capture = min(p.variant.capture_tolerance for p in world.model.parts.values()
                  if p.label == "platter_holder_screw" and p.variant)
    assert all(e is not None and e < capture for e in errors.values()), errors


@pytest.mark.slow
def test_a_board_screw_on_the_turned_over_drive_is_found(hdd_pack: Pack) -> None:
    """After the flip the heads stand on the green board, lighter than it."""
    with SimWorld(load_cell(), load_device_model("western_digital", hdd_pack), seed=0) as world:
        _at_layer(world, hdd_pack, "L3")
        errors = _measurement_errors(world, "case_bottom_screw", OFFSETS)
    assert all(e is not None and e < 0.0003 for e in errors.values()), errors


@pytest.mark.slow
def test_a_head_in_a_row_is_not_taken_for_its_neighbour(hdd_pack: Pack) -> None:
    """The actuator's heads stand 7 mm apart in a row; a tool 2 mm off along the row still measures
    its own head, though the neighbour on that side is in full view and its own is half hidden."""
    with SimWorld(load_cell(), load_device_model("samsung", hdd_pack), seed=0) as world:
        _at_layer(world, hdd_pack, "L2")
        errors = _measurement_errors(world, "actuator_screw", ((0.0, 0.002), (0.0, -0.002), (0.0, 0.0)))
    assert all(e is not None and e < 0.0005 for e in errors.values()), errors


def test_the_bit_outline_covers_the_bit_in_the_frame(world: SimWorld) -> None:
    """The masked outline holds every pixel the sim draws the tool at (its segmentation, the truth),
    with little to spare, from any height."""
    centre, top = _head_top(world, "lid_screw_5")
    tool = world.rigs["tooling"].tool
    for height in (0.015, 0.02, 0.03):
        world.move_tool("tooling", (centre[0], centre[1], top + height))
        frame = world.render("micro_camera")
        drawn = frame.segmentation == tool
        outline = bit_outline(frame, np.array(world.tool_tip("tooling")))
        assert drawn.any() and not (drawn & ~outline).any()
        assert outline.sum() < 1.6 * drawn.sum()


def test_the_locator_reads_the_same_from_its_window_as_from_the_whole_frame(world: SimWorld) -> None:
    """The world renders only the square the locator reads; what it measures there is what it
    measures on the whole frame."""
    locator = MicroCameraLocator()
    assert locator.window_side is not None
    centre, top = _head_top(world, "lid_screw_6")
    world.move_tool("tooling", (centre[0] - 0.0015, centre[1] + 0.001, top + 0.02))
    tip = np.array(world.tool_tip("tooling"))
    window = Window.centred(world.cameras["micro_camera"], locator.window_side)
    whole = locator(world.render("micro_camera"), tip, top)
    part = locator(world.render("micro_camera", window=window), tip, top)
    assert whole is not None and part is not None
    assert np.allclose(whole, part, atol=1e-6)
