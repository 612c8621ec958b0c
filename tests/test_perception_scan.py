"""Scans of each layer in the sim become the scene the engine plans from: every part of the layer
found by the shipped detector, poses close to the model's ground truth, a scene file egrap plan reads."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from egrap.perception.oracle import OracleDetector
from egrap.perception.scan import advance_to_layer, scan_layer, scan_scene
from egrap.perception.sim_views import label_map
from egrap.perception.torch_detector import TorchDetector
from egrap.perception.truth_match import match_parts
from engine.cell.loader import load_cell
from engine.errors import UsageError
from engine.pack.model import Pack
from engine.scene.loader import load_scene
from sim.ground_truth import ground_truth_scene
from sim.model import load_device_model
from sim.testbed import SimWorld
from sim.world import SimSettings
from tests.conftest import egrap

# L2's small screws are the shipped detector's weak classes (docs/perception.md): a scan may miss
# a few of them; L1 and L3 are perceived whole
ALLOWED_MISSES = {"L1": 0, "L2": 3, "L3": 0}


@pytest.mark.slow
def test_each_layer_is_perceived_by_the_shipped_detector(hdd_pack: Pack) -> None:
    cell = load_cell()
    model = load_device_model("western_digital", hdd_pack)
    truth = ground_truth_scene(model, hdd_pack, cell).instances
    detector = TorchDetector()
    with SimWorld(cell, model, seed=11, settings=SimSettings(render_frames=False)) as world:
        for layer in ("L1", "L2", "L3"):
            if layer != "L1":
                advance_to_layer(world, hdd_pack, layer)
            scan = scan_layer(world, detector, hdd_pack, layer)
            want = [t for t in truth if hdd_pack.labels[t.label].layer == layer]
            matched = match_parts(scan.parts, want)
            assert len(matched.missed) <= ALLOWED_MISSES[layer], (layer, matched.missed)
            assert matched.spurious == 0, layer
            screws = [e for part, e in matched.error.items() if "screw" in part]
            assert np.median(screws) < 0.002, layer
            assert max(matched.error.values()) < 0.01, layer
            appeared = {e.track for e in scan.events if e.kind.value == "appeared"}
            assert {p.track for p in scan.parts} <= appeared


@pytest.mark.slow
def test_scan_cli_writes_a_scene_that_plan_runs_on(tmp_path: Path, hdd_pack: Pack) -> None:
    out = tmp_path / "l1.yaml"
    result = egrap("scan", "--device", "seagate", "--layer", "L1", "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert "8 parts (1 lid, 7 screw)" in result.stdout and "simulated" in result.stdout
    scene = load_scene(out, hdd_pack)
    assert sorted(p.label for p in scene.instances) == ["lid"] + ["screw"] * 7
    assert scene.side == "top" and "perceived: detector 'torch'" in yaml.safe_load(out.read_text())["description"]
    plan = egrap("plan", "--pack", "hdd_3_5", "--scene", str(out))
    assert plan.returncode == 0, plan.stderr
    assert "screw#7" in plan.stdout and "lid#1" in plan.stdout


@pytest.mark.slow
def test_oracle_scan_says_it_is_an_oracle(tmp_path: Path) -> None:
    out = tmp_path / "oracle.yaml"
    result = egrap("scan", "--device", "samsung", "--detector", "oracle", "--noise", "centre_px=1", "--out", str(out))
    assert result.returncode == 0, result.stderr
    assert "oracle: simulator ground truth, not a detector" in yaml.safe_load(out.read_text())["description"]
    assert "oracle" in result.stdout
    refused = egrap("scan", "--device", "samsung", "--layer", "L9", "--out", str(out))
    assert refused.returncode == 2 and "no layer 'L9'" in refused.stderr


@pytest.mark.slow
def test_scene_ids_follow_labels(hdd_pack: Pack) -> None:
    with SimWorld(load_cell(), load_device_model("samsung", hdd_pack), seed=2) as world:
        scan = scan_layer(world, OracleDetector(label_map(world)), hdd_pack, "L1")
    scene = scan_scene(scan, hdd_pack, (0.0, -0.25, 0.2), "test")
    assert sorted(p.id for p in scene.instances)[:2] == ["lid#1", "screw#1"]
    with pytest.raises(UsageError, match="no layer 'L4'"):
        scan_layer(world, OracleDetector({}), hdd_pack, "L4")
