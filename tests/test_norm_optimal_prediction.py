"""Norm-optimal ILC linearized once along the learner's prediction (`linearize:
prediction`): the split Riccati sweep (gains once, then apply) equals the dense lifted
solution on the same frozen linearization, the frozen update ignores the trial's states,
and the mode learns on real robot configs in no more trials than the exact mode (+1)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from noilc_helpers import NOILC, closed_loop, config, config_data, planar
from test_norm_optimal import CASES, weights
from ilc_pin.config.sections import load_config, parse_config
from ilc_pin.errors import ConfigError, LinearizationError
from ilc_pin.experiment import build_experiment
from ilc_pin.learning.linearization import Linearizer
from ilc_pin.learning.norm_optimal import (NormOptimal, predicted_trial, riccati_apply,
                                           riccati_apply_python, riccati_gains,
                                           riccati_gains_python, solve_lifted)
from ilc_pin.learning.prediction import model_runner
from ilc_pin.model.outputs import JointOutput

CONFIGS = Path(__file__).resolve().parent.parent / "configs"
TOL = 1e-12  # relative to the largest entry of the dense solution


def close(a: np.ndarray, b: np.ndarray, tol: float = TOL) -> None:
    np.testing.assert_allclose(a, b, rtol=0, atol=tol * np.abs(b).max())


@pytest.mark.parametrize("S", [0.0, 1e-5])
@pytest.mark.parametrize("case", list(CASES))
def test_the_gains_once_then_apply_equal_the_lifted_solution(case: str, S: float) -> None:
    learner, _, trial = CASES[case]()
    lin = Linearizer(learner)(trial)
    Q, R, S_ = weights(trial.e.shape[1], learner.nv, S)
    gains_py = riccati_gains_python(lin, Q, R, S_)
    rng = np.random.default_rng(3)
    for e, u in ((trial.e[1:], trial.u_ff), (rng.normal(size=trial.e[1:].shape),
                                              trial.u_ff + rng.normal(size=trial.u_ff.shape))):
        dense = solve_lifted(lin, e, u, Q, R, S_)
        assert np.abs(dense).max() > 1e-3
        # redundant task: G^T Q G is singular and the oracle's own dense solve of
        # H = G^T Q G + R (R = 1e-6 I) keeps fewer digits
        tol = 1e-11 if case.startswith("task") else TOL
        close(riccati_apply_python(lin, gains_py, e, u, Q, S_), dense, tol)
        close(riccati_apply(lin, riccati_gains(lin, Q, R, S_), e, u, Q, S_), dense, tol)


def test_a_frozen_update_ignores_the_states_of_the_trial_it_learns_from() -> None:
    learner, runner, trial = CASES["saturated inputs"]()
    Q, R, S = weights(4, 2, 1e-5)
    frozen = NormOptimal(learner, Q, R, S, along=trial)
    other = runner.run(1, 0.5 * trial.u_ff)  # another trajectory, other saturated samples
    moved = dataclasses.replace(other, e=trial.e, u_ff=trial.u_ff)
    np.testing.assert_array_equal(frozen.delta(moved), frozen.delta(trial))
    exact = NormOptimal(learner, Q, R, S)
    close(frozen.delta(trial), exact.delta(trial))
    assert np.abs(exact.delta(moved) - exact.delta(trial)).max() > 1e-3


def test_the_lifted_solver_also_freezes_its_linearization() -> None:
    learner, _, trial = CASES["joint space"]()
    Q, R, S = weights(4, 2, 0.0)
    frozen = NormOptimal(learner, Q, R, S, solver="lifted", along=trial)
    riccati = NormOptimal(learner, Q, R, S, along=trial)
    e2 = dataclasses.replace(trial, e=np.random.default_rng(1).normal(size=trial.e.shape))
    close(frozen.delta(e2), riccati.delta(e2), 1e-10)


def test_prediction_mode_linearizes_along_the_learner_s_model_of_the_first_trial() -> None:
    data = config_data(NOILC / "ex1b_noilc_mismatch.yaml")
    data["learning"]["updates"][0] |= {"linearize": "prediction", "model_updates": 0}
    cfg = config(data, NOILC)
    exp = build_experiment(cfg)
    update = exp.loop.phases[0].updates[0]
    assert isinstance(update, NormOptimal) and update.frozen is not None
    model = model_runner(exp.learner, exp.runner, cfg.stop.state_limit)
    predicted = model.run(0, exp.loop.initial_u_ff())
    plant = exp.runner.run(0, exp.loop.initial_u_ff())
    assert np.abs(predicted.q - plant.q).max() > 1e-4  # the learner's model is not the plant
    lin = Linearizer(exp.learner)(predicted)
    for name in ("A", "B", "C"):
        np.testing.assert_array_equal(getattr(update.frozen, name), getattr(lin, name))


def test_a_diverging_prediction_is_a_linearization_error_naming_the_option() -> None:
    learner, runner, _ = closed_loop(planar(), JointOutput(2), np.zeros((2, 4)), 0.005, 40,
                                     None)
    with pytest.raises(LinearizationError, match="linearize: last_trial"):
        predicted_trial(learner, runner, np.full((40, 2), 1e6), 1e3)


def test_a_misspelt_linearize_value_is_a_config_error_listing_the_choices() -> None:
    with pytest.raises(ConfigError, match=r"'learning.updates\[0\].linearize': Input should "
                                          r"be 'last_trial' or 'prediction'"):
        load_config(NOILC / "ex1b_noilc.yaml", ["learning.updates[0].linearize=predicted"])


def trials_to(path: Path, mode: str, tmp: Path, **changes) -> tuple[int, list[float]]:
    cfg = load_config(path, [f"learning.updates[0].linearize={mode}"]
                      + [f"{k}={v}" for k, v in changes.items()])
    summary = build_experiment(cfg).loop.run(tmp / mode, cfg.resolved())
    assert summary["stop_reason"] == "converged", (mode, summary["J"])
    return summary["iterations"], summary["J"]


@pytest.mark.parametrize("path", [
    NOILC / "ur5_circle_mismatch.yaml",  # torque, gravity, model mismatch, noise
    CONFIGS / "robot" / "ur5_position_circle.yaml",  # position channel
    NOILC / "ex1b_noilc_mismatch.yaml",  # planar, mismatch
])
def test_prediction_mode_converges_in_no_more_trials_than_the_exact_one(path, tmp_path):
    exact, _ = trials_to(path, "last_trial", tmp_path, **{"stop.tolerance": 1e-6})
    frozen, J = trials_to(path, "prediction", tmp_path, **{"stop.tolerance": 1e-6})
    assert J[-1] < 1e-6 and frozen <= exact + 1


@pytest.mark.slow
def test_prediction_mode_learns_on_continuous_joints_by_the_python_path(tmp_path) -> None:
    from test_continuous import kinova

    data = kinova()
    data["learning"]["updates"][0]["linearize"] = "prediction"
    exp = build_experiment(parse_config(data))
    assert exp.robot.nq > exp.robot.nv
    summary = exp.loop.run(tmp_path / "run", exp.resolved_config)
    assert summary["stop_reason"] == "converged" and summary["J"][-1] < 1e-6
    assert summary["iterations"] <= 4


def test_a_diverging_prediction_lets_trial_zero_run_and_the_run_end_cleanly(tmp_path,
                                                                            capsys) -> None:
    import yaml

    from test_gains import ARMS
    from test_gains import config as arm_config
    from ilc_pin.cli import main

    data = arm_config("kinova", ARMS["kinova"], feedback={"type": "pd", "Kp": 100.0,
                                                          "Kv": 10.0})
    data["learning"]["updates"][0]["linearize"] = "prediction"
    path = tmp_path / "kinova.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["run", str(path), "--out", str(tmp_path / "run")]) == 0
    out = capsys.readouterr().out
    assert "diverged after 0 iterations" in out and "feedback is too stiff" in out



def test_model_updates_linearize_along_the_model_s_trial_after_that_many_updates() -> None:
    data = config_data(NOILC / "ex1b_noilc_mismatch.yaml")
    data["learning"]["updates"][0] |= {"linearize": "prediction", "model_updates": 2}
    cfg = config(data, NOILC)
    exp = build_experiment(cfg)
    update = exp.loop.phases[0].updates[0]
    model = model_runner(exp.learner, exp.runner, cfg.stop.state_limit)
    exact = NormOptimal(exp.learner, update.Q, update.R, update.S)
    trial = model.run(0, exp.loop.initial_u_ff())
    for i in (1, 2):
        trial = model.run(i, trial.u_ff + exact.delta(trial))
    assert trial.J < 1e-3 * model.run(0, exp.loop.initial_u_ff()).J  # it learned
    lin = Linearizer(exp.learner)(trial)
    for name in ("A", "B", "C"):
        np.testing.assert_array_equal(getattr(update.frozen, name), getattr(lin, name))


def test_model_updates_without_prediction_is_a_config_error_naming_the_field() -> None:
    data = config_data(NOILC / "ex1b_noilc.yaml")
    data["learning"]["updates"][0] |= {"model_updates": 2, "linearize": "last_trial"}
    with pytest.raises(ConfigError, match=r"'learning.updates\[0\].model_updates': applies "
                                          r"to 'linearize: prediction' only"):
        build_experiment(config(data, NOILC))
    data["learning"]["updates"][0] |= {"model_updates": -1, "linearize": "prediction"}
    with pytest.raises(ConfigError, match=r"'learning.updates\[0\].model_updates'"):
        config(data, NOILC)


@pytest.mark.parametrize("space, robot", [("joint_circle", "kinova"), ("task_circle", "ur10")])
def test_two_model_updates_make_prediction_as_fast_as_the_exact_mode_far_from_trial_0(
        space: str, robot: str, tmp_path) -> None:
    # far from trial 0 the first trial's linearization learns slowly (kinova: not within 30
    # trials); two updates on the model first put the frozen model near where it converges
    path = CONFIGS / "templates" / f"{space}.yaml"
    exact, _ = trials_to(path, "last_trial", tmp_path, **{"robot.source": robot})
    frozen, J = trials_to(path, "prediction", tmp_path, **{
        "robot.source": robot, "learning.updates[0].model_updates": 2})
    assert J[-1] < 1e-6 and frozen <= exact + 1


def test_model_updates_that_make_the_model_worse_are_not_kept() -> None:
    # a weight of 1e308 makes the first update on the model blow up: the update is then
    # frozen along the first predicted trial, as with model_updates: 0
    data = config_data(NOILC / "ex1b_noilc.yaml")
    data["learning"]["updates"][0] |= {"Q": [1.0e308, 1.0, 1.0, 1.0], "R": 1.0,
                                       "linearize": "prediction", "model_updates": 2}
    cfg = config(data, NOILC)
    exp = build_experiment(cfg)
    update = exp.loop.phases[0].updates[0]
    first = model_runner(exp.learner, exp.runner, cfg.stop.state_limit).run(
        0, exp.loop.initial_u_ff())
    np.testing.assert_array_equal(update.frozen.A, Linearizer(exp.learner)(first).A)
