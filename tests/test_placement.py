"""A reference placed relative to the robot (reference type robot_circle, templates)."""

from __future__ import annotations

import numpy as np

from ilc_pin.config.sections import parse_config
from ilc_pin.experiment import build_experiment
from ilc_pin.model.placement import joint_circle, movable_axes, ranges, task_circle
from ilc_pin.model.robot import load_robot


def test_the_joint_circle_runs_in_the_two_heaviest_joints_centred_in_their_range() -> None:
    panda = load_robot("panda")
    p = joint_circle(panda, 0.1)
    centre, span = ranges(panda)
    M = np.diag(panda.M(panda.configuration(centre)))
    assert set(p.axes) == set(np.argsort(-M)[:2])
    i, j = p.axes
    assert np.isclose(p.amplitude, 0.1 * min(span[i], span[j]))
    assert np.isclose(p.theta0[i] + p.amplitude, centre[i]) and p.theta0[j] == centre[j]


def test_the_joint_circle_stays_inside_the_joint_limits_on_every_arm() -> None:
    for name in ("ur5", "panda", "kinova", "xarm7", "tiago_arm", "solo_leg"):
        data = {"robot": {"source": name}, "time": {"dt": 0.01, "T": 2.0},
                "reference": {"type": "robot_circle", "omega": np.pi, "fraction": 0.25}}
        exp = build_experiment(parse_config(data))
        theta = exp.runner.r[:, :exp.robot.nv]
        lim = exp.robot.limits
        assert (theta >= lim.q_min - 1e-12).all() and (theta <= lim.q_max + 1e-12).all(), name


def test_a_planar_arm_tracks_the_two_axes_of_its_plane() -> None:
    arm = load_robot("planar_3link")
    assert movable_axes(arm, "ee") == [0, 1]
    assert movable_axes(load_robot("ur5"), "tool0") == [0, 1, 2]


def test_the_task_circle_is_sized_to_the_reach_and_starts_at_a_manipulable_posture() -> None:
    from ilc_pin.model.placement import reach

    ur5 = load_robot("ur5")
    p = task_circle(ur5, "tool0", [0, 1, 2], 0.05)
    assert np.isclose(p.amplitude, 0.05 * reach(ur5, "tool0")[1]) and p.axes == (0, 1)
    J = ur5.jacobian(p.theta0, "tool0")[:3]
    J_mid = ur5.jacobian(ranges(ur5)[0], "tool0")[:3]
    assert np.linalg.det(J @ J.T) > 1.5 * np.linalg.det(J_mid @ J_mid.T)  # mid-range: a candidate


def test_frame_and_axes_auto_pick_the_tool_and_its_axes() -> None:
    data = {"robot": {"source": "panda"}, "time": {"dt": 0.01, "T": 2.0},
            "reference": {"type": "robot_circle", "omega": np.pi, "fraction": 0.05},
            "output": {"type": "task", "frame": "auto", "axes": "auto"}}
    exp = build_experiment(parse_config(data))
    assert exp.output.frame == "panda_hand" and exp.output.axes == [0, 1, 2]
