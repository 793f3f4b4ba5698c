"""`ilc-pin check` predicts, before any trial, what the learning runs then do."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from types import SimpleNamespace

from noilc_helpers import NOILC, PAPER, PlanarTaskOutput, config, config_data
from conftest import ROOT
from ilc_pin.check import (check, iteration_matrix, reference_states, reference_trial,
                           spectral_radius)
from ilc_pin.cli import main
from ilc_pin.config.sections import load_config
from ilc_pin.experiment import build_experiment
from ilc_pin.learning.linearization import Linearizer
from ilc_pin.model.reference import Circle
from ilc_pin.model.robot import load_robot

LEARNING = ["ex1a_law1a", "ex1b_law1a", "ex1b_law1a_const_inertia", "ex1b_law1a_law2b",
            "ex1b_law2a", "ex1b_law2b", "ex1b_law2c", "ex1c_step_law2b"]


def run_and_check(path, tmp_path):
    cfg = load_config(path)
    [result] = check(build_experiment(cfg))
    summary = build_experiment(cfg).loop.run(tmp_path, cfg.resolved())
    return result, summary


@pytest.mark.parametrize("name, converges", [("ex1b_law2a", False), ("ex1b_law2b", True)])
def test_the_verdict_for_laws_2a_and_2b_is_what_the_runs_do(name, converges, tmp_path) -> None:
    result, summary = run_and_check(PAPER / f"{name}.yaml", tmp_path)
    assert result.converges is converges
    assert summary["stop_reason"] == ("converged" if converges else "diverged")


@pytest.mark.parametrize("name", LEARNING)
def test_the_verdict_agrees_with_the_run_for_every_paper_config(name, tmp_path) -> None:
    result, summary = run_and_check(PAPER / f"{name}.yaml", tmp_path)
    assert result.converges is (summary["stop_reason"] == "converged"), result.verdict


def test_law_2a_converges_asymptotically_but_not_monotonically() -> None:
    [result] = check(build_experiment(load_config(PAPER / "ex1b_law2a.yaml")))
    assert np.abs(result.rho_k).max() < 1e-12  # condition (11) holds with rho = 0
    assert result.spectral_radius < 1.0 < 10.0 < result.sigma_max
    assert "transient growth" in result.verdict


def test_condition_11_for_operator_b_lies_in_the_range_the_paper_quotes() -> None:
    [result] = check(build_experiment(load_config(PAPER / "ex1b_law2b.yaml")))
    assert 0.83 < result.rho_k.min() and result.rho_k.max() < 0.96  # paper: 0.83 .. 0.96


def test_spectral_radius_of_a_block_triangular_matrix_is_that_of_its_diagonal_blocks(
) -> None:
    rng = np.random.default_rng(4)
    T = np.tril(rng.normal(scale=0.1, size=(20, 20)))  # well conditioned: eigvals reliable
    T[np.triu_indices(20, 1)] = 0.0
    for k in range(0, 20, 2):
        T[k:k + 2, k:k + 2] = rng.normal(size=(2, 2))
    assert np.isclose(spectral_radius(T, 2), np.abs(np.linalg.eigvals(T)).max(), rtol=1e-9)
    full = T + 1e-3 * rng.normal(size=T.shape)  # not triangular: the full eigensolver
    assert np.isclose(spectral_radius(full, 2), np.abs(np.linalg.eigvals(full)).max())


def test_the_iteration_matrix_of_a_causal_law_is_block_lower_triangular() -> None:
    exp = build_experiment(load_config(PAPER / "ex1b_law1a.yaml"))
    trial = reference_trial(exp)
    lin = Linearizer(exp.learner).along(trial.q, trial.v, trial.u, trial.u_ff)
    T, _ = iteration_matrix(list(exp.loop.phases[0].updates), trial, lin)
    assert np.all(np.triu(T, 2) == 0.0)
    blocks = T.reshape(100, 2, 100, 2)[np.arange(100), :, np.arange(100), :]
    # Law 1 weighs e_{k+1} by 1/2, and the pseudoinverse inverts the one-step response.
    assert np.isclose(spectral_radius(T, 2), 0.5, atol=0.02)
    assert np.abs(np.linalg.eigvals(blocks)).max() == spectral_radius(T, 2)


def test_norm_optimal_iteration_matrix_contracts_monotonically() -> None:
    [result] = check(build_experiment(load_config(NOILC / "ex1b_noilc.yaml")))
    assert result.rho_k is None  # no local gain L_k
    assert result.sigma_max < 1.0 and np.isclose(result.spectral_radius, result.sigma_max)
    assert result.converges and result.J_pred[1] < 1e-4


def test_the_q_filter_enters_the_iteration_matrix() -> None:
    data = config_data(PAPER / "ex1b_law2b.yaml")
    plain = check(build_experiment(config(data)))[0]
    data["learning"]["q_filter"] = {"cutoff_hz": 10.0}
    filtered = check(build_experiment(config(data)))[0]
    assert filtered.spectral_radius != pytest.approx(plain.spectral_radius, rel=1e-6)


def test_cli_check_prints_the_numbers_and_exits_by_verdict(capsys) -> None:
    assert main(["check", str(PAPER / "ex1b_law2a.yaml")]) == 1
    out = capsys.readouterr().out
    assert "condition (11)" in out and "spectral radius" in out
    assert "largest singular value" in out and "verdict: fails" in out
    assert main(["check", str(PAPER / "ex1b_law2b.yaml")]) == 0
    assert "verdict: converges" in capsys.readouterr().out


def test_cli_check_iterates_in_o_of_n_above_max_size(capsys) -> None:
    assert main(["check", str(PAPER / "ex1b_law2b.yaml"), "--max-size", "100"]) == 0
    out = capsys.readouterr().out
    assert "verdict: converges" in out and "iterated in O(N)" in out
    assert "spectral radius" not in out  # no lifted matrix was formed


@pytest.mark.parametrize("path", [PAPER / "ex1b_law2b.yaml", PAPER / "ex1b_law2a.yaml",
                                  NOILC / "ex1b_noilc.yaml", PAPER / "ex1b_law1a_law2b.yaml"])
def test_the_iterated_prediction_equals_the_lifted_one(path) -> None:
    exp = build_experiment(load_config(path))
    lifted = check(exp)
    iterated = check(exp, max_lifted=0)
    for a, b in zip(lifted, iterated):
        n = len(b.J_pred)
        np.testing.assert_allclose(b.J_pred, a.J_pred[:n], rtol=1e-6, atol=1e-14)
        assert a.converges == b.converges


def test_panda_at_1_khz_for_2_s_gets_a_verdict_without_the_lifted_matrix(capsys) -> None:
    path = ROOT / "configs" / "templates" / "joint_circle.yaml"
    assert main(["check", str(path)]) == 0  # N nv = 14000
    assert "verdict: converges: predicted J < 1e-06 after 2 iterations" in \
        capsys.readouterr().out


def test_an_update_that_is_not_linear_in_the_error_gives_exit_code_4(tmp_path, capsys) -> None:
    data = config_data(PAPER / "ex2b_manipulability.yaml")
    data["learning"]["phases"] = [data["learning"]["phases"][1]]  # only the optimisation
    path = tmp_path / "optimise.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["check", str(path)]) == 4
    assert "no prediction possible: gradientprojection" in capsys.readouterr().out.lower()


def test_task_space_reference_states_follow_the_reference_by_inverse_kinematics() -> None:
    robot = load_robot("planar_3link", gravity=None)
    output = PlanarTaskOutput(robot, "ee")
    q0 = np.array([np.pi / 3, -2 * np.pi / 3, 2 * np.pi / 3])  # the paper's Example 2
    dt, t = 0.02, np.arange(151) * 0.02
    r = Circle(output.measure(q0, np.zeros(3))[:2], 0.25, 2 * np.pi).sample(t)
    exp = SimpleNamespace(output=output, runner=SimpleNamespace(r=r, q0=q0),
                          config=SimpleNamespace(time=SimpleNamespace(dt=dt)))
    q, v = reference_states(exp)
    p = np.array([output.measure(qk, vk) for qk, vk in zip(q, v)])
    np.testing.assert_allclose(p, r, rtol=0, atol=1e-9)
    assert np.abs(np.diff(q, axis=0)).max() < 0.1  # a continuous joint path [rad per step]


def test_a_phase_with_fixed_updates_hands_its_predicted_error_to_the_next_phase() -> None:
    data = config_data(PAPER / "ex1b_law2b.yaml")
    data["learning"]["phases"] = [
        {"name": "warm-up", "iterations": 4},
        {"name": "tracking", "updates": [{"law": 1, "operator": "a"}]}]
    first, second = check(build_experiment(config(data)))
    assert len(first.J_pred) == 5 and first.converges and "runs its 4 iterations" in first.verdict
    assert second.J_pred[0] == pytest.approx(first.J_pred[-1], rel=1e-12)
    assert len(second.J_pred) == 50 - 4 + 1  # max_iterations counts the updates of both


TEMPLATES = ROOT / "configs" / "templates"


def template_config(robot: str, space: str = "task_circle", max_iterations: int = 3):
    data = config_data(TEMPLATES / f"{space}.yaml")
    data["robot"]["source"] = robot
    data["stop"]["max_iterations"] = max_iterations
    return config(data, TEMPLATES)


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["so100", "ur5", "panda"])
def test_the_task_template_check_predicts_the_runs_first_J_and_its_verdict(robot,
                                                                          tmp_path) -> None:
    """Issue 22, point 5: on SO-100 check predicted J_0 = 0.104 m^2 and divergence, the
    run converges in 2 trials from J_0 = 2.6e-5. The redundant arm's joint path is the
    one its closed loop follows (its wrist roll 1.4 rad off the least-norm path), and u*
    includes what the feedback gives on the reference. Measured: predicted J_0 within 7 %
    of the run's on SO-100, UR5 and Panda (at most 3 trials here)."""
    cfg = template_config(robot)
    [result] = check(build_experiment(cfg))
    summary = build_experiment(cfg).loop.run(tmp_path, cfg.resolved())
    assert result.J_pred[0] == pytest.approx(summary["J"][0], rel=0.15), result.verdict
    assert result.converges is (summary["stop_reason"] == "converged") is True, result.verdict


def test_the_reference_feedforward_makes_the_models_closed_loop_follow_the_reference() -> None:
    """u* = inverse dynamics minus the feedback on the reference (the task PD's joint
    damping -Kd v is not zero there): the learner's model with u* tracks the UR5 task
    circle (wrist locked, no redundancy) to J far below the tolerance 1e-6 m^2 (measured
    5.2e-9; u* without the feedback term gave 4.7e-4, u_ff = 0 gives 3.2e-3)."""
    from ilc_pin.learning.prediction import model_runner

    exp = build_experiment(load_config(ROOT / "configs" / "ur5_task_circle.yaml"))
    trial = reference_trial(exp)
    assert np.abs(trial.u_fb).max() > 0.1  # [N m] the damping on the reference
    model = model_runner(exp.learner, exp.runner, exp.config.stop.state_limit)
    assert model.run(0, trial.u_ff).J < 1e-8


def test_with_constraints_the_prediction_is_the_constrained_updates(tmp_path) -> None:
    # ex1b's reference needs up to 95 N m; bounded at 60 N m the constrained law cannot
    # reach J < tolerance, which the check now predicts and the run confirms, while the
    # same law without the bound converges in both
    data = config_data(NOILC / "ex1b_noilc.yaml")
    data["stop"] = {"tolerance": 1e-6, "max_iterations": 5}
    [free] = check(build_experiment(config(data, NOILC)))
    data["learning"]["updates"][0]["constraints"] = {"effort": 60.0}
    cfg = config(data, NOILC)
    [bounded] = check(build_experiment(cfg))
    assert free.converges and not bounded.converges
    assert "constrained update's QP" in bounded.verdict and "too slow" in bounded.verdict
    summary = build_experiment(cfg).loop.run(tmp_path, cfg.resolved())
    assert not summary["converged"]
    # the predicted J stays above what the bound allows, as the run's does
    assert bounded.J_pred[-1] > 1e-6 and min(summary["J"]) > 1e-6


def test_a_model_free_config_gets_a_verdict_that_says_why_and_what_to_check_instead(
        capsys) -> None:
    assert main(["check", str(ROOT / "configs" / "model_free" / "ur5_mujoco_wrong_model.yaml")
                 ]) == 4
    out = capsys.readouterr().out
    assert "model-free ILC measures its gradient on the robot" in out
    assert "check the same config with law: norm_optimal" in out
