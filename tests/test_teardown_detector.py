"""The loop with the learned detector as its scanner: timed scans on the sim's camera arm whose ids
hold from one scan to the next, and whole teardowns checked against the world's final state.

The whole teardowns, one per device family with ``egrap teardown``'s defaults (the learned detector;
fine alignment measured from the micro-camera frame), are the slow tests of this file (about a minute each on
the project's 2-core machine): every part in a bin, none left in the device, the audit passed."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from egrap.cli import main
from egrap.perception.loop_scanner import DetectorScanner
from egrap.perception.scan import CLOSE_POSES, CLOSER_POSES, SCAN_POSES
from egrap.perception.torch_detector import TorchDetector
from egrap.perception.view_plan import SIGHTINGS
from egrap.teardown_run import alignment_source, build_executor, new_config
from engine.cell.loader import load_cell
from engine.cell.model import Cell
from engine.errors import UsageError
from engine.pack.model import Pack
from executors.sim import SimExecutor
from sim.ground_truth import ground_truth_scene
from sim.model import load_device_model
from sim.rig import down_orientation
from sim.world import SimSettings, World


@pytest.fixture(scope="module")
def detector() -> TorchDetector:
    return TorchDetector()


def _seagate_on_the_bench(hdd_pack: Pack) -> tuple[Cell, SimExecutor, World]:
    """The default cell, its sim world with a Seagate drive (seed 4) on the holder."""
    cell = load_cell()
    executor = SimExecutor("seagate", seed=4)
    executor.setup(cell)
    executor.load_device(hdd_pack, ())
    assert executor.world is not None
    return cell, executor, executor.world


@pytest.mark.slow
def test_a_scan_costs_sim_time_and_keeps_its_ids(hdd_pack: Pack, detector: TorchDetector) -> None:
    cell, executor, world = _seagate_on_the_bench(hdd_pack)
    scanner = DetectorScanner(executor, detector, hdd_pack)
    assert scanner.source.startswith("perceived: detector 'torch'") and "simulated" in scanner.source
    start, tip = executor.clock(), world.tool_tip("tooling")
    first = scanner.scan("top")
    frames = len(SCAN_POSES) + len(CLOSE_POSES)
    assert scanner.frames == frames + len(CLOSER_POSES)  # all new: a second, closer look
    assert executor.clock() - start >= frames * SimSettings().scan_s  # every view's exposure on the clock
    assert math.dist(world.tool_tip("tooling"), tip) < 1e-3  # the camera's arm is back where it was
    assert not world.collisions and not executor.stopped
    truth = {p.id: p for p in ground_truth_scene(world.model, hdd_pack, cell).instances}
    lid_layer = sorted(t for t, p in truth.items() if hdd_pack.labels[p.label].layer == "L1")
    assert sorted(p.label for p in first) == sorted(truth[t].label for t in lid_layer)  # the lid and its screws
    for part in first:  # each near a true part of its label, in the world frame
        nearest = min(math.dist(part.position, truth[t].position) for t in lid_layer if truth[t].label == part.label)
        assert nearest < (0.002 if part.label == "screw" else 0.005), part.id
    lid = next(p for p in first if p.label == "lid")
    box = lid.footprint.bbox
    assert box[2] - box[0] > 0.14 and box[3] - box[1] > 0.095  # the lid's top face, not a regressed box
    # a screw taken out between the scans leaves; the others keep their ids and poses
    screw = min((p for p in first if p.label == "screw"), key=lambda p: p.position[0])
    model_screw = min((t for t in lid_layer if truth[t].label == "screw"),
                      key=lambda t: math.dist(truth[t].position, screw.position))
    world.put_in_bin(model_screw, "screws")
    second = {p.id: p for p in scanner.scan("top")}
    assert scanner.frames == 2 * frames + len(CLOSER_POSES)  # nothing new: no second look
    assert set(second) == {p.id for p in first} - {screw.id}
    for part in first:  # the mean of the scans that saw it: within the detector's scatter of the first
        if part.id in second:
            assert math.dist(second[part.id].position, part.position) < (0.001 if part.label == "screw" else 0.003)
    assert scanner.scan("bottom") == []  # the camera sees the side that is up
    again = {p.id for p in scanner.look_again("top")}  # the scan's views and the closer ones, whatever is new
    assert scanner.frames == 3 * frames + 2 * len(CLOSER_POSES) and again == set(second)
    # a look at one screw's footprint only: the fewest views that see it, nothing new there, no second look
    other = next(p for p in second.values() if p.label == "screw")
    taken = scanner.frames
    near = {p.id for p in scanner.scan_area("top", other.footprint.bbox, other.position[2])}
    assert SIGHTINGS <= scanner.frames - taken < frames  # what sees the area, not every view
    assert other.id in near and near <= set(second)  # the parts it saw keep their ids
    assert math.dist(world.tool_tip("tooling"), tip) < 1e-3  # the camera's arm is back where it was
    executor.shutdown()


@pytest.mark.slow
def test_a_resumed_run_keeps_the_ids_its_journal_saw(hdd_pack: Pack, detector: TorchDetector) -> None:
    cell = load_cell()
    config = new_config("hdd_3_5", "samsung", 3, "paper_testbed", "sim", [], scanner="detector")
    executor, scanner = build_executor(config, hdd_pack, cell)
    assert isinstance(scanner, DetectorScanner)
    seen = {p.id: p for p in scanner.scan("top")}
    executor.shutdown()
    from engine.loop.journal import JournalState

    again, rescanner = build_executor(config, hdd_pack, cell, JournalState(config=config, seen=seen))
    assert {p.id for p in rescanner.scan("top")} == set(seen)
    again.shutdown()


@pytest.mark.slow
def test_an_arm_cleared_for_a_scan_comes_back_as_it_stood_its_tool_leaning_as_a_hold_left_it(
        hdd_pack: Pack, detector: TorchDetector) -> None:
    """A hold leans the cup away from its part; put back upright after the scan, the arm's links
    stand elsewhere than where the scheduler left them (on the phone, within 19 mm of the other arm)."""
    cell, executor, world = _seagate_on_the_bench(hdd_pack)
    lean = down_orientation(np.array([0.0, 1.0, 0.0]), math.radians(SimSettings().hold_tilt_deg))
    spot = (cell.holder[0], cell.holder[1] + 0.15, cell.holder[2] + 0.12)
    world.move_tool("manipulation", spot, lean)
    before = world.rigs["manipulation"].tip()[1]
    DetectorScanner(executor, detector, hdd_pack).scan("top")
    assert not world.collisions and not executor.stopped
    assert math.dist(world.tool_tip("manipulation"), spot) < 1e-3  # cleared for the views, then back
    assert abs(float(np.dot(world.rigs["manipulation"].tip()[1], before))) > 0.9999  # leaning as it was
    executor.shutdown()


def test_the_detector_scanner_options_are_checked() -> None:
    with pytest.raises(UsageError, match="needs --executor sim"):
        new_config("hdd_3_5", None, 1, "paper_testbed", "kinematic", [], scanner="detector")
    with pytest.raises(UsageError, match="no detector 'onnnx'; did you mean 'onnx'"):
        new_config("hdd_3_5", None, 1, "paper_testbed", "sim", [], scanner="detector", detector="onnnx")
    with pytest.raises(UsageError, match="detector 'oracle' has no option weights"):
        new_config("hdd_3_5", None, 1, "paper_testbed", "sim", [], scanner="detector", detector="oracle",
                   weights=__file__)
    with pytest.raises(UsageError, match="need --scanner detector"):
        new_config("hdd_3_5", None, 1, "paper_testbed", "sim", [], scanner="oracle", detector="oracle")
    with pytest.raises(UsageError, match="no fine alignment 'pixels'"):
        new_config("hdd_3_5", None, 1, "paper_testbed", "sim", [], align="pixels")
    config = new_config("hdd_3_5", None, 1, "paper_testbed", "sim", [])  # the defaults on the sim
    assert (config["scanner"], config["detector"], config["align"]) == ("detector", "torch", "image")
    assert alignment_source(config) == "measured from the micro-camera frame (simulated)"
    truth = new_config("hdd_3_5", None, 1, "paper_testbed", "sim", [], align="truth")
    assert "ground truth" in str(alignment_source(truth))  # labelled as the sim's truth
    oracle = new_config("hdd_3_5", None, 1, "paper_testbed", "sim", [], scanner="oracle")
    assert (oracle["scanner"], oracle["align"]) == ("oracle", "image") and "detector" not in oracle
    kinematic = new_config("hdd_3_5", None, 1, "paper_testbed", "kinematic", [])  # no camera: the oracle
    assert kinematic["scanner"] == "oracle" and alignment_source(kinematic) is None


def _check_against_the_world(folder: Path, device: str, hdd_pack: Pack) -> None:
    """The report against the world's final state, rebuilt from the journal: every part of the
    model (but a missing screw) in a bin, none in the device, the audit passed."""
    report = json.loads((folder / "report.json").read_text())
    assert report["result"] == "complete" and report["audit"].startswith("passed"), report
    assert report["scanner"].startswith("perceived: detector 'torch'")
    from engine.loop.journal import JOURNAL_NAME, read_journal

    state = read_journal(folder / JOURNAL_NAME)
    config = state.config
    executor, _ = build_executor(config, hdd_pack, load_cell(config["cell"]))
    assert isinstance(executor, SimExecutor) and executor.world is not None
    executor.replay(state)  # the world as the run left it
    where = executor.world.locations()
    executor.shutdown()
    model = load_device_model(device, hdd_pack)
    assert len(report["removed"]) == len(set(report["removed"])) == report["parts_removed"]
    assert [p for p, w in where.items() if w == "device"] == []
    assert all(w.startswith("bin:") or w == "missing" for w in where.values()), where
    assert sum(w.startswith("bin:") for w in where.values()) == report["parts_removed"] <= len(model.parts)


@pytest.mark.slow
@pytest.mark.parametrize("device", ["samsung", "seagate", "western_digital"])
def test_a_whole_teardown_with_the_learned_detector(tmp_path: Path, hdd_pack: Pack, device: str) -> None:
    """The README's command for one family: the default scanner is the learned detector (samsung's
    weak actuator screws), fine alignment measured from the micro-camera frame (the clamp's light
    heads, the board's after the flip, the actuator's in a row)."""
    folder = tmp_path / "run"
    assert main(["teardown", "--device", device, "--seed", "1", "--run-dir", str(folder)]) == 0
    _check_against_the_world(folder, device, hdd_pack)
    report = json.loads((folder / "report.json").read_text())
    assert (report["config"]["scanner"], report["config"]["detector"], report["config"]["align"]) == \
        ("detector", "torch", "image")
    assert report["fine_alignment"] == "measured from the micro-camera frame (simulated)"


@pytest.mark.slow
def test_the_world_rebuilt_from_a_detector_journal_finds_its_parts(hdd_pack: Pack) -> None:
    """A journal's perceived ids are the model's parts that lay where they were seen."""
    from engine.loop.journal import JournalState

    config = new_config("hdd_3_5", "seagate", 2, "paper_testbed", "sim", [], scanner="detector")
    executor, scanner = build_executor(config, hdd_pack, load_cell())
    seen = {p.id: p for p in scanner.scan("top")}
    screws = sorted(p for p in seen if seen[p].label == "screw")[:3]
    assert isinstance(executor, SimExecutor)
    executor.replay(JournalState(config=config, seen=seen, removed=screws, bins={s: "screws" for s in screws}))
    assert executor.world is not None
    binned = {p for p, w in executor.world.locations().items() if w == "bin:screws"}
    truth = ground_truth_scene(executor.world.model, hdd_pack, load_cell()).instances
    nearest = {min((t for t in truth if t.label == "screw"), key=lambda t: math.dist(t.position, seen[s].position)).id
               for s in screws}
    assert binned == nearest  # the screws the journal saw, each the model's screw that lay there
    executor.shutdown()
