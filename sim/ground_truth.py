"""A device model as the engine's Scene: what a perfect perception would report, labelled ground truth.

Each part is reported at the centre of the face a camera above sees when the
part's side is up (the top of a box, disc or screw head; for a tray, its floor
or hub), in the world frame of the device seated in the holder that way up.
"""
from __future__ import annotations

from engine.cell.model import Cell
from engine.geometry import Vec3
from engine.pack.model import Pack
from engine.scene.model import PartInstance, Scene
from sim.build import device_pose
from sim.model import DeviceModel, ModelPart
from sim.poses import transform, vec3

GROUND_TRUTH = "ground truth"


def visible_z(part: ModelPart, first_side_up: bool) -> float:
    """Device-frame z of the part's surface seen from above at its centre."""
    up = 1 if first_side_up else -1
    if part.shape == "tray":
        f0, f1 = part.tray_floor()
        if up > 0 and part.hub is not None and abs(part.hub.at[0] - part.center[0]) < part.hub.diameter / 2 \
                and abs(part.hub.at[1] - part.center[1]) < part.hub.diameter / 2:
            return part.hub.top
        return f1 if up > 0 else f0
    return part.center[2] + up * part.size[2] / 2


def visible_point(model: DeviceModel, part: ModelPart, holder: Vec3) -> Vec3:
    first_up = part.side == model.sides[0]
    pose = device_pose(model, holder, first_up)
    point = transform(pose, (part.center[0], part.center[1], visible_z(part, first_up)))
    return vec3(point)


def ground_truth_scene(model: DeviceModel, pack: Pack, cell: Cell) -> Scene:
    """Every part of ``model`` as an instance at its visible point; parts of the second side at
    where they are once the device is turned over."""
    if model.pack != pack.name:
        raise ValueError(f"model '{model.name}' is for pack '{model.pack}', not '{pack.name}'")
    instances = tuple(PartInstance.make(p.id, p.label, visible_point(model, p, cell.holder), p.size[:2],
                                        sequence=p.sequence)
                      for p in model.parts.values())
    drivers = cell.arms_with("screwdriver") or list(cell.arms.values())
    return Scene(instances, model.sides[0], drivers[0].home,
                 f"{GROUND_TRUTH}: device model '{model.name}' ({model.source}), simulated")
