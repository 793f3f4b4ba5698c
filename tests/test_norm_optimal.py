"""Norm-optimal ILC: the Riccati recursion equals the dense lifted solution, the update is
the minimiser, zero error gives zero update, and the law runs in the learning loop."""

from __future__ import annotations

import dataclasses
import shutil

import numpy as np
import pytest

from noilc_helpers import NOILC, PlanarTaskOutput, closed_loop, config, config_data, planar
from ilc_pin.errors import ConfigError
from ilc_pin.experiment import build_experiment
from ilc_pin.sim.feedback import NoFeedback
from ilc_pin.learning.base import LearnerModel
from ilc_pin.learning.linearization import Linearizer
from ilc_pin.learning.norm_optimal import NormOptimal, solve_lifted, solve_riccati
from ilc_pin.model.outputs import JointOutput
from ilc_pin.sim.plant import KinematicPlant
from ilc_pin.store.results import load_run
from ilc_pin.model.robot import load_robot
from ilc_pin.sim.rollout import TrialRunner

DT = 0.005


def joint_case():
    return closed_loop(planar(), JointOutput(2), np.hstack([10 * np.eye(2), 50 * np.eye(2)]),
                       DT, 60, None)


def task_case():  # 3 joints, 2 task coordinates: redundant, G^T Q G is singular
    robot = load_robot("planar_3link", gravity=(0.0, -9.81, 0.0))
    K = np.vstack([np.hstack([20 * np.eye(2), 5 * np.eye(2)]), np.zeros((1, 4))])
    return closed_loop(robot, PlanarTaskOutput(robot, "ee"), K, DT, 40, None, u_scale=2.0)


def saturated_case():  # u_ff within the limit, u_ff + u_fb beyond it at some samples
    return closed_loop(planar(), JointOutput(2), np.hstack([40 * np.eye(2), 20 * np.eye(2)]),
                       DT, 50, np.full(2, 15.0), u_scale=4.0)


CASES = {"joint space": joint_case, "task space, redundant": task_case,
         "saturated inputs": saturated_case}


def weights(ny: int, nv: int, S: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(7)
    W = rng.normal(size=(ny, ny))
    return (np.diag([1.0] * (ny // 2) + [0.01] * (ny // 2)) + 0.01 * W @ W.T,
            1e-6 * np.eye(nv), S * np.eye(nv))


@pytest.mark.parametrize("S", [0.0, 1e-5])
@pytest.mark.parametrize("case", list(CASES))
def test_riccati_recursion_equals_the_dense_lifted_solution(case: str, S: float) -> None:
    learner, _, trial = CASES[case]()
    lin = Linearizer(learner)(trial)
    Q, R, S_ = weights(trial.e.shape[1], learner.nv, S)
    dense = solve_lifted(lin, trial.e[1:], trial.u_ff, Q, R, S_)
    fast = solve_riccati(lin, trial.e[1:], trial.u_ff, Q, R, S_)
    assert np.abs(dense).max() > 1e-3
    np.testing.assert_allclose(fast, dense, rtol=0, atol=1e-9)


def test_the_update_minimises_the_lifted_cost() -> None:
    learner, _, trial = joint_case()
    lin = Linearizer(learner)(trial)
    Q, R, S = weights(4, 2, 1e-5)
    G, e, u = lin.lifted(), trial.e[1:].ravel(), trial.u_ff.ravel()
    Qb, Rb, Sb = (np.kron(np.eye(trial.N), W) for W in (Q, R, S))

    def cost(du: np.ndarray) -> float:
        r = e - G @ du
        return float(r @ Qb @ r + du @ Rb @ du + (u + du) @ Sb @ (u + du))

    du = solve_riccati(lin, trial.e[1:], trial.u_ff, Q, R, S).ravel()
    gradient = -2 * G.T @ Qb @ (e - G @ du) + 2 * Rb @ du + 2 * Sb @ (u + du)
    assert np.abs(gradient).max() < 1e-9 * np.abs(2 * G.T @ Qb @ e).max()
    rng = np.random.default_rng(0)
    assert all(cost(du) < cost(du + 1e-3 * rng.normal(size=du.shape)) for _ in range(5))


@pytest.mark.parametrize("case", list(CASES))
def test_zero_error_gives_zero_update(case: str) -> None:
    learner, _, trial = CASES[case]()
    Q, R, S = weights(trial.e.shape[1], learner.nv, 0.0)
    update = NormOptimal(learner, Q, R, S)
    zero = dataclasses.replace(trial, e=np.zeros_like(trial.e))
    np.testing.assert_array_equal(update.delta(zero), np.zeros_like(trial.u_ff))


def test_the_update_is_linear_in_the_error() -> None:
    learner, _, trial = joint_case()
    update = NormOptimal(learner, *weights(4, 2, 0.0))
    e2 = np.random.default_rng(2).normal(size=trial.e.shape)
    combined = dataclasses.replace(trial, e=trial.e + 3.0 * e2)
    np.testing.assert_allclose(
        update.delta(combined),
        update.delta(trial) + 3.0 * update.delta(dataclasses.replace(trial, e=e2)),
        rtol=1e-9, atol=1e-9)


def test_on_an_exactly_linear_plant_the_next_error_is_the_predicted_one() -> None:
    # Kinematic double integrator: the learner's model (v_dot = u) is the plant, and linear.
    nv, N, h = 2, 50, 0.02
    t = np.arange(N + 1) * h
    r = np.hstack([np.c_[np.sin(t), np.cos(2 * t)], np.c_[np.cos(t), -2 * np.sin(2 * t)]])
    learner = LearnerModel(None, JointOutput(nv), h, nv, NoFeedback(nv))
    runner = TrialRunner(KinematicPlant(nv, h, np.zeros(nv)), JointOutput(nv),
                         NoFeedback(nv), t, r, r[0, :2], r[0, 2:])
    trial = runner.run(0, np.zeros((N, nv)))
    update = NormOptimal(learner, np.eye(4), 1e-4 * np.eye(2))
    du = update.delta(trial)
    predicted = trial.e[1:].ravel() - Linearizer(learner)(trial).lifted() @ du.ravel()
    np.testing.assert_allclose(runner.run(1, trial.u_ff + du).e[1:].ravel(), predicted,
                               rtol=0, atol=1e-11)


def test_the_new_feedforward_respects_the_input_limit() -> None:
    learner, _, trial = saturated_case()
    update = NormOptimal(learner, *weights(4, 2, 0.0))
    u_new = trial.u_ff + update.delta(trial)
    assert np.abs(u_new).max() <= 15.0 + 1e-12
    assert np.isclose(np.abs(u_new).max(), 15.0)  # the limit is active: the clip matters


def test_norm_optimal_config_learns_in_the_loop_and_resume_repeats_it(tmp_path) -> None:
    data = config_data(NOILC / "ex1b_noilc_mismatch.yaml")
    data["stop"] = {"tolerance": 1e-12, "max_iterations": 3}
    cfg = config(data, NOILC)
    summary = build_experiment(cfg).loop.run(tmp_path / "a", cfg.resolved())
    J = summary["J"]
    assert J[1] < J[0] / 50 and J[2] < J[1] / 10 and J[3] < J[2]
    shutil.copytree(tmp_path / "a", tmp_path / "b")
    for i in (2, 3):
        (tmp_path / "b" / "trials" / f"trial_{i:04d}.npz").unlink()
    resumed = build_experiment(cfg).loop.run(tmp_path / "b", cfg.resolved(), resume=True)
    assert resumed["J"] == J
    a, b = load_run(tmp_path / "a").trials[3], load_run(tmp_path / "b").trials[3]
    np.testing.assert_array_equal(a.u_ff, b.u_ff)
    np.testing.assert_array_equal(a.e, b.e)


def test_lifted_solver_can_be_chosen_in_the_config_and_agrees(tmp_path) -> None:
    runs = {}
    for solver in ("riccati", "lifted"):
        data = config_data(NOILC / "ex1b_noilc.yaml")
        data["learning"]["updates"][0]["solver"] = solver
        data["stop"] = {"max_iterations": 2, "tolerance": 1e-12}
        cfg = config(data, NOILC)
        build_experiment(cfg).loop.run(tmp_path / solver, cfg.resolved())
        runs[solver] = load_run(tmp_path / solver).trials[-1].u_ff
    np.testing.assert_allclose(runs["riccati"], runs["lifted"], rtol=0, atol=1e-8)


@pytest.mark.parametrize("field, value, message", [
    ("R", [[1e-7, 0.0], [0.0, -1e-7]], "learning.updates[0].R': must be positive definite"),
    ("R", 0.0, "learning.updates[0].R': must be positive definite"),
    ("Q", [1.0, 1.0, 0.01], "learning.updates[0].Q': expected a 4x4 matrix"),
    ("Q", [[1.0, 2.0, 0, 0], [0, 1.0, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]],
     "learning.updates[0].Q': a weight matrix must be symmetric"),
    ("S", -1.0, "learning.updates[0].S': must be positive semidefinite"),
])
def test_bad_weights_are_config_errors_naming_the_field(field, value, message) -> None:
    data = config_data(NOILC / "ex1b_noilc.yaml")
    data["learning"]["updates"][0][field] = value
    with pytest.raises(ConfigError) as err:
        build_experiment(config(data, NOILC))
    assert message in str(err.value)


def test_unknown_norm_optimal_key_names_the_allowed_ones() -> None:
    data = config_data(NOILC / "ex1b_noilc.yaml")
    data["learning"]["updates"][0]["Rr"] = 1.0
    with pytest.raises(ConfigError, match=r"unknown key 'Rr' in 'learning.updates\[0\]'; "
                                          r"did you mean 'R'\? Allowed keys: law, Q, R, S"):
        config(data, NOILC)


def test_a_failed_linearization_stops_the_run_and_keeps_the_trials(tmp_path) -> None:
    data = config_data(NOILC / "ex1b_noilc.yaml")  # the exact mode linearizes every trial
    data["learning"]["updates"][0]["linearize"] = "last_trial"
    cfg = config(data, NOILC)
    exp = build_experiment(cfg)

    class BrokenG(JointOutput):  # e.g. a task-space Jacobian at a singularity
        def G_all(self, q, v):
            return np.full((len(q), 4, 4), np.nan)

    exp.learner.output.__class__ = BrokenG  # the learner's copy of the output map only
    exp.loop.phases[0].updates[0].linearize.learner.output.__class__ = BrokenG
    summary = exp.loop.run(tmp_path, cfg.resolved())
    assert summary["stop_reason"] == "linearization_failed"
    assert "not finite" in summary["stop_detail"]
    assert summary["iterations"] == 0 and len(load_run(tmp_path).trials) == 1
