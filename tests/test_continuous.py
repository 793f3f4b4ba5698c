"""Continuous joints (nq != nv): configs in joint angles, Pinocchio's integrate/difference."""

from __future__ import annotations

import numpy as np
import pytest

from ilc_pin.config.sections import parse_config
from ilc_pin.errors import ConfigError
from ilc_pin.experiment import build_experiment
from ilc_pin.learning.linearization import Linearizer
from ilc_pin.loop import LearningLoop
from ilc_pin.model.robot import load_robot

START = [0.3, 3.14, 3.14, -0.2, 3.14, 0.1]  # joints 2, 3, 5 are limited to about (0.3 .. 0.8, 5.5 .. 6) rad


def kinova(**changes) -> dict:
    data = {
        "robot": {"source": "kinova"}, "time": {"dt": 0.001, "T": 2.0},
        "reference": {"type": "circle", "amplitude": 0.2, "omega": np.pi, "axes": [1, 2],
                      "start": START},
        "feedback": {"type": "pd", "Kp": "auto", "Kv": "auto"},
        "learning": {"updates": [{"law": "norm_optimal"}]},
        "stop": {"tolerance": 1e-6, "max_iterations": 6}}
    data.update(changes)
    return data


def test_kinova_has_continuous_joints() -> None:
    robot = load_robot("kinova")
    assert (robot.nq, robot.nv) == (9, 6) and not robot.euclidean


def test_angles_and_configurations_round_trip_through_integrate_and_difference() -> None:
    robot = load_robot("kinova")
    theta = np.array([3.0, 1.0, 2.0, -3.0, 4.0, 7.0])  # 7 rad on a continuous joint
    q = robot.configuration(theta)
    assert q.shape == (9,)
    back = robot.angles(q, around=theta - 0.1)
    np.testing.assert_allclose(back, theta, atol=1e-12)  # read near `around`, no wrap
    assert abs(robot.angles(q)[5] - (7.0 - 2 * np.pi)) < 1e-12  # near 0 by default


def test_limits_are_per_joint_angle_and_open_on_continuous_joints() -> None:
    lim = load_robot("kinova").limits
    assert lim.q_min.shape == lim.q_max.shape == (6,)
    assert np.isinf(lim.q_min[[0, 3, 5]]).all() and np.isinf(lim.q_max[[0, 3, 5]]).all()
    assert np.isfinite(lim.q_min[[1, 2, 4]]).all() and (lim.q_min[[1, 2, 4]] > 0.3).all()


def test_nine_values_for_q0_explain_joint_angles() -> None:
    data = kinova(initial_state={"q0": [0.0] * 9})
    with pytest.raises(ConfigError, match="'initial_state.q0': expected 6 joint angles, got "
                       "9 values; 'kinova' has continuous joints"):
        build_experiment(parse_config(data))


def test_the_reference_start_is_six_joint_angles() -> None:
    exp = build_experiment(parse_config(kinova()))
    np.testing.assert_allclose(exp.robot.angles(exp.runner.q0), START, atol=1e-12)
    assert exp.runner.r.shape[1] == 12


def test_the_linearization_matches_finite_differences_of_the_closed_loop_step() -> None:
    exp = build_experiment(parse_config(kinova(time={"dt": 0.001, "T": 0.2})))
    trial = exp.runner.run(0, np.zeros((200, 6)))
    lin = Linearizer(exp.learner)(trial)
    robot, plant, out, fb = exp.robot, exp.plant, exp.output, exp.feedback

    def step(x: np.ndarray, k: int) -> np.ndarray:  # x in tangent coordinates at trial.q[k]
        q = robot.integrate(trial.q[k][None], x[None, :6])[0]
        v = trial.v[k] + x[6:]
        q1, v1 = plant.step(q, v, trial.u_ff[k] + fb(trial.r[k] - out.measure(q, v), v))
        return np.concatenate([robot.angles(q1, robot.angles(trial.q[k + 1])), v1])

    k, h = 120, 1e-6
    A = np.column_stack([(step(h * d, k) - step(-h * d, k)) / (2 * h) for d in np.eye(12)])
    np.testing.assert_allclose(A, lin.A[k], atol=1e-7)


def test_a_joint_space_circle_is_learned_on_kinova(tmp_path) -> None:
    exp = build_experiment(parse_config(kinova()))
    summary = exp.loop.run(tmp_path / "run", exp.resolved_config)
    assert summary["stop_reason"] == "converged" and summary["J"][-1] < 1e-6
    assert isinstance(exp.loop, LearningLoop) and summary["iterations"] <= 4


def test_the_kinematic_plant_refuses_continuous_joints_naming_the_field() -> None:
    with pytest.raises(ConfigError, match="'plant.type': the kinematic plant .*continuous"):
        build_experiment(parse_config(kinova(plant={"type": "kinematic"},
                                             feedback={"type": "none"})))
