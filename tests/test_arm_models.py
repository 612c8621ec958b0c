"""The arm models (device_packs/arms/): their URDF in pybullet with the description's joints and
limits, forward kinematics at the zero pose against UFACTORY's published lengths, cells checked
against them, and the 5-DoF xArm5's reach and wrist in what the sim's tooling arm can do."""
from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from engine.actions.factory import ActionFactory
from engine.cell.arm_models import arm_model, flange_pose, model_names, read_arm_models
from engine.cell.loader import load_cell
from engine.errors import InvalidInputError, UsageError
from engine.pack.model import Pack
from engine.records import FailureReason
from sim.arm_urdf import arm_urdf
from sim.bullet import pb
from sim.ground_truth import ground_truth_scene
from sim.model import load_device_model
from sim.rig import down_orientation
from sim.testbed import SimWorld
from sim.world import UNREACHABLE, SimSettings

# joint limits (rad) as xarm-python-sdk 1.18.4 gives them (XCONF.Robot.JOINT_LIMITS)
SDK_LIMITS = {
    "xArm5": [(-2 * math.pi, 2 * math.pi), (-2.059488, 2.094395), (-3.92699, 0.191986), (-1.692969, math.pi),
              (-2 * math.pi, 2 * math.pi)],
    "UF850": [(-2 * math.pi, 2 * math.pi), (-2.303834612632515, 2.303834612632515),
              (-4.223696789826278, 0.061086523819801536), (-2 * math.pi, 2 * math.pi),
              (-2.1642082724729685, 2.1642082724729685), (-2 * math.pi, 2 * math.pi)],
}
# the flange at the zero pose (m, base frame) from UFACTORY's published D-H lengths (mm)
ZERO_FLANGE = {
    "xArm5": ((53.5 + 77.5 + 76) / 1000, 0.0, (267 + 284.5 - 342.5 - 97) / 1000),
    "xArm6": ((53.5 + 77.5 + 76) / 1000, 0.0, (267 + 284.5 - 342.5 - 97) / 1000),
    "UF850": (150 / 1000, 0.0, (364 + 390 - 426 - 90) / 1000),
}
DOF = {"xArm5": 5, "xArm6": 6, "UF850": 6}


def _loaded(name: str) -> tuple[int, int]:
    """(client, body) of ``name``'s URDF in a fresh headless pybullet."""
    client = pb.connect(pb.DIRECT)
    path = Path(f"/tmp/egrap-test-{name}-{id(client)}.urdf")
    path.write_text(arm_urdf(arm_model(name)))
    try:
        return client, pb.loadURDF(str(path), useFixedBase=True, physicsClientId=client)
    finally:
        path.unlink()


def test_the_bundled_models_are_the_papers_arms_and_the_xarm6() -> None:
    assert model_names() == sorted(DOF)
    assert {name: arm_model(name.lower()).dof for name in DOF} == DOF


@pytest.mark.parametrize("name", sorted(DOF))
def test_the_generated_urdf_loads_with_the_models_joints_and_limits(name: str) -> None:
    client, body = _loaded(name)
    try:
        assert pb.getNumJoints(body, physicsClientId=client) == DOF[name]
        info = [pb.getJointInfo(body, j, physicsClientId=client) for j in range(DOF[name])]
        assert all(i[2] == pb.JOINT_REVOLUTE for i in info)
        limits = [v for i in info for v in (i[8], i[9])]
        assert limits == pytest.approx([v for j in arm_model(name).joints for v in (j.lower, j.upper)], abs=1e-7)
        if name in SDK_LIMITS:
            assert limits == pytest.approx([v for pair in SDK_LIMITS[name] for v in pair], abs=1e-6)
    finally:
        pb.disconnect(physicsClientId=client)


@pytest.mark.parametrize("name", sorted(DOF))
def test_forward_kinematics_at_zero_puts_the_flange_where_the_published_lengths_do(name: str) -> None:
    model = arm_model(name)
    frame = flange_pose(model, [0.0] * model.dof)
    assert [frame[i][3] for i in range(3)] == pytest.approx(ZERO_FLANGE[name], abs=1e-9)
    assert [frame[i][2] for i in range(3)] == pytest.approx([0.0, 0.0, -1.0], abs=1e-9)  # the tool axis down
    client, body = _loaded(name)
    try:
        state = pb.getLinkState(body, model.dof - 1, computeForwardKinematics=True, physicsClientId=client)
        assert state[4] == pytest.approx(ZERO_FLANGE[name], abs=1e-6)
        q = [0.3, -0.4, -0.5, 0.6, 0.2, 0.1][:model.dof]  # and away from zero, pybullet agrees with ours
        for j, v in enumerate(q):
            pb.resetJointState(body, j, v, physicsClientId=client)
        state = pb.getLinkState(body, model.dof - 1, computeForwardKinematics=True, physicsClientId=client)
        assert state[4] == pytest.approx([flange_pose(model, q)[i][3] for i in range(3)], abs=1e-6)
    finally:
        pb.disconnect(physicsClientId=client)


def _cell_file(tmp_path: Path, old: str, new: str) -> Path:
    text = (Path("device_packs/cells/paper_testbed.yaml")).read_text()
    assert old in text
    path = tmp_path / "cell.yaml"
    path.write_text(text.replace(old, new))
    return path


def test_a_cell_naming_an_unknown_model_or_the_wrong_dof_is_refused_where_it_says_so(tmp_path: Path) -> None:
    with pytest.raises(InvalidInputError) as unknown:
        load_cell(_cell_file(tmp_path, "model: xArm5", "model: xArm55"))
    assert "cell.yaml:16:12" in str(unknown.value) and "no arm model 'xArm55'" in str(unknown.value)
    assert "did you mean 'xArm5'" in str(unknown.value)
    with pytest.raises(InvalidInputError) as dof:
        load_cell(_cell_file(tmp_path, "dof: 5", "dof: 6"))
    assert "cell.yaml:18:10" in str(dof.value) and "the xArm5 has 5 joints, not 6" in str(dof.value)
    six = load_cell(_cell_file(tmp_path, "model: xArm5\n    role: Screw removal, close-range perception.\n    dof: 5",
                               "model: xarm6\n    role: Screw removal, close-range perception.\n    dof: 6"))
    assert arm_model(six.arms["tooling"].model).name == "xArm6"  # the xArm6 stays selectable, any case


def test_an_arm_model_file_with_limits_the_wrong_way_round_is_refused_where_it_says_so(tmp_path: Path) -> None:
    path = tmp_path / "arms.yaml"
    path.write_text("egrap_arm_models: 1\nmodels:\n  twist:\n    link_radius: 0.04\n    joints:\n"
                    "      - {origin: [0, 0, 0.2, 0, 0, 0], limits: [-90, 90]}\n"
                    "      - {origin: [0, 0, 0.2, 0, 0, 0], limits: [90, -90]}\n"
                    "      - {origin: [0, 0, 0.2, 0, 0, 0], limits: [-90, 90], axis: [0, 1, 1]}\n")
    with pytest.raises(InvalidInputError) as bad:
        read_arm_models(path)
    assert "arms.yaml:7:48" in str(bad.value) and "lower limit 90 must be below the upper -90" in str(bad.value)
    assert "arms.yaml:8:65" in str(bad.value) and "must be a unit vector" in str(bad.value)
    with pytest.raises(UsageError, match=r"no arm model 'xarm9'.*models: UF850, xArm5, xArm6"):
        arm_model("xarm9")


@pytest.fixture(scope="module")
def world(hdd_pack: Pack):  # type: ignore[no-untyped-def]
    cell = load_cell()
    with SimWorld(cell, load_device_model("samsung", hdd_pack), seed=3,
                  settings=SimSettings(coarse_error=0.0, render_frames=False)) as built:
        yield built


def test_the_paper_cell_builds_an_xarm5_tooling_arm_and_a_uf850(world: SimWorld) -> None:
    assert {name: (rig.model.name, len(rig.joint_ids)) for name, rig in world.rigs.items()} == {
        "tooling": ("xArm5", 5), "manipulation": ("UF850", 6)}
    for name, rig in world.rigs.items():
        assert pb.getNumJoints(rig.body, physicsClientId=world.client) == rig.model.dof
        assert world.at_home(name)


def test_an_action_beyond_the_xarm5s_reach_ends_unreachable_with_the_arm_where_it_was(
        hdd_pack: Pack, world: SimWorld) -> None:
    screw = next(p for p in ground_truth_scene(world.model, hdd_pack, world.cell).instances if p.label == "screw")
    far = dataclasses.replace(screw, position=(screw.position[0] + 0.9, *screw.position[1:]))
    action = ActionFactory(hdd_pack, world.cell.bins).resolve(hdd_pack.templates["unscrew"], far)
    before = world.tool_tip("tooling")
    event = world.run("tooling", action)
    assert (event.success, event.reason) == (False, FailureReason.UNREACHABLE)
    assert "'tooling' (xArm5, 5 joints) cannot reach" in event.detail
    assert event.primitive == "approach" and event.finished == event.started  # refused before it moved
    assert world.tool_tip("tooling") == pytest.approx(before, abs=1e-6)


def test_the_xarm5_cannot_tilt_its_tool_out_of_the_plane_of_its_links_and_the_uf850_can(world: SimWorld) -> None:
    """A 5-DoF xArm5 tilts its tool only in the vertical plane through its base axis (its wrist has
    no joint to lean it sideways); the 6-DoF UF850 leans it either way."""
    for name, reaches_sideways in (("tooling", False), ("manipulation", True)):
        rig = world.rigs[name]
        base = np.asarray(world.cell.arms[name].base)
        target = np.asarray(world.cell.holder) + np.array([0.0, 0.0, 0.08])
        radial = (target - base) * np.array([1.0, 1.0, 0.0])
        radial /= np.linalg.norm(radial)
        sideways = np.array([-radial[1], radial[0], 0.0])
        start = rig.joints.copy()
        _, along = rig.solve(target, down_orientation(-radial, math.radians(25)))
        _, across = rig.solve(target, down_orientation(sideways, math.radians(25)))
        rig.set_joints(start)
        assert along < UNREACHABLE
        assert (across < UNREACHABLE) is reaches_sideways, (name, across)


def test_validate_finds_work_in_the_declared_reach_that_the_xarm5s_joints_fall_short_of(
        tmp_path: Path, hdd_pack: Pack) -> None:
    """A tooling arm moved back with its declared reach stretched to match: the sphere of its reach
    still takes in the holder, the xArm5's links do not; a UF850 on the same base reaches it."""
    from egrap.validation import check_cell_for_pack

    text = Path("device_packs/cells/paper_testbed.yaml").read_text()
    for old, new in (("base: [0.0, -0.45, 0.0]\n    reach: 0.70", "base: [0.0, -0.78, 0.0]\n    reach: 0.95"),
                     ("home: [0.0, -0.25, 0.20]", "home: [0.0, -0.45, 0.20]"),
                     ("screws: {position: [0.22, -0.28, 0.05]}", "screws: {position: [0.22, -0.50, 0.05]}")):
        assert old in text
        text = text.replace(old, new)
    far = tmp_path / "far.yaml"
    far.write_text(text)
    _, problems, _ = check_cell_for_pack(hdd_pack, load_cell(far), far, None)
    assert [(p.line, p.col, p.path) for p in problems] == [(16, 12, "arms.tooling.model")]
    assert "no arm with 'screwdriver' can put its tool tip at" in problems[0].message
    assert "the joints of tooling's xArm5 come" in problems[0].message
    six = tmp_path / "far850.yaml"
    six.write_text(text.replace("model: xArm5", "model: UF850").replace("dof: 5", "dof: 6"))
    assert check_cell_for_pack(hdd_pack, load_cell(six), six, None)[1] == ()
    assert check_cell_for_pack(hdd_pack, load_cell(), Path("device_packs/cells/paper_testbed.yaml"), None)[1] == ()


@pytest.mark.parametrize(("name", "out", "reached"), [("xArm5", 0.6, True), ("xArm5", 0.76, False),
                                                      ("UF850", 0.76, True), ("UF850", 0.92, False)])
def test_the_tool_down_reach_is_the_models(name: str, out: float, reached: bool) -> None:
    """The flange 0.2 m above the base with the tool down: an xArm5 (700 mm reach) gets to 0.6 m out,
    not 0.76 m; a UF850 (850 mm) to 0.76 m, not 0.92 m."""
    from engine.cell.arm_reach import REACHED, tool_down_miss

    assert (tool_down_miss(arm_model(name), (out, 0.0, 0.2)) < REACHED) is reached
