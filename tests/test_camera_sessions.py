"""The camera protocol's back-ends: the sensor conversion a RealSense and a replayed session share,
recorded sessions written and read back, and a sim scan recorded and replayed through the
recorded-session camera finding what it found live."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from egrap.perception.camera_session import INDEX, SessionWriter, read_session
from egrap.perception.loop_scanner import DetectorScanner
from egrap.perception.oracle import OracleDetector
from egrap.perception.realsense import RealSenseCamera
from egrap.perception.sensor_frames import SensorIntrinsics, depth_to_raw, frame_from_sensor
from egrap.perception.session_camera import RecordedCamera, RecordingCamera
from egrap.perception.sim_views import RGBD
from egrap.perception.torch_detector import TorchDetector
from egrap.teardown_run import new_config
from engine.cell.loader import load_cell
from engine.errors import EgrapError, InvalidInputError, UsageError
from engine.pack.model import Pack
from engine.protocols.camera import RgbdFrame, eye_in_hand_pose
from executors.sim import SimExecutor
from executors.sim.camera import SimCamera
from sim.cameras import camera_pose
from sim.poses import matrix

K = SensorIntrinsics(8, 6, 600.0, 601.0, 3.5, 2.5)


def _pose(angle: float, shift: tuple[float, float, float]) -> np.ndarray:
    """A 4x4 pose turned ``angle`` about z and moved by ``shift``."""
    c, s = math.cos(angle), math.sin(angle)
    out = np.eye(4)
    out[:3, :3] = [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
    out[:3, 3] = shift
    return out


def _frame(time: float, seed: int) -> RgbdFrame:
    rng = np.random.default_rng(seed)
    depth = rng.uniform(0.1, 0.5, (K.height, K.width)).astype(np.float32)
    depth[0, :3] = 0.0  # no return
    return RgbdFrame(RGBD, time, rng.integers(0, 256, (K.height, K.width, 3), dtype=np.uint8), depth, K.matrix,
                     _pose(0.3 * seed, (0.1, -0.2, 0.3)))


def test_sensor_frames_carry_metric_depth_and_k_from_the_sdks_intrinsics() -> None:
    raw = np.full((6, 8), 250, dtype=np.uint16)
    raw[1, 2] = 0
    color = np.zeros((6, 8, 3), dtype=np.uint8)
    frame = frame_from_sensor("d435", 4.5, color, raw, 0.001, K, np.eye(4))
    assert frame.depth is not None and frame.depth.dtype == np.float32
    assert frame.depth[0, 0] == pytest.approx(0.25) and frame.depth[1, 2] == 0.0  # 0 stays no return
    assert np.array_equal(frame.intrinsics, np.array([[600.0, 0, 3.5], [0, 601.0, 2.5], [0, 0, 1]]))
    assert SensorIntrinsics.of_matrix(frame.intrinsics, 8, 6) == K
    with pytest.raises(EgrapError, match="depth image must be 8x6 of uint16, aligned"):
        frame_from_sensor("d435", 0.0, color, raw[:, :4], 0.001, K, np.eye(4))
    with pytest.raises(EgrapError, match="colour image must be 8x6 RGB of uint8"):
        frame_from_sensor("d435", 0.0, color.astype(np.float32), raw, 0.001, K, np.eye(4))
    with pytest.raises(EgrapError, match="depth scale must be a positive"):
        frame_from_sensor("d435", 0.0, color, raw, 0.0, K, np.eye(4))


def test_depth_in_millimetres_rounds_and_keeps_no_return() -> None:
    depth = np.array([[0.2504, 0.0, np.inf, 70.0, np.nan, 0.0004]], dtype=np.float32)
    assert depth_to_raw(depth).tolist() == [[250, 0, 0, 0, 0, 0]]


def test_an_eye_in_hand_pose_is_the_flange_pose_times_the_hand_eye() -> None:
    flange = _pose(math.pi / 2, (0.5, 0.0, 0.3))
    mount = _pose(0.0, (0.0, -0.045, 0.05))  # the camera 45 mm off the flange's -y, 50 mm down its axis
    camera = eye_in_hand_pose(flange, mount)
    assert np.allclose(camera[:3, 3], (0.545, 0.0, 0.35))  # flange y is world -x after the quarter turn
    with pytest.raises(ValueError, match="4x4"):
        eye_in_hand_pose(flange, np.eye(3))


def test_a_recorded_session_replays_its_frames_in_order(tmp_path: Path) -> None:
    folder = tmp_path / "session"
    writer = SessionWriter(folder)
    frames = [_frame(1.25, 1), _frame(2.5, 2)]
    for frame in frames:
        writer.write(frame, "tooling")
    camera = RecordedCamera(folder)
    assert (camera.name, camera.arm) == (RGBD, "tooling") and "replayed" in camera.describe()
    for live in frames:
        replayed = camera.capture()
        assert replayed.time == live.time and np.array_equal(replayed.rgb, live.rgb)
        assert np.array_equal(replayed.intrinsics, live.intrinsics)
        assert np.array_equal(replayed.camera_to_world, live.camera_to_world)  # exact: JSON floats round-trip
        assert replayed.depth is not None and live.depth is not None
        assert np.abs(replayed.depth - live.depth).max() <= 0.0005 + 1e-6  # whole millimetres
        assert np.array_equal(replayed.depth == 0, live.depth == 0)
    with pytest.raises(EgrapError, match="all 2 frames of camera 'rgbd_camera' replayed"):
        camera.capture()
    with pytest.raises(UsageError, match="needs a simulator frame with its segmentation"):  # no ground truth kept
        OracleDetector({}).detect(RecordedCamera(folder).capture())
    with pytest.raises(EgrapError, match="not an empty folder"):
        SessionWriter(folder)
    assert SessionWriter(folder, resumed=True).frames == 2  # a resumed run adds to its session


def test_a_bad_index_line_is_located(tmp_path: Path) -> None:
    folder = tmp_path / "session"
    SessionWriter(folder).write(_frame(1.0, 1), "tooling")
    index = folder / INDEX
    good = json.loads(index.read_text())
    bad = dict(good, depth_scale=-1)
    index.write_text("\n".join([json.dumps(good), json.dumps(bad), "{not json", json.dumps(dict(good, rgb=""))]))
    with pytest.raises(InvalidInputError) as caught:
        read_session(folder)
    assert [p.line for p in caught.value.problems] == [2, 3, 4]
    message = str(caught.value)
    assert f"{index}:2:1: $[1]: depth_scale must be a positive number of metres, not -1.0" in message
    assert f"{index}:3:2: $[2]: not JSON" in message and "rgb must be a non-empty string" in message


def test_the_realsense_without_pyrealsense2_says_how_to_get_it() -> None:
    try:
        import pyrealsense2  # noqa: F401
    except ImportError:
        pass
    else:
        pytest.skip("pyrealsense2 is installed here: this checks the message where it is not")
    camera = RealSenseCamera("d435", "tooling", lambda: np.eye(4), np.eye(4))
    with pytest.raises(EgrapError, match=r"needs pyrealsense2 \(pip install egrap\[realsense\]\)"):
        camera.capture()
    with pytest.raises(EgrapError, match="hand-eye transform must be a 4x4"):
        RealSenseCamera("d435", "tooling", lambda: np.eye(4), np.eye(3))


def test_record_is_the_detector_scanners_and_wants_a_new_folder(tmp_path: Path) -> None:
    with pytest.raises(UsageError, match="--record are the detector scanner's"):
        new_config("hdd_3_5", "seagate", 3, None, "kinematic", [], record=str(tmp_path / "s"))
    (tmp_path / "full").mkdir()
    (tmp_path / "full" / "x").write_text("")
    with pytest.raises(UsageError, match=r"--record .*full: not an empty folder"):
        new_config("hdd_3_5", "seagate", 3, None, "sim", [], record=str(tmp_path / "full"))
    config = new_config("hdd_3_5", "seagate", 3, None, "sim", [], record=str(tmp_path / "new"))
    assert config["record"] == str((tmp_path / "new").resolve())


@pytest.mark.slow
def test_a_sim_scan_replayed_from_its_recording_finds_the_same_parts(tmp_path: Path, hdd_pack: Pack) -> None:
    detector, cell, folder = TorchDetector(), load_cell(), tmp_path / "scan"

    def scanner_on(recording: bool) -> tuple[SimExecutor, DetectorScanner]:
        executor = SimExecutor("seagate", seed=4)
        executor.setup(cell)
        executor.load_device(hdd_pack, ())
        live = SimCamera(executor, RGBD)
        camera = RecordingCamera(live, folder) if recording else RecordedCamera(folder)
        return executor, DetectorScanner(executor, detector, hdd_pack, camera=camera)

    executor, live = scanner_on(recording=True)
    seen = live.scan("top")
    live_clock = executor.clock()
    executor.shutdown()
    assert live.frames == len(read_session(folder)) and seen
    executor, replay = scanner_on(recording=False)
    assert "replayed from the recorded session" in replay.source
    again = replay.scan("top")
    assert executor.clock() == pytest.approx(live_clock)  # the arm moved through the same views
    executor.shutdown()
    assert isinstance(replay.camera, RecordedCamera) and replay.camera.taken == live.frames  # every frame, once
    assert [(p.id, p.label) for p in again] == [(p.id, p.label) for p in seen]
    for live_part, replayed in zip(seen, again, strict=True):  # depth kept in whole mm: within a millimetre
        assert math.dist(live_part.position, replayed.position) < 0.001, live_part.id


def test_the_sim_cameras_pose_is_its_flange_pose_times_its_mount(hdd_pack: Pack) -> None:
    executor = SimExecutor("seagate", seed=4)
    executor.setup(load_cell())
    executor.load_device(hdd_pack, ())
    world = executor.world
    assert world is not None
    camera = SimCamera(executor, RGBD)
    spec = world.cameras[RGBD]
    position, orientation = world.body_pose(world.rigs[camera.arm].tool)
    flange = np.eye(4)
    flange[:3, :3], flange[:3, 3] = matrix(orientation), position
    mount = camera_pose(spec, np.zeros(3), np.eye(3))  # the camera in the flange frame
    frame = camera.capture()
    assert camera.arm == "tooling" and frame.camera == RGBD and frame.depth is not None
    assert np.allclose(frame.camera_to_world, eye_in_hand_pose(flange, mount), atol=1e-12)
    with pytest.raises(EgrapError, match="no camera 'nowhere' on an arm of cell"):
        SimCamera(executor, "nowhere").arm  # noqa: B018
    executor.shutdown()
