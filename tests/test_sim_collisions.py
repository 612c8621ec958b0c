"""The contact checks' kept boxes: an arm's boxes are those of its joints now."""
from __future__ import annotations

from engine.cell.loader import load_cell
from engine.pack.model import Pack
from sim.collisions import ArmBodies, ArmBoxes, union
from sim.model import load_device_model
from sim.testbed import SimWorld


def test_an_arms_kept_boxes_follow_its_joints(hdd_pack: Pack) -> None:
    """An arm that stood still keeps its boxes (the same object); one that moved has its links',
    its tool's and the box round its links taken again, as pybullet gives them now."""
    cell = load_cell()
    with SimWorld(cell, load_device_model("seagate", hdd_pack), seed=0) as world:
        arm = next(iter(cell.arms))
        monitor = world.monitor

        def kept() -> tuple[ArmBodies, ArmBoxes]:
            bodies = next(b for b in world._arm_bodies() if b.name == arm)
            return bodies, monitor._boxes_of(bodies)

        bodies, first = kept()
        assert kept()[1] is first
        tip = world.tool_tip(arm)
        world.move_tool(arm, (tip[0] + 0.05, tip[1], tip[2] + 0.03))
        bodies, moved = kept()
        assert moved is not first and moved.joints != first.joints
        links = [monitor.box(bodies.arm, link) for link in bodies.links]
        assert moved.links == links and moved.whole == union(links) != first.whole
        assert moved.tool == monitor.box(bodies.tool) != first.tool
