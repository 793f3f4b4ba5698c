"""A reference placed relative to the robot (reference type robot_circle, templates)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ilc_pin.config.sections import parse_config
from ilc_pin.errors import ConfigError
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


def _task_template(robot: str, *sets: str):
    from ilc_pin.config.sections import load_config

    return load_config(Path(__file__).resolve().parents[1] / "configs/templates/task_circle.yaml",
                       [f"robot.source={robot}", *sets])


@pytest.mark.parametrize("robot", ["planar_3link", "ur5", "panda", "so100"])
def test_a_task_circle_whose_path_stays_clear_keeps_the_most_manipulable_start(robot) -> None:
    from ilc_pin.experiment import place
    from ilc_pin.model import placement
    from ilc_pin.model.build import build_robot
    from ilc_pin.model.task import task_frame_and_axes

    cfg = _task_template(robot)
    arm = build_robot(cfg.robot)
    frame, axes = task_frame_and_axes(cfg, arm)
    assert np.array_equal(place(cfg, arm).theta0, placement.task_start(arm, frame, axes))


def test_a_task_circle_that_passes_near_a_singularity_moves_to_a_start_that_clears_it() -> None:
    from ilc_pin.experiment import build_experiment, place
    from ilc_pin.model import placement
    from ilc_pin.model.build import build_robot
    from ilc_pin.model.task import least_manipulable, task_frame_and_axes

    cfg = _task_template("planar_3link", "reference.fraction=0.2")
    arm = build_robot(cfg.robot)
    frame, axes = task_frame_and_axes(cfg, arm)
    first = placement.task_start(arm, frame, axes)
    chosen = place(cfg, arm)
    assert not np.array_equal(chosen.theta0, first)
    exp = build_experiment(cfg)
    k, ratio, miss = least_manipulable(exp.output, exp.runner.r, exp.runner.q0, cfg.time.dt)
    assert ratio > 1.5 * exp.output.singular_threshold and miss < 1e-3 * chosen.amplitude


def test_a_task_circle_no_start_can_follow_clear_of_singularities_is_refused_with_why() -> None:
    from ilc_pin.experiment import build_experiment

    cfg = _task_template("planar_3link", "output.singular_threshold=0.7")
    with pytest.raises(ConfigError, match=r"passes near a singular posture of 'planar_3link' "
                       r"from each of the 8 most manipulable start postures.*reference.fraction"):
        build_experiment(cfg)
