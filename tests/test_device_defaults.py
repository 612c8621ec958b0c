"""Device models without code (issue 27 item 7) and defaults from the pack: a run's device is one of
the pack's own models (drawn by the seed, printed), a model beside a pack loaded from any folder is
found, and ``--device`` takes a model file's path."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

from tests.conftest import REPO, egrap


def _teardown(*args: str, folder: Path) -> tuple[int, str, str]:
    done = egrap("teardown", "--executor", "kinematic", "--seed", "2", *args, "--run-dir", str(folder), "--no-live")
    return done.returncode, done.stdout, done.stderr


def test_plan_on_the_sim_without_a_device_takes_the_packs_own_model() -> None:
    result = egrap("plan", "--pack", "laptop_14", "--schedule", "--executor", "sim")
    assert "device: ultrabook_14 (drawn by seed 0 from the models of pack 'laptop_14'" in result.stderr
    assert "scene: ground truth: device model 'ultrabook_14'" in result.stderr
    assert "seagate" not in result.stderr


def test_a_model_file_given_by_its_path_is_taken_apart(tmp_path: Path) -> None:
    model = tmp_path / "elsewhere" / "my_ultrabook.yaml"
    model.parent.mkdir()
    shutil.copy(REPO / "device_packs" / "laptop_14" / "models" / "ultrabook_14.yaml", model)
    code, out, err = _teardown("--pack", "laptop_14", "--device", str(model), folder=tmp_path / "run")
    assert code == 0, out + err
    assert f"device {model.resolve()}, seed 2" in err and "result          complete" in out
    report = json.loads((tmp_path / "run" / "report.json").read_text())
    assert report["config"]["device"] == str(model.resolve())  # absolute: a resume finds it from anywhere


def test_a_device_path_that_is_not_a_model_is_refused_before_the_run(tmp_path: Path) -> None:
    missing = tmp_path / "nope.yaml"
    code, _, err = _teardown("--pack", "laptop_14", "--device", str(missing), folder=tmp_path / "run")
    assert code == 2 and err.strip().splitlines()[-1] == f"error: --device {missing}: no such device model file"
    broken = tmp_path / "broken.yaml"
    broken.write_text("egrap_device_model: 1\nname: broken\npack: laptop_14\n")
    code, _, err = _teardown("--pack", "laptop_14", "--device", str(broken), folder=tmp_path / "run")
    assert code == 1 and "Traceback" not in err
    assert f"{broken}:1:1: $: missing required key 'parts'" in err  # the file, what is wrong
    assert not (tmp_path / "run").exists()


def test_a_model_beside_a_pack_loaded_from_its_folder_is_found(tmp_path: Path) -> None:
    pack = tmp_path / "my_laptop"
    shutil.copytree(REPO / "device_packs" / "laptop_14", pack)
    for file, old, new in ((pack / "pack.yaml", "name: laptop_14", "name: my_laptop"),
                           (pack / "models" / "ultrabook_14.yaml", "pack: laptop_14", "pack: my_laptop")):
        file.write_text(file.read_text().replace(old, new))
    code, out, err = _teardown("--pack", str(pack), folder=tmp_path / "run")
    assert code == 0, out + err
    assert "device ultrabook_14, seed 2" in err and "result          complete" in out
    code, _, err = _teardown("--pack", str(pack), "--device", "ultrabook", folder=tmp_path / "run2")
    assert code == 2 and "pack 'my_laptop' has no device model 'ultrabook'; did you mean 'ultrabook_14'?" in err
