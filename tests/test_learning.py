"""Learning laws and operators: properties and per-sample oracles of the batched updates."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from conftest import paper_config
from ilc_pin.config.sections import parse_config
from ilc_pin.experiment import build_experiment
from ilc_pin.learning import ConstantGain, Law1, Law2, LawUpdate, Pseudoinverse, SteepestDescent
from ilc_pin.learning.operators import damped_pinv

L_PAPER = np.array([[500.0, 0, 50, 0], [0, 500, 0, 50]])
Q_PAPER = np.array([[0.5, 0, 0.5, 0], [0, 0.5, 0, 0.5], [0.5, 0, 0.05, 0], [0, 0.5, 0, 0.05]])


@pytest.fixture(scope="module")
def setup():
    exp = build_experiment(parse_config(paper_config("ex1b_law2b")))
    trial = exp.runner.run(0, np.zeros((100, 2)))
    learner = exp.loop.phases[0].updates[0].operator.learner
    return exp, trial, learner


def operators(learner):
    return [Pseudoinverse(learner), Pseudoinverse(learner, constant_inertia=True),
            Pseudoinverse(learner, damping=1e-3), ConstantGain(learner, L_PAPER),
            SteepestDescent(learner, Q_PAPER)]


@pytest.mark.parametrize("law", [Law1(), Law1("repeat"), Law2()])
def test_zero_error_gives_zero_update(setup, law) -> None:
    _, trial, learner = setup
    still = dataclasses.replace(trial, e=np.zeros_like(trial.e))
    for op in operators(learner):
        assert np.all(LawUpdate(law, op).delta(still) == 0.0)


def test_the_update_is_linear_in_the_error(setup) -> None:
    _, trial, learner = setup
    rng = np.random.default_rng(1)
    e1, e2 = rng.normal(size=trial.e.shape), rng.normal(size=trial.e.shape)
    for op in operators(learner):
        upd = LawUpdate(Law1(), op)
        d = lambda e: upd.delta(dataclasses.replace(trial, e=e))  # noqa: E731
        np.testing.assert_allclose(d(2 * e1 - 3 * e2), 2 * d(e1) - 3 * d(e2), atol=1e-9)


def test_batched_updates_match_a_per_sample_loop(setup) -> None:
    """u_k += L_k s_k computed one sample at a time with the paper's formulas."""
    exp, trial, learner = setup
    dt, robot = learner.dt, exp.robot
    M0 = robot.M(trial.q[0])
    for op, gain in [
        (Pseudoinverse(learner), lambda q: np.linalg.pinv(dt * np.vstack([np.zeros((2, 2)),
                                                                         np.linalg.inv(robot.M(q))]))),
        (Pseudoinverse(learner, constant_inertia=True),
         lambda q: np.linalg.pinv(dt * np.vstack([np.zeros((2, 2)), np.linalg.inv(M0)]))),
        (ConstantGain(learner, L_PAPER), lambda q: L_PAPER),
        (SteepestDescent(learner, Q_PAPER),
         lambda q: (dt * np.vstack([np.zeros((2, 2)), np.linalg.inv(robot.M(q))])).T @ Q_PAPER),
    ]:
        for law in (Law1(), Law2()):
            e = trial.e
            expected = []
            for k in range(trial.N):
                s = e[k + 1] if isinstance(law, Law2) else (
                    (e[1] - e[0]) if k == 0 else (e[k + 1] - e[k - 1]) / 2)
                expected.append(gain(trial.q[k]) @ s)
            np.testing.assert_allclose(LawUpdate(law, op).delta(trial), expected, atol=1e-9)


def test_operator_a_in_joint_space_is_zero_then_M_over_dT(setup) -> None:
    exp, trial, learner = setup
    L = Pseudoinverse(learner).gains(trial)
    for k in (0, 50, 99):
        np.testing.assert_allclose(L[k], np.hstack([np.zeros((2, 2)),
                                                    exp.robot.M(trial.q[k]) / learner.dt]),
                                   atol=1e-8)


def test_the_papers_constant_gain_satisfies_its_stated_contraction_range(setup) -> None:
    """0.83 < ||I - L Phi(q)|| < 0.96 along the trial (m = 2 kg, docs/paper-reading.md reading 1)."""
    _, trial, learner = setup
    GPhi = learner.GPhi_all(trial.q[:-1], trial.v[:-1])
    rho = np.linalg.norm(np.eye(2) - L_PAPER @ GPhi, ord=2, axis=(1, 2))
    assert 0.83 < rho.min() and rho.max() < 0.96


def test_law1_boundary_rules_at_the_first_sample() -> None:
    e = np.arange(12.0).reshape(6, 2) ** 2
    np.testing.assert_allclose(Law1("one_sided").signal(e)[0], e[1] - e[0])
    np.testing.assert_allclose(Law1("repeat").signal(e)[0], (e[1] - e[0]) / 2)
    np.testing.assert_allclose(Law1().signal(e)[3], (e[4] - e[2]) / 2)
    np.testing.assert_allclose(Law2().signal(e), e[1:])


def test_the_damped_pseudoinverse_stays_bounded_near_a_singular_matrix() -> None:
    A = np.array([[[1.0, 0.0], [0.0, 1e-9]]])
    assert np.abs(np.linalg.pinv(A)).max() > 1e8
    assert np.abs(damped_pinv(A, 1e-2)).max() <= 1.0 + 1e-12
    B = np.random.default_rng(2).normal(size=(5, 4, 3))
    np.testing.assert_allclose(damped_pinv(B, 0.0), np.linalg.pinv(B), atol=1e-12)
    np.testing.assert_allclose(damped_pinv(B, 1e-9), np.linalg.pinv(B), atol=1e-6)
