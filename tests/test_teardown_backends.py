"""``egrap teardown`` takes every registered executor and detector by name, plugins included, built
through the registries; one that cannot serve the run is a one-line error before any record."""
from __future__ import annotations

import shutil
from collections.abc import Iterator
from importlib.metadata import EntryPoint
from pathlib import Path

import numpy as np
import pytest

import engine.protocols.plugins
from egrap.perception.loop_scanner import DetectorScanner
from egrap.perception.onnx_detector import OnnxDetector
from egrap.perception.pack_classes import PackLabelled
from egrap.teardown_run import build_executor, new_config
from engine.cell.loader import load_cell
from engine.errors import UsageError
from engine.pack.loader import load_pack
from engine.pack.model import Pack
from tests.conftest import REPO, egrap
from tests.onnx_writer import yolo_layout_model

PLUGINS = {
    "egrap.executors": [EntryPoint("second_per_action", "tests.plugin_samples:SecondPerActionExecutor",
                                   "egrap.executors")],
    "egrap.detectors": [EntryPoint("bright_spot", "tests.detector_plugin_samples:BrightSpotDetector",
                                   "egrap.detectors")],
}


@pytest.fixture
def installed_plugins(monkeypatch: pytest.MonkeyPatch) -> Iterator[None]:
    """The sample plugins, as if a package declared them in the entry-point groups."""
    monkeypatch.setattr(engine.protocols.plugins, "entry_points", lambda group: PLUGINS.get(group, []))
    yield


def test_a_plugin_executor_takes_a_device_apart_seen_through_the_models_truth(installed_plugins: None,
                                                                               tmp_path: Path) -> None:
    result = egrap("teardown", "--executor", "second_per_action", "--device", "samsung", "--seed", "3",
                   "--run-dir", str(tmp_path / "run"), "--no-live")
    assert result.returncode == 0, result.stderr
    assert "executor second_per_action, scanner oracle (simulated ground truth) (simulated)" in result.stderr
    assert "result          complete" in result.stdout


def test_the_xarm_executor_is_built_and_refuses_a_cell_without_controllers(tmp_path: Path) -> None:
    folder = tmp_path / "run"
    result = egrap("teardown", "--executor", "xarm", "--seed", "1", "--run-dir", str(folder))
    assert result.returncode == 1 and "Traceback" not in result.stderr
    assert "error: cell not fit for the xarm executor" in result.stderr and "has no controller" in result.stderr
    assert not folder.exists()  # refused before any record
    faulted = egrap("teardown", "--executor", "xarm", "--fault", "slip=0.1", "--run-dir", str(folder))
    assert faulted.returncode == 2 and "error: executor 'xarm' has no option faults" in faulted.stderr


def test_the_onnx_detector_is_accepted_and_needs_its_model_and_labels(hdd_pack: Pack, tmp_path: Path) -> None:
    folder = tmp_path / "run"
    result = egrap("teardown", "--detector", "onnx", "--seed", "1", "--run-dir", str(folder))
    assert result.returncode == 2 and "Traceback" not in result.stderr
    assert result.stderr.strip().splitlines()[-1] == ("error: the onnx detector needs its model file (--weights "
                                                      "model.onnx) and its class names in the model's order "
                                                      "(--labels screw,lid,...)")
    assert not folder.exists()
    labels = list(hdd_pack.labels)
    model = tmp_path / "yolo.onnx"
    model.write_bytes(yolo_layout_model(np.zeros((1, 4 + len(labels), 4), np.float32)))
    config = new_config("hdd_3_5", "seagate", 1, "paper_testbed", "sim", [], detector="onnx", weights=str(model),
                        labels=labels)
    executor, scanner = build_executor(config, hdd_pack, load_cell())
    executor.shutdown()
    assert isinstance(scanner, DetectorScanner) and isinstance(scanner.detector, PackLabelled)
    assert isinstance(scanner.detector.inner, OnnxDetector) and scanner.detector.labels == tuple(labels)


def test_a_detector_that_cannot_see_every_label_of_the_pack_is_refused_naming_them(hdd_pack: Pack,
                                                                                   tmp_path: Path) -> None:
    model = tmp_path / "yolo.onnx"
    model.write_bytes(yolo_layout_model(np.zeros((1, 6, 4), np.float32)))
    config = new_config("hdd_3_5", "seagate", 1, "paper_testbed", "sim", [], detector="onnx", weights=str(model),
                        labels=["screw", "lid"])
    with pytest.raises(UsageError, match=r"detector 'onnx' cannot see 8 of the 10 labels of pack 'hdd_3_5': "
                                         r"platter_holder_screw, actuator_screw, platter_holder, platter, actuator, "
                                         r"case_bottom_screw, pcb, case \(its classes: screw, lid\)"):
        build_executor(config, hdd_pack, load_cell())


def test_the_shipped_hdd_detector_is_refused_for_the_laptop_before_any_record(tmp_path: Path) -> None:
    folder = tmp_path / "run"
    result = egrap("teardown", "--pack", "laptop_14", "--seed", "1", "--run-dir", str(folder), "--no-live")
    assert result.returncode == 2 and "Traceback" not in result.stderr and "KeyError" not in result.stderr
    assert ("error: detector 'torch' cannot see 17 of the 17 labels of pack 'laptop_14': bottom_cover_screw, "
            "bottom_cover, battery_connector") in result.stderr
    assert not folder.exists()


def test_a_plugin_detector_is_the_teardowns_by_name(installed_plugins: None, hdd_pack: Pack) -> None:
    config = new_config("hdd_3_5", "seagate", 1, "paper_testbed", "sim", [], detector="bright_spot")
    with pytest.raises(UsageError, match=r"detector 'bright_spot' cannot see 10 of the 10 labels .* "
                                         r"\(its classes: spot\)"):
        build_executor(config, hdd_pack, load_cell())  # built by name from the registry, then checked


def test_the_pack_names_its_detector_and_a_run_sees_with_it_unless_told_otherwise(tmp_path: Path) -> None:
    pack_dir = tmp_path / "laptop_14"
    shutil.copytree(REPO / "device_packs" / "laptop_14", pack_dir)
    the_pack = load_pack(pack_dir)
    labels = list(the_pack.labels)
    (pack_dir / "detector").mkdir()
    (pack_dir / "detector" / "laptop.onnx").write_bytes(yolo_layout_model(np.zeros((1, 4 + len(labels), 4),
                                                                                   np.float32)))
    pack_file = pack_dir / "pack.yaml"
    named = f"detector: {{backend: onnx, weights: detector/laptop.onnx, labels: [{', '.join(labels)}]}}\n"
    pack_file.write_text(pack_file.read_text().replace("detector_classes:", named + "detector_classes:"))
    config = new_config(str(pack_dir), None, 1, None, "sim", [])
    assert config["detector"] == "onnx" and config["weights"] == str((pack_dir / "detector" / "laptop.onnx").resolve())
    executor, scanner = build_executor(config, load_pack(pack_dir), load_cell("laptop_cell"))
    executor.shutdown()
    assert isinstance(scanner, DetectorScanner) and isinstance(scanner.detector, PackLabelled)
    assert isinstance(scanner.detector.inner, OnnxDetector) and scanner.detector.labels == tuple(labels)
    assert new_config(str(pack_dir), None, 1, None, "sim", [], detector="torch")["detector"] == "torch"
    (pack_dir / "detector" / "laptop.onnx").unlink()
    with pytest.raises(UsageError, match=r"pack 'laptop_14' names its detector's weights .*laptop.onnx: no such file"):
        new_config(str(pack_dir), None, 1, None, "sim", [])


def test_validate_refuses_a_pack_detector_no_registry_has_or_given_options_it_takes_not(tmp_path: Path) -> None:
    pack_dir = tmp_path / "laptop_14"
    shutil.copytree(REPO / "device_packs" / "laptop_14", pack_dir)
    pack_file = pack_dir / "pack.yaml"
    original = pack_file.read_text()
    line = original[:original.index("detector_classes:")].count("\n") + 1
    for named, expected in [
            ("{backend: onxx, weights: laptop.onnx}", f"{line}:21: detector.backend: no detector 'onxx'; did you "
                                                      "mean 'onnx'? (available: onnx, oracle, torch)"),
            ("{backend: oracle, labels: [screw]}", f"{line}:29: detector.labels: detector 'oracle' takes no labels "
                                                   "(its options: label_of_body, noise, seed)")]:
        pack_file.write_text(original.replace("detector_classes:", f"detector: {named}\ndetector_classes:"))
        result = egrap("validate", str(pack_dir), cwd=tmp_path)
        assert result.returncode == 1 and f"laptop_14/pack.yaml:{expected}" in result.stdout.splitlines(), result
    pack_file.write_text(original.replace("detector_classes:", "detector: {backend: oracle}\ndetector_classes:"))
    assert egrap("validate", str(pack_dir), cwd=tmp_path).returncode == 0
