"""Gradient ILC with the model's adjoint: the adjoint sweep is the lifted matrix's
transpose, the step comes from the largest eigenvalue of G^T Q G, the step lowers the
linear model's cost, and the law learns in the loop."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
from noilc_helpers import NOILC, closed_loop, config, config_data, planar

from ilc_pin.experiment import build_experiment
from ilc_pin.learning.gradient import AdjointGradient, adjoint, forward, norm_squared
from ilc_pin.learning.linearization import Linearizer
from ilc_pin.model.outputs import JointOutput
from ilc_pin.store.results import load_run

Q = np.diag([1.0, 1.0, 0.01, 0.01])


def case():
    learner, _, trial = closed_loop(planar(), JointOutput(2),
                                    np.hstack([10 * np.eye(2), 5 * np.eye(2)]), 0.005, 30,
                                    None, u_scale=3.0)
    return learner, trial, Linearizer(learner)(trial)


def test_the_forward_and_adjoint_sweeps_are_the_lifted_matrix_and_its_transpose() -> None:
    _, _, lin = case()
    G = lin.lifted()
    rng = np.random.default_rng(3)
    du, w = rng.normal(size=(lin.N, 2)), rng.normal(size=(lin.N, 4))
    np.testing.assert_allclose(forward(lin, du).ravel(), G @ du.ravel(), rtol=0, atol=1e-12)
    np.testing.assert_allclose(adjoint(lin, w).ravel(), G.T @ w.ravel(), rtol=0, atol=1e-12)


def test_the_norm_is_the_largest_eigenvalue_of_GtQG() -> None:
    _, _, lin = case()
    G = lin.lifted()
    QG = np.kron(np.eye(lin.N), Q) @ G
    exact = np.linalg.eigvalsh(G.T @ QG).max()
    assert abs(norm_squared(lin, Q) - exact) <= 1e-6 * exact


def test_the_update_is_the_scaled_gradient_and_lowers_the_linear_models_cost() -> None:
    learner, trial, lin = case()
    G = lin.lifted()
    e = trial.e[1:].ravel()
    Qb = np.kron(np.eye(lin.N), Q)
    for step in (0.5, 1.0, 1.9):
        du = AdjointGradient(learner, Q, step).delta(trial)
        expected = step / norm_squared(lin, Q) * (G.T @ Qb @ e)
        np.testing.assert_allclose(du.ravel(), expected, rtol=1e-9, atol=1e-12)
        after = e - G @ du.ravel()
        assert after @ Qb @ after < e @ Qb @ e


def test_zero_error_gives_zero_update() -> None:
    learner, trial, _ = case()
    still = dataclasses.replace(trial, e=np.zeros_like(trial.e))
    assert np.all(AdjointGradient(learner, Q).delta(still) == 0.0)


def test_the_gradient_law_learns_in_the_loop(tmp_path) -> None:
    data = config_data(NOILC / "ex1b_noilc.yaml")
    data["learning"]["updates"] = [{"law": "gradient", "Q": [1.0, 1.0, 0.01, 0.01]}]
    data["stop"] = {"tolerance": 1e-6, "max_iterations": 8}
    cfg = config(data, NOILC)
    build_experiment(cfg).loop.run(tmp_path, cfg.resolved())
    J = [t.J for t in load_run(tmp_path).trials]
    assert all(b < a for a, b in itertools.pairwise(J))
    assert J[-1] < 0.1 * J[0]
