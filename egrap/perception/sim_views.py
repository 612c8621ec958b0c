"""Camera views of a simulated teardown: the RGB-D camera moved over the drive at every state a
real teardown passes through, with varied poses and light, each frame with its ground truth.

The world runs the device model's ground-truth plan step by step (sim.script.PlanRunner); after
each step the eye-in-hand camera takes views from random poses above the holder, then the tool
goes back where it was, so the teardown continues as if nothing happened. Only the parts still in
the device are labelled: a part taken off (in a bin, on a tool) no longer shows which one it was
(a screw in the bin is any of the drive's screw classes), and no scan wants it."""
from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from engine.actions.factory import ActionFactory
from engine.cell.model import Cell
from engine.order.planner import PlanStep, plan_scene
from engine.pack.model import Layer, Pack
from sim.cameras import Frame
from sim.ground_truth import ground_truth_scene
from sim.model import load_device_model
from sim.script import PlanRunner
from sim.testbed import SimWorld
from sim.world import SimError, SimSettings

RGBD = "rgbd_camera"
# tool-tip offsets from the holder for the views (m): ahead of the drive along -y, since the camera
# looks 30 degrees ahead of the tool axis
VIEW_X = (-0.045, 0.045)
VIEW_Y = (-0.23, -0.13)
VIEW_Z = (0.21, 0.31)
LIGHT = (0.7, 1.3)


@dataclass(frozen=True)
class View:
    """A rendered frame, the family it shows and which body is which label (ground truth)."""

    family: str
    frame: Frame
    label_of_body: dict[int, str]  # the bodies to label: the parts still in the device
    layer_state: str  # the plan step after which it was taken ('start' before the first)


def label_map(world: SimWorld) -> dict[int, str]:
    """Body id -> part label for the device's parts in ``world`` (ground truth)."""
    return {body: world.model.parts[part].label for body, part in world.part_of.items()}


def device_label_map(world: SimWorld) -> dict[int, str]:
    """Body id -> part label for the parts still in the device now (ground truth)."""
    return {body: label for body, label in label_map(world).items()
            if world.location(world.part_of[body]) == "device"}


def random_view(world: SimWorld, rng: np.random.Generator, camera: str = RGBD) -> Frame | None:
    """A frame from a random pose over the holder with random light; None if the pose is out of reach.
    The tool is put back where it was."""
    arm = world.cameras[camera].arm
    back = world.tool_tip(arm)
    h = world.cell.holder
    tip = (h[0] + rng.uniform(*VIEW_X), h[1] + rng.uniform(*VIEW_Y), h[2] + rng.uniform(*VIEW_Z))
    try:
        world.move_tool(arm, tip)
    except SimError:
        return None
    frame = world.render(camera, light=float(rng.uniform(*LIGHT)))
    world.move_tool(arm, back)
    return frame


def teardown_views(pack: Pack, cell: Cell, device: str, seed: int, per_state: int,
                   sink: Callable[[View], None]) -> None:
    """``per_state`` views before the first step and after every step of a teardown of ``device``,
    each handed to ``sink`` as it is taken."""
    model = load_device_model(device, pack)
    scene = ground_truth_scene(model, pack, cell)
    plan = plan_scene(pack, scene, cell.bins)
    rng = np.random.default_rng(seed)
    with SimWorld(cell, model, seed=seed, settings=SimSettings(render_frames=False)) as world:

        def take(state: str) -> None:
            labels = device_label_map(world)
            for _ in range(per_state):
                frame = random_view(world, rng)
                if frame is not None:
                    sink(View(device, frame, labels, state))

        take("start")

        def after(step: PlanStep) -> None:
            take(step.name)

        PlanRunner(world, ActionFactory(pack, cell.bins), scene.instances).run_plan(plan, after)


def bin_of(pack: Pack, label: str) -> str | None:
    """The bin the label's last action puts its parts in (None: it falls beside the device)."""
    steps = pack.templates[pack.labels[label].actions[-1]].steps
    return next((str(s.params["bin"]) for s in steps if s.primitive == "place" and "bin" in s.params), None)


def exposed_layers(world: SimWorld, pack: Pack) -> Iterator[Layer]:
    """The pack's layers in order, each with ``world`` as a teardown finds it: the layer's side up,
    every earlier layer's parts out in their bins (moved there at once, not by running the plan).
    The caller works on the world while it holds a layer; the layer's own parts go out when it asks
    for the next."""
    side = pack.layers[0].side
    for layer in pack.layers:
        if layer.side != side:
            world.turn_over()
            side = layer.side
        yield layer
        for part_id, part in world.model.parts.items():
            if pack.labels[part.label].layer == layer.name and world.location(part_id) == "device" \
                    and part_id != world.model.root:
                world.put_in_bin(part_id, bin_of(pack, part.label))
