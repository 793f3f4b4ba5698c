"""Task-space outputs, the kinematic plant, gradient projection and Example 2."""

from __future__ import annotations


import numpy as np
import pytest
import yaml

import planar_closed_form as cf
from conftest import PAPER, ROOT
from ilc_pin.config.sections import load_config, parse_config
from ilc_pin.errors import ConfigError, RobotError
from ilc_pin.experiment import build_experiment
from ilc_pin.learning.redundancy import GradientProjection, JointLimitDistance, Manipulability
from ilc_pin.store.results import load_run
from ilc_pin.model.robot import load_robot
from ilc_pin.model.task import TaskOutput, manipulability

RNG = np.random.default_rng(3)
STATES = [(RNG.uniform(-np.pi, np.pi, 3), RNG.uniform(-2, 2, 3)) for _ in range(10)]


def ex2(name: str, **changes):
    data = yaml.safe_load((PAPER / f"{name}.yaml").read_text())
    data.update(changes)
    return data


@pytest.fixture(scope="module")
def out3() -> TaskOutput:
    return TaskOutput(load_robot("planar_3link"), "ee", [0, 1])


def test_task_position_J_and_J_dot_match_the_closed_form_3link(out3) -> None:
    for q, v in STATES:
        p, J = out3.position_jacobian(q)
        np.testing.assert_allclose(p, cf.tip_position(q, [1, 1, 1]), atol=1e-12)
        np.testing.assert_allclose(J, cf.jacobian(q, [1, 1, 1]), atol=1e-12)
        np.testing.assert_allclose(out3.jacobian_dot(q, v), cf.jacobian_dot(q, v, [1, 1, 1]),
                                   atol=1e-12)


def test_J_and_J_dot_match_finite_differences_of_p(out3) -> None:
    h = 1e-6
    for q, v in STATES:
        fd = np.column_stack([(out3.position_jacobian(q + h * e)[0]
                               - out3.position_jacobian(q - h * e)[0]) / (2 * h)
                              for e in np.eye(3)])
        np.testing.assert_allclose(out3.position_jacobian(q)[1], fd, atol=1e-8)
        fd_dot = (out3.position_jacobian(q + h * v)[1] - out3.position_jacobian(q - h * v)[1]) / (2 * h)
        np.testing.assert_allclose(out3.jacobian_dot(q, v), fd_dot, atol=1e-7)


def test_the_output_is_p_and_J_v_and_G_has_the_papers_blocks(out3) -> None:
    q, v = STATES[0]
    y = out3.measure(q, v)
    J = cf.jacobian(q, [1, 1, 1])
    np.testing.assert_allclose(y, np.concatenate([cf.tip_position(q, [1, 1, 1]), J @ v]),
                               atol=1e-12)
    G = out3.G_all(q[None], v[None])[0]
    np.testing.assert_allclose(G[:2, :3], J, atol=1e-12)
    np.testing.assert_allclose(G[2:, 3:], J, atol=1e-12)
    np.testing.assert_allclose(G[2:, :3], cf.jacobian_dot(q, v, [1, 1, 1]), atol=1e-12)
    assert np.all(G[:2, 3:] == 0)
    simple = TaskOutput(out3.robot, "ee", [0, 1], full_G=False).G_all(q[None], v[None])[0]
    assert np.all(simple[2:, :3] == 0)


def test_starting_on_the_reference_puts_the_output_velocity_on_r2(out3) -> None:
    q0 = np.array([np.pi / 3, -2 * np.pi / 3, 2 * np.pi / 3])
    v0 = out3.initial_velocity(q0, np.array([0.0, np.pi / 2]))
    np.testing.assert_allclose(out3.measure(q0, v0)[2:], [0.0, np.pi / 2], atol=1e-12)


def test_manipulability_is_the_closed_form_and_zero_when_stretched(out3) -> None:
    q, _ = STATES[1]
    J = cf.jacobian(q, [1, 1, 1])
    assert manipulability(out3.jacobians(q[None]))[0] == pytest.approx(
        np.sqrt(np.linalg.det(J @ J.T)), abs=1e-12)
    assert manipulability(out3.jacobians(np.zeros((1, 3))))[0] == pytest.approx(0.0, abs=1e-12)


def test_the_joint_limit_criterion_gradient_is_its_derivative() -> None:
    c = JointLimitDistance(np.array([-1.0, -2.0, 0.0]), np.array([1.0, 3.0, 2.0]))
    q = RNG.uniform(-1, 1, (5, 3))
    numeric = super(JointLimitDistance, c).gradient(q)
    np.testing.assert_allclose(c.gradient(q), numeric, atol=1e-8)
    assert c.value(np.array([[0.0, 0.5, 1.0]]))[0] == 0.0


def test_gradient_projection_moves_only_in_the_null_space_and_climbs_w(tmp_path) -> None:
    exp = build_experiment(parse_config(ex2("ex2a_law2b")))
    trial = exp.runner.run(0, np.zeros((150, 3)))
    learner = exp.loop.phases[0].updates[0].operator.learner
    gp = GradientProjection(learner, Manipulability(exp.output), 5.0)
    delta = gp.delta(trial)
    GPhi = learner.GPhi_all(trial.q[:-1], trial.v[:-1])
    assert np.abs(np.einsum("kij,kj->ki", GPhi, delta)).max() < 1e-12
    grad = Manipulability(exp.output).gradient(trial.q[1:])
    assert np.all(np.einsum("ki,ki->k", grad, delta) >= -1e-12) and np.abs(delta).max() > 0
    zero = GradientProjection(learner, Manipulability(exp.output), 1e-300)
    assert np.abs(zero.delta(trial)).max() < 1e-290


def run(data, tmp_path):
    cfg = parse_config(data)
    return build_experiment(cfg).loop.run(tmp_path / str(cfg.name), cfg.resolved())


@pytest.mark.parametrize("name", ["ex2a_law1a", "ex2a_law2b"])
def test_example_2a_damped_converges_and_records_manipulability(name, tmp_path) -> None:
    s = run(ex2(name), tmp_path)
    assert s["converged"] and s["J"][-1] < 1e-4
    assert len(s["manipulability_mean"]) == len(s["J"]) == len(s["manipulability_min"])
    assert all(1.0 < w < 2.0 for w in s["manipulability_mean"])


@pytest.mark.parametrize("law", [{"law": 1, "operator": "a"},
                                 {"law": 2, "operator": "b", "Lp": 10.0, "Lv": 10.0}])
def test_example_2a_undamped_is_driven_into_a_singular_configuration(law, tmp_path) -> None:
    data = ex2("ex2a_undamped")
    data["learning"]["updates"] = [law]
    s = run(data, tmp_path)
    assert s["stop_reason"] == "singular" and s["iterations"] <= 5
    trials = load_run(tmp_path / "ex2a_undamped").trials
    assert len(trials) == len(s["J"])
    assert trials[-1].extra["singular"].any()


def test_example_2b_raises_the_manipulability_and_relearns_tracking(tmp_path) -> None:
    s = run(ex2("ex2b_manipulability"), tmp_path)
    assert s["converged"] and s["phases"].count("optimise") == 25
    assert s["manipulability_after"] > s["manipulability_before"] + 0.2
    assert s["phases"][-1] == "retrack" and s["J"][-1] < 1e-4


def test_an_unknown_frame_lists_the_frames() -> None:
    data = ex2("ex2a_law2b", output={"type": "task", "frame": "tool", "axes": ["x", "y"]})
    with pytest.raises(RobotError, match="frame 'tool' not in .*frames: .*ee"):
        build_experiment(parse_config(data))


@pytest.mark.parametrize(("axes", "match"), [([], "empty"), (["x", "x"], "repeats")])
def test_an_empty_or_repeated_axis_subset_is_an_error(axes, match) -> None:
    data = ex2("ex2a_law2b", output={"type": "task", "frame": "ee", "axes": axes})
    with pytest.raises(ConfigError, match=match):
        build_experiment(parse_config(data))


def test_a_reference_outside_the_workspace_is_refused_at_start() -> None:
    data = ex2("ex2a_law2b")
    data["reference"]["amplitude"] = 1.0     # the circle spans x in [2.5, 4.5] m:
    data["reference"]["start"] = [2.5, 0.5]  # beyond the 3 m reach of the 3-link arm
    data["initial_state"]["q0"] = [0.0, 0.0, 0.0]
    with pytest.raises(ConfigError, match="leaves the workspace.*reaches at most 3.000 m"):
        build_experiment(parse_config(data))


def test_a_redundancy_criterion_on_a_non_redundant_arm_is_an_error() -> None:
    data = load_config(ROOT / "configs" / "ur5_task_circle.yaml").resolved()
    data["learning"]["redundancy"] = {"alpha": 1.0}
    with pytest.raises(ConfigError, match="not redundant: 3 joints for 3 task coordinates"):
        build_experiment(parse_config(data))


def test_task_pd_needs_a_task_output() -> None:
    data = yaml.safe_load((PAPER / "ex1b_law2b.yaml").read_text())
    data["feedback"] = {"type": "task_pd", "Kp": 1.0, "Kv": 1.0}
    with pytest.raises(ConfigError, match="task_pd' needs a task-space output"):
        build_experiment(parse_config(data))


@pytest.mark.parametrize("name", ["ur5_task_circle", "panda_task_circle"])
def test_real_robot_task_circles_converge(name, tmp_path) -> None:
    cfg = load_config(ROOT / "configs" / f"{name}.yaml")
    s = build_experiment(cfg).loop.run(tmp_path / name, cfg.resolved())
    assert s["converged"] and s["J"][-1] < 1e-6
    if name.startswith("panda"):
        assert s["manipulability_after"] > s["manipulability_before"]
