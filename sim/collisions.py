"""Contact checks run every tick in which something moved.

Rules: arm against arm (links, tools and what they carry) within the cell's
margin; an arm's links against the device and holder within the margin; a tool
against the device by touch, except while the tool is at work on it (seat,
rotate, pick, lift...). Axis-aligned boxes prune pairs before pybullet's
closest-point queries; what the tools carry is not checked against the device
it comes from. An arm's link and tool boxes follow from its joints alone, so an
arm that stood still since the last check keeps them.
"""
from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

from sim.bullet import pb
from sim.events import Contact

TOUCH = 1e-4  # m of penetration that counts as a tool touching the device
Box = tuple[tuple[float, float, float], tuple[float, float, float]]


@dataclass(frozen=True, slots=True)
class ArmBodies:
    name: str
    arm: int                # the multibody
    links: tuple[int, ...]  # its link indices (-1 = base)
    tool: int
    carried: tuple[int, ...]
    tool_at_work: bool
    joints: bytes           # the arm's joint values: its links' and tool's boxes follow from them alone


@dataclass(frozen=True, slots=True)
class ArmBoxes:
    """An arm's boxes at the joints they were taken at: its links', its tool's and the box round its
    links (what the other arm keeps clear of)."""

    joints: bytes
    links: list[Box]
    tool: Box
    whole: Box


def meet(a: Box, b: Box, grow: float) -> bool:
    return (a[0][0] - grow <= b[1][0] and b[0][0] - grow <= a[1][0] and a[0][1] - grow <= b[1][1]
            and b[0][1] - grow <= a[1][1] and a[0][2] - grow <= b[1][2] and b[0][2] - grow <= a[1][2])


def union(boxes: Sequence[Box]) -> Box:
    lows, highs = zip(*boxes, strict=True)
    low_x, low_y, low_z = zip(*lows, strict=True)
    high_x, high_y, high_z = zip(*highs, strict=True)
    return (min(low_x), min(low_y), min(low_z)), (max(high_x), max(high_y), max(high_z))


class CollisionMonitor:
    def __init__(self, client: int, margin: float, names: Mapping[int, str]):
        self.client, self.margin, self.names = client, margin, names
        self.queries = 0
        self._whole: tuple[Mapping[int, Box], Box] | None = None  # the last device's boxes and their union
        self._arm_boxes: dict[int, ArmBoxes] = {}  # arm body -> its boxes at the joints they were taken at

    def box(self, body: int, link: int = -1) -> Box:
        return pb.getAABB(body, link, physicsClientId=self.client)

    def _closest(self, a: int, b: int, distance: float, link_a: int | None = None) -> float | None:
        self.queries += 1
        if link_a is None:
            points = pb.getClosestPoints(a, b, distance, physicsClientId=self.client)
        else:
            points = pb.getClosestPoints(a, b, distance, linkIndexA=link_a, physicsClientId=self.client)
        return min(p[8] for p in points) if points else None

    def check(self, arms: Sequence[ArmBodies], device: Mapping[int, Box], time: float) -> Contact | None:
        """The first contact found this tick, or None. ``device``: body -> its box, holder included."""
        boxes = {a.name: self._boxes_of(a) for a in arms}  # each box once a tick, an arm's once it moved
        links = {name: kept.links for name, kept in boxes.items()}
        tools = {name: kept.tool for name, kept in boxes.items()}
        parts = {a.name: self._pieces(a, boxes[a.name]) for a in arms}
        for i, a in enumerate(arms):
            for b in arms[i + 1:]:
                found = self._arm_pair(parts[a.name], parts[b.name], time)
                if found:
                    return found
        if not device:
            return None
        whole = self._union_of(device)
        for arm in arms:
            for link, box in zip(arm.links, links[arm.name], strict=True):
                if not meet(box, whole, self.margin):
                    continue
                for body, body_box in device.items():
                    if meet(box, body_box, self.margin):
                        d = self._closest(arm.arm, body, self.margin, link)
                        if d is not None:
                            return Contact(time, f"{arm.name} arm link {link}", self.names.get(body, str(body)),
                                           d, self.margin)
            if arm.tool_at_work:
                continue
            tool_box = tools[arm.name]
            if not meet(tool_box, whole, 0.0):
                continue
            for body, body_box in device.items():
                if meet(tool_box, body_box, 0.0):
                    d = self._closest(arm.tool, body, 0.0)
                    if d is not None and d < -TOUCH:
                        return Contact(time, f"{arm.name} tool", self.names.get(body, str(body)), d, 0.0)
        return None

    def _boxes_of(self, arm: ArmBodies) -> ArmBoxes:
        """The boxes of the arm's links and of its tool and the box round its links, asked of
        pybullet again only where its joints moved since the last check (an arm that stands still,
        the other moving, keeps them)."""
        kept = self._arm_boxes.get(arm.arm)
        if kept is None or kept.joints != arm.joints:
            links = [self.box(arm.arm, link) for link in arm.links]
            kept = ArmBoxes(arm.joints, links, self.box(arm.tool), union(links))
            self._arm_boxes[arm.arm] = kept
        return kept

    def _union_of(self, device: Mapping[int, Box]) -> Box:
        """The box around the device's boxes; the world hands the same mapping until the device changes."""
        if self._whole is None or self._whole[0] is not device:
            self._whole = device, union(list(device.values()))
        return self._whole[1]

    def _pieces(self, arm: ArmBodies, kept: ArmBoxes) -> list[tuple[int, str, Box]]:
        """What of an arm another arm must keep clear of: its links as one box, its tool, what it carries."""
        pieces = [(arm.arm, f"{arm.name} arm", kept.whole), (arm.tool, f"{arm.name} tool", kept.tool)]
        pieces += [(c, f"{self.names.get(c, c)} held by {arm.name}", self.box(c)) for c in arm.carried]
        return pieces

    def _arm_pair(self, first: list[tuple[int, str, Box]], second: list[tuple[int, str, Box]],
                  time: float) -> Contact | None:
        for body_a, name_a, box_a in first:
            for body_b, name_b, box_b in second:
                if not meet(box_a, box_b, self.margin):
                    continue
                d = self._closest(body_a, body_b, self.margin)
                if d is not None:
                    return Contact(time, name_a, name_b, d, self.margin)
        return None
