"""Robots by name: every example-robot-data URDF, hand-written arms and legs, `ilc-pin robots`."""

from __future__ import annotations

import importlib.metadata
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

from ilc_pin.cli import main
from ilc_pin.config.sections import load_config
from ilc_pin.errors import IlcError, RobotError
from ilc_pin.experiment import build_experiment
from ilc_pin.model.registry import HAND_WRITTEN, data_package_robots, known_robot_names, registry
from ilc_pin.model.catalogue import describe
from ilc_pin.model.robot import load_robot


def installed_urdfs() -> set[str]:
    """URDF files of the installed data package, read from its metadata independently."""
    dist = importlib.metadata.distribution("example-robot-data")
    return {str(f).split("example-robot-data/robots/", 1)[1] for f in dist.files or ()
            if str(f).endswith(".urdf") and "example-robot-data/robots/" in str(f)}


def test_every_urdf_of_the_data_package_has_a_name() -> None:
    named = {e.urdf for e in registry().values() if not e.local}
    assert named == installed_urdfs()
    assert len(installed_urdfs()) > 50  # the whole package, not a short list


def test_scanned_names_come_from_the_file_names() -> None:
    assert registry()["solo12"].urdf == "solo_description/robots/solo12.urdf"
    assert registry()["z1"].urdf == "z1_description/urdf/z1.urdf"
    assert registry()["ur10_joint_limited"].urdf.endswith("ur10_joint_limited_robot.urdf")
    # two packages ship an anymal.urdf: both keep a name
    assert {"anymal_b_simple_anymal", "anymal_c_simple_anymal"} <= set(registry())


def test_the_robots_command_lists_name_dof_base_and_tool(capsys) -> None:
    assert main(["robots"]) == 0
    lines = capsys.readouterr().out.splitlines()[1:-1]  # the last line counts the unusable
    rows = {line.split()[0]: line.split() for line in lines if not line.startswith(" ")}
    assert set(rows) == set(known_robot_names())
    assert rows["panda"][1:4] == ["7", "fixed", "panda_hand"]
    assert rows["kinova"][1:4] == ["6", "fixed", "j2s6s200_end_effector"]
    assert rows["solo_leg"][1:4] == ["2", "floating", "FL_FOOT"]
    assert rows["tiago_arm"][1:4] == ["7", "floating", "arm_tool_link"]
    assert rows["solo12"][1:3] == ["12", "floating"]


def test_the_robots_command_rejects_an_unknown_name_with_exit_2(capsys) -> None:
    assert main(["robots", "pandaa"]) == 2
    assert "unknown robot 'pandaa'" in capsys.readouterr().err


def test_a_leg_of_a_floating_base_robot_is_a_fixed_base_chain() -> None:
    leg = load_robot("solo_leg")
    assert leg.joint_names == ["FL_HFE", "FL_KFE"] and leg.nq == leg.nv == 2
    # the trunk is welded to the world: gravity pulls the hanging leg, nothing else moves
    hanging = np.linalg.norm(leg.n(leg.neutral(), np.zeros(2)))  # straight down
    assert abs(leg.n(np.array([0.5, 0.0]), np.zeros(2))[0]) > 1000 * hanging


def test_active_joints_from_the_config_keep_one_chain(write_config) -> None:
    path = write_config({
        "robot": {"source": "solo12", "active_joints": ["HR_HAA", "HR_HFE", "HR_KFE"]},
        "time": {"dt": 0.01, "T": 0.1},
        "reference": {"type": "cosine", "amplitude": [0.1, 0.1, 0.1], "omega": 3.0,
                      "start": [0.0, 0.0, 0.0]}})
    exp = build_experiment(load_config(path))
    assert exp.robot.joint_names == ["HR_HAA", "HR_HFE", "HR_KFE"]


def test_locked_and_active_joints_together_are_an_error_naming_the_field(write_config) -> None:
    path = write_config({
        "robot": {"source": "solo_leg", "active_joints": ["FL_HFE"], "locked_joints": ["FL_KFE"]},
        "time": {"dt": 0.01, "T": 0.1},
        "reference": {"type": "cosine", "amplitude": [0.1], "omega": 3.0, "start": [0.0]}})
    with pytest.raises(IlcError, match="'robot.active_joints': give either locked_joints or "
                       "active_joints"):
        build_experiment(load_config(path))


def test_a_urdf_named_relative_to_the_data_package_loads(write_config) -> None:
    robot = load_robot("kinova_description/robots/kinova.urdf")
    assert robot.urdf_path == data_package_robots() / "kinova_description/robots/kinova.urdf"
    path = write_config({
        "robot": {"source": "xarm_description/urdf/xarm7.urdf"},
        "time": {"dt": 0.01, "T": 0.1},
        "reference": {"type": "cosine", "amplitude": [0.1] * 7, "omega": 3.0,
                      "start": [0.0] * 7}})
    assert build_experiment(load_config(path)).robot.nv == 7


def test_the_unknown_name_error_lists_names_and_says_how_to_give_a_path() -> None:
    with pytest.raises(RobotError) as info:
        load_robot("xarm8")
    text = str(info.value)
    assert "give a URDF path" in text and "relative to the config file" in text
    assert "kinova_description/robots/kinova.urdf" in text
    assert all(name in text for name in ("panda", "solo12", "tiago_arm", "xarm7"))


def test_a_locked_joint_whose_name_a_link_shares_is_locked() -> None:
    # so100's joint `gripper` moves the link `gripper`: Pinocchio's reduction alone fails
    full = pin.buildModelFromUrdf(str(data_package_robots() / registry()["so100"].urdf))
    with pytest.raises(ValueError, match="Several frames match"):
        pin.buildReducedModel(full, [full.getJointId("gripper")], pin.neutral(full))
    robot = load_robot("so100", locked_joints=["gripper"])
    assert "gripper" not in robot.joint_names and robot.nv == full.nv - 1
    names = [(f.name, f.type) for f in robot.model.frames if f.name == "gripper"]
    assert (("gripper", pin.FrameType.BODY) in names and len(names) == 2)
    assert robot.model.frames[robot.frame_id("gripper")].type == pin.FrameType.BODY
    robot.visual_model()  # the geometry is reduced the same way


def test_locking_a_leg_joint_of_anymal_works_although_links_share_joint_names() -> None:
    robot = load_robot("anymal_c_simple_anymal", locked_joints=["LF_HAA"])
    assert robot.nv == 11


def test_the_tip_of_the_moving_chain_is_the_last_link_not_a_locked_branch() -> None:
    leg = load_robot("solo", active_joints=["HL_HFE", "HL_KFE"])
    assert leg.tip_frame() == "HL_FOOT"  # the model's last frame is HR_FOOT, a locked leg
    assert leg.frame_names[-1] == "HR_FOOT"
    assert load_robot("ur5").tip_frame() in ("tool0", "ee_link")


def test_the_viewer_traces_the_tip_of_the_moving_chain_by_default() -> None:
    from ilc_pin.viewer.scene import end_effector_frame

    tiago = load_robot("tiago_arm")
    assert end_effector_frame(tiago) == "arm_tool_link"
    leg = load_robot("solo", active_joints=["HL_HFE", "HL_KFE"])
    assert end_effector_frame(leg) == "HL_FOOT"


@pytest.mark.parametrize("name", sorted(HAND_WRITTEN))
def test_every_hand_written_entry_describes_itself(name: str) -> None:
    info = describe(name)
    assert info.problem == "" and info.dof == load_robot(name).nv
    assert info.tool == HAND_WRITTEN[name].end_effector


def test_a_missing_task_frame_names_the_config_field(write_config) -> None:
    path = write_config({
        "robot": {"source": "ur5"}, "time": {"dt": 0.01, "T": 0.1},
        "reference": {"type": "circle", "amplitude": 0.05, "omega": 3.0},
        "output": {"type": "task", "frame": "tool9", "axes": ["x", "y", "z"]}})
    with pytest.raises(RobotError, match="'output.frame': frame 'tool9' not in robot 'ur5'"):
        build_experiment(load_config(path))


def test_configs_may_name_robots_by_path_relative_to_the_config(tmp_path: Path) -> None:
    urdf = Path(load_robot("planar_2link").urdf_path)
    (tmp_path / "arm.urdf").write_text(urdf.read_text())
    (tmp_path / "c.yaml").write_text(yaml.safe_dump({
        "robot": {"source": "arm.urdf"}, "time": {"dt": 0.01, "T": 0.1},
        "reference": {"type": "cosine", "amplitude": [0.1, 0.1], "omega": 3.0,
                      "start": [0.0, 0.0]}}))
    assert build_experiment(load_config(tmp_path / "c.yaml")).robot.urdf_path == \
        (tmp_path / "arm.urdf").resolve()


def test_the_robots_listing_captures_urdfdoms_own_lines_and_shows_no_machine_path() -> None:
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "ilc_pin", "robots"], capture_output=True,
                         text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert "Error:" not in out.stderr + out.stdout and "urdf_parser" not in out.stderr
    assert str(data_package_robots()) not in out.stdout
    assert "cannot load: The file ur_description/urdf/ur3.urdf" in out.stdout


@pytest.mark.parametrize("name", ["allegro_left_hand", "icub", "human"])
def test_a_registry_urdf_that_fails_the_physics_check_is_listed_as_unusable_with_why(
        name: str) -> None:
    info = describe(name)
    assert info.dof and info.unusable.startswith("invalid URDF") and "inertia" in info.unusable
    with pytest.raises(RobotError):
        load_robot(name)


def test_a_usable_registry_robot_is_not_marked() -> None:
    assert describe("ur5").unusable == "" and describe("panda").locked == (
        "panda_finger_joint1", "panda_finger_joint2")


@pytest.mark.parametrize("name,gripper", [("so100", "gripper"), ("so101", "gripper"),
                                          ("z1", "jointGripper")])
def test_a_registry_arms_gripper_is_locked_by_default_and_listed(name: str, gripper: str,
                                                                  capsys) -> None:
    robot = load_robot(name)
    assert robot.locked_joints == (gripper,) and gripper not in list(robot.model.names)
    assert main(["robots", name]) == 0
    assert f"[locked: {gripper}]" in capsys.readouterr().out
    assert load_robot(name, locked_joints=[]).nv == robot.nv + 1  # the config can unlock it


def test_a_hand_whose_every_joint_is_a_finger_keeps_its_joints() -> None:
    assert describe("allegro_left_hand").locked == ()
