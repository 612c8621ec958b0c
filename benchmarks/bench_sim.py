"""Full three-layer teardown of each device model in the pybullet world, headless, with every camera
frame the run takes rendered.

The frames a run takes: one micro-camera frame per fine-alignment iteration (the world takes
these itself) and one RGB-D frame after every action (the loop re-scans after each step). Each
model's ground-truth scene is planned (engine.order.planner.plan_scene) and run one action at a time
with the templates' retry policies (sim.script.PlanRunner). Printed per model: wall time, frames
rendered, sim time / wall time, wall seconds in rendering, stepping (everything in step() but
rendering and IK) and IK, and the simulated layer times next to the paper's Table 3. Target:
at most 20 s wall per model on the project's 2-core machine. Nothing is asserted.

Run from the repository root::

    .venv/bin/python benchmarks/bench_sim.py            # the three models
    .venv/bin/python benchmarks/bench_sim.py --smoke    # samsung's first steps, a few seconds
    .venv/bin/python benchmarks/bench_sim.py --images docs/images   # only write the docs' frames
"""
from __future__ import annotations

import argparse
import platform
import time
from dataclasses import dataclass
from pathlib import Path

import _checkout  # noqa: F401  (first: this checkout's own code, installed or not)

from egrap.bench.paper import LAYER_TIMES
from engine.actions.factory import ActionFactory
from engine.atomic_file import write_bytes_atomic
from engine.cell.loader import load_cell
from engine.order.planner import PlanStep, plan_scene
from engine.pack.loader import load_pack
from sim.ground_truth import ground_truth_scene
from sim.model import load_device_model
from sim.script import PlanRunner
from sim.testbed import SimWorld

PAPER_MINUTES = LAYER_TIMES  # Table 3 of the paper: mean layer times with fine manipulation, minutes (measured)
MODELS = tuple(PAPER_MINUTES)


@dataclass(frozen=True)
class ModelRun:
    """One model's teardown: wall-clock seconds (measured) and sim seconds (simulated)."""

    model: str
    wall: float
    sim: float
    frames: int
    render: float
    step: float
    ik: float
    ticks: int
    by_camera: dict[str, int]
    placed: int
    parts: int
    unfinished: list[str]
    failures: int
    layers: list[float]  # sim seconds per layer, in layer order, for the layers the run finished


def run_model(name: str, steps: int | None, seed: int) -> ModelRun:
    pack, cell = load_pack("hdd_3_5"), load_cell()
    model = load_device_model(name, pack)
    scene = ground_truth_scene(model, pack, cell)
    plan = plan_scene(pack, scene, cell.bins)
    if steps is not None:
        plan = type(plan)(plan.pack, plan.instances, plan.edges, plan.initial_ready, plan.steps[:steps])
    layer_of = {p.id: pack.labels[p.label].layer for p in model.parts.values()}
    layer_end: dict[str, float] = {}
    world = SimWorld(cell, model, seed=seed)
    camera = next(c for a in cell.arms.values() for c in a.cameras if cell.cameras[c] == "rgbd")
    started = time.perf_counter()
    with world:
        runner = PlanRunner(world, ActionFactory(pack, cell.bins), scene.instances)

        def after(step: PlanStep) -> None:
            world.render(camera)  # the loop's re-scan after every step
            if step.part is not None:
                layer_end[layer_of[step.part]] = world.time

        log = runner.run_plan(plan, after)
        wall = time.perf_counter() - started
        timers = world.timers
        placed = sum(1 for where in world.locations().values() if where.startswith("bin:"))
    layers, previous = [], 0.0
    for layer in ("L1", "L2", "L3"):
        if layer in layer_end:
            layers.append(layer_end[layer] - previous)
            previous = layer_end[layer]
    return ModelRun(name, wall, world.time, timers.frames, timers.render, timers.step, timers.ik, timers.ticks,
                    dict(timers.by_camera), placed, len(model.parts), log.unfinished, len(log.failures), layers)


def write_images(folder: Path) -> list[Path]:
    """sim_rgb.png and sim_depth.png (RGB-D camera over the drive), sim_micro.png (over a lid screw)."""
    import cv2
    import numpy as np

    pack, cell = load_pack("hdd_3_5"), load_cell()
    with SimWorld(cell, load_device_model("seagate", pack), seed=1) as world:
        world.move_tool("tooling", (0.0, -0.20, 0.30))
        frame = world.render("rgbd_camera")
        screw = world.part_position("lid_screw_1")
        if screw is None:
            raise RuntimeError("lid_screw_1 is not in the seagate world: no micro-camera view to write")
        world.move_tool("tooling", (screw[0], screw[1], screw[2] + 0.02))
        micro = world.render("micro_camera")
    depth = frame.depth
    if depth is None:
        raise RuntimeError("the rgbd_camera frame has no depth image: no sim_depth.png to write")
    valid = depth > 0
    lo, hi = np.percentile(depth[valid], [1, 99])
    scaled = np.clip((depth - lo) / (hi - lo) * 255, 0, 255).astype(np.uint8)
    coloured = cv2.applyColorMap(255 - scaled, cv2.COLORMAP_TURBO)
    coloured[~valid] = 0  # no return
    folder.mkdir(parents=True, exist_ok=True)
    out = {"sim_rgb.png": frame.rgb[:, :, ::-1], "sim_depth.png": coloured, "sim_micro.png": micro.rgb[:, :, ::-1]}
    written = []
    for name, image in out.items():
        path = folder / name
        ok, data = cv2.imencode(".png", image)
        if not ok:
            raise RuntimeError(f"could not encode {name}")
        write_bytes_atomic(path, data.tobytes())
        written.append(path)
    return written


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--smoke", action="store_true", help="one model, its first four plan steps")
    parser.add_argument("--models", nargs="+", choices=MODELS, default=list(MODELS))
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--images", type=Path, metavar="DIR",
                        help="write sim_rgb.png, sim_depth.png and sim_micro.png into DIR and stop")
    args = parser.parse_args(argv)
    if args.images is not None:
        for path in write_images(args.images):
            print(f"wrote {path}")
        return 0
    models, steps = (["samsung"], 4) if args.smoke else (args.models, None)
    print(f"bench_sim on {platform.processor() or platform.machine()}, python {platform.python_version()}; "
          "wall times measured, sim times simulated")
    for name in models:
        r = run_model(name, steps, args.seed)
        print(f"\n{name}: {r.placed}/{r.parts} parts in bins, {r.failures} failed tries, "
              f"unfinished: {', '.join(r.unfinished) or 'none'}")
        print(f"  wall {r.wall:.2f} s   sim {r.sim:.1f} s   sim/wall {r.sim / r.wall:.1f}x   ticks {r.ticks}")
        print(f"  frames {r.frames} {r.by_camera}   render {r.render:.2f} s   step {r.step:.2f} s   IK {r.ik:.2f} s")
        if not args.smoke:
            paper = PAPER_MINUTES[name]
            sim_min = [t / 60 for t in r.layers]
            print("  layer   sim (min, simulated)   paper Table 3 (min, measured)")
            # an unfinished run has fewer layers than the paper: only the layers it finished are compared
            for layer, s, p in zip(("L1", "L2", "L3"), sim_min, paper, strict=False):
                print(f"  {layer}      {s:5.1f}                  {p:5.1f}")
            print(f"  total   {sum(sim_min):5.1f}                  {sum(paper):5.1f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
