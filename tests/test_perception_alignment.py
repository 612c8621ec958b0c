"""Fine alignment on the micro-camera frame, against the sim's truth: a tool a few millimetres off a
lid screw is brought within the capture tolerance; a view with no head in it gives no correction;
the world's align step measuring from the frames (the recess locator) engages a screw whose coarse
pose is several millimetres off, where coarse-only cams out."""
from __future__ import annotations

import numpy as np
import pytest

from egrap.perception.fine_align import align, correction, recess_locator
from engine.actions import ActionFactory
from engine.cell import load_cell
from engine.scene import PartInstance
from sim.model import load_device_model
from sim.world import SimSettings, SimWorld


@pytest.fixture(scope="module")
def world(hdd_pack):
    with SimWorld(load_cell(), load_device_model("seagate", hdd_pack), seed=0) as w:
        yield w


def _head_top(world: SimWorld, screw: str) -> tuple[np.ndarray, float]:
    centre = np.array(world.part_position(screw))
    return centre, float(centre[2] + world.model.parts[screw].size[2] / 2)


@pytest.mark.parametrize("screw, start", [("lid_screw_5", (0.0025, 0.0015)), ("lid_screw_6", (-0.002, 0.002)),
                                          ("lid_screw_5", (-0.003, -0.001))])
def test_alignment_brings_a_coarse_pose_within_capture(world: SimWorld, screw: str, start) -> None:
    centre, top = _head_top(world, screw)
    world.move_tool("tooling", (centre[0] + start[0], centre[1] + start[1], top + 0.02))

    def frame_at():
        return world.render("micro_camera"), np.array(world.tool_tip("tooling"))

    def move(shift: np.ndarray) -> None:
        tip = world.tool_tip("tooling")
        world.move_tool("tooling", (tip[0] + shift[0], tip[1] + shift[1], tip[2]))

    result = align(frame_at, move, top, tolerance=0.0003, tries=6)
    assert result.aligned and result.iterations >= 2  # it had to move at least once
    off = np.hypot(*(np.array(world.tool_tip("tooling"))[:2] - centre[:2]))  # the world's truth
    assert off <= world.model.parts[screw].variant.capture_tolerance
    assert off < 0.0003


def test_the_measured_offset_matches_the_truth(world: SimWorld) -> None:
    centre, top = _head_top(world, "lid_screw_5")
    for dx, dy in ((0.0, 0.0), (0.0015, 0.0), (-0.0015, -0.001)):
        world.move_tool("tooling", (centre[0] + dx, centre[1] + dy, top + 0.02))
        tip = np.array(world.tool_tip("tooling"))
        shift = correction(world.render("micro_camera"), tip, top)
        assert shift is not None
        assert np.hypot(*(shift - (centre[:2] - tip[:2]))) < 0.0002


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


def _unscrew_from(hdd_pack, world: SimWorld, screw: str, off: tuple[float, float]):
    """The pack's unscrew, for a perceived screw (an id the model does not know) whose coarse pose is
    ``off`` (m) from the head; run to its end in ``world``."""
    centre, top = _head_top(world, screw)
    coarse = PartInstance.make("screw#1", "screw", (centre[0] + off[0], centre[1] + off[1], top), (0.006, 0.006))
    action = ActionFactory(hdd_pack, world.cell.bins).resolve(hdd_pack.templates["unscrew"], coarse)
    return world.run("tooling", action)


# the micro-camera sits on the +x side of the bit: from farther than about 2 mm that way the bit hides
# the head and the locator finds none (docs/perception.md), so the coarse poses here lie the other ways
@pytest.mark.parametrize("off", [(-0.003, 0.0), (0.0, 0.0025), (-0.002, -0.0015)])
def test_image_measured_alignment_engages_a_screw_several_mm_off(hdd_pack, off) -> None:
    cell, model = load_cell(), load_device_model("seagate", hdd_pack)
    with SimWorld(cell, model, seed=3, recess_locator=recess_locator) as world:
        event = _unscrew_from(hdd_pack, world, "lid_screw_5", off)
        assert event.success, event.detail  # aligned from the frames, seated, backed out
        assert world.location("lid_screw_5") == "tool:tooling"
    with SimWorld(cell, model, seed=3, settings=SimSettings(coarse_only=True)) as world:
        event = _unscrew_from(hdd_pack, world, "lid_screw_5", off)
        assert not event.success and "off the screw axis" in event.detail  # the same pose, no alignment
        assert world.screw_held("lid_screw_5")


def test_a_locator_that_finds_no_head_leaves_the_coarse_pose(hdd_pack) -> None:
    calls = []

    def blind(frame, tip, head_z):
        calls.append(head_z)
        return None

    with SimWorld(load_cell(), load_device_model("seagate", hdd_pack), seed=3, recess_locator=blind) as world:
        event = _unscrew_from(hdd_pack, world, "lid_screw_5", (0.0025, 0.0))
        assert not event.success and "off the screw axis" in event.detail
        assert len(calls) == 1  # no head from here: no more frames, the seat goes at the coarse pose
