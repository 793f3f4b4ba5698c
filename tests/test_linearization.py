"""The closed-loop linearization along a trial matches finite differences of the learner's
RK4 step with feedback and saturation; its lifted form is the linear system's response."""

from __future__ import annotations

import numpy as np
import pytest

from noilc_helpers import PlanarTaskOutput, closed_loop, planar
from ilc_pin.errors import LinearizationError
from ilc_pin.sim.feedback import PD, NoFeedback, VelocityDamping
from ilc_pin.learning.base import LearnerModel
from ilc_pin.learning.linearization import Linearizer, feedback_gains
from ilc_pin.model.outputs import JointOutput
from ilc_pin.sim.plant import TorquePlant
from ilc_pin.model.robot import load_robot

DT = 0.005
EPS = 1e-6  # central-difference step: truncation ~1e-12, rounding ~1e-10


def closed_loop_step(learner, r, k, x, u_ff):
    """The learner model's simulated step: x_{k+1} from x_k and u_ff_k, feedback in the loop."""
    nv = learner.nv
    q, v = x[:nv], x[nv:]
    u = u_ff + learner.feedback(r[k] - learner.output.measure(q, v), v)
    if learner.u_limit is not None:
        u = np.clip(u, -learner.u_limit, learner.u_limit)
    return np.concatenate(TorquePlant(learner.robot, learner.dt).step(q, v, u))


def finite_differences(learner, trial, k):
    x = np.concatenate([trial.q[k], trial.v[k]])
    u = trial.u_ff[k]
    f = lambda x_, u_: closed_loop_step(learner, trial.r, k, x_, u_)  # noqa: E731
    A = np.column_stack([(f(x + EPS * d, u) - f(x - EPS * d, u)) / (2 * EPS)
                         for d in np.eye(len(x))])
    B = np.column_stack([(f(x, u + EPS * d) - f(x, u - EPS * d)) / (2 * EPS)
                         for d in np.eye(len(u))])
    return A, B


def away_from_limits(trial, limit, margin=0.5):
    command = trial.u_ff + trial.u_fb
    return [k for k in range(trial.N)
            if limit is None or np.all(np.abs(np.abs(command[k]) - limit) > margin)]


CASES = {
    "planar, gravity, friction, saturation": lambda: (planar(True, 0.7), None, 25.0),
    "panda, 7 joints, gravity, saturation": lambda: (load_robot("panda"), None, 20.0),
    "planar, task-space output and feedback": lambda: (planar(True, 0.3), "ee", None),
}


@pytest.mark.parametrize("case", list(CASES))
def test_A_and_B_match_finite_differences_of_the_closed_loop_model_step(case: str) -> None:
    robot, frame, lim = CASES[case]()
    nv = robot.nv
    output = JointOutput(nv) if frame is None else PlanarTaskOutput(robot, frame)
    K = np.hstack([np.full((nv, output.m), 8.0) * np.eye(nv, output.m),
                   np.full((nv, output.m), 3.0) * np.eye(nv, output.m)])
    limit = None if lim is None else np.full(nv, lim)
    learner, _, trial = closed_loop(robot, output, K, DT, 30, limit)
    lin = Linearizer(learner)(trial)
    samples = away_from_limits(trial, limit)
    assert len(samples) > 10
    for k in samples[::3]:
        A_fd, B_fd = finite_differences(learner, trial, k)
        scale = 1.0 + np.abs(A_fd).max()
        np.testing.assert_allclose(lin.A[k], A_fd, rtol=0, atol=1e-7 * scale)
        np.testing.assert_allclose(lin.B[k], B_fd, rtol=0, atol=1e-7 * scale)
    np.testing.assert_allclose(lin.C, output.G_all(trial.q, trial.v), rtol=0, atol=0)


def test_saturated_inputs_have_zero_input_gain_and_only_those() -> None:
    robot = planar()
    learner, _, trial = closed_loop(robot, JointOutput(2), np.hstack([10 * np.eye(2),
                                    5 * np.eye(2)]), DT, 40, np.full(2, 15.0))
    lin = Linearizer(learner)(trial)
    clipped = np.abs(trial.u_ff + trial.u_fb) > 15.0
    assert clipped.any() and not clipped.all()
    gain = np.abs(lin.B).max(axis=1)  # (N, nv): largest effect of each input channel
    assert np.all(gain[clipped] == 0.0)
    assert np.all(gain[~clipped] > 0.0)


def test_lifted_matrix_is_the_response_of_the_linear_recursion() -> None:
    learner, _, trial = closed_loop(planar(), JointOutput(2),
                                    np.hstack([10 * np.eye(2), 5 * np.eye(2)]), DT, 25, None)
    lin = Linearizer(learner)(trial)
    du = np.random.default_rng(3).normal(size=(25, 2))
    dx, dy = np.zeros(4), []
    for k in range(25):
        dx = lin.A[k] @ dx + lin.B[k] @ du[k]
        dy.append(lin.C[k + 1] @ dx)
    np.testing.assert_allclose(lin.lifted() @ du.ravel(), np.ravel(dy), rtol=1e-12, atol=1e-15)


def test_kinematic_model_without_feedback_is_the_exact_discretisation_of_a_double_integrator(
) -> None:
    h, nv = 0.02, 3
    learner = LearnerModel(None, JointOutput(nv), h, nv, NoFeedback(nv))
    rng = np.random.default_rng(1)
    lin = Linearizer(learner).along(rng.normal(size=(5, nv)), rng.normal(size=(5, nv)),
                                    rng.normal(size=(4, nv)))
    I, Z = np.eye(nv), np.zeros((nv, nv))
    np.testing.assert_allclose(lin.A, np.broadcast_to(np.block([[I, h * I], [Z, I]]),
                                                      (4, 6, 6)), atol=1e-15)
    np.testing.assert_allclose(lin.B, np.broadcast_to(np.vstack([h * h / 2 * I, h * I]),
                                                      (4, 6, 3)), atol=1e-15)


def test_feedback_gains_are_read_off_each_linear_law() -> None:
    Kp, Kv = np.diag([1.0, 2.0]), np.array([[3.0, 0.5], [0.0, 4.0]])
    K_e, K_v = feedback_gains(PD(Kp, Kv), 4, 2)
    np.testing.assert_array_equal(K_e, np.hstack([Kp, Kv]))
    np.testing.assert_array_equal(K_v, np.zeros((2, 2)))
    K_e, K_v = feedback_gains(VelocityDamping(Kv), 4, 2)
    np.testing.assert_array_equal(K_e, np.zeros((2, 4)))
    np.testing.assert_array_equal(K_v, -Kv)


def test_a_non_finite_linearization_raises_a_linearization_error() -> None:
    learner, _, trial = closed_loop(planar(), JointOutput(2), np.zeros((2, 4)), DT, 10, None)
    v = trial.v.copy()
    v[4] = 1e308  # Coriolis terms overflow
    with pytest.raises(LinearizationError, match="not finite"):
        Linearizer(learner).along(trial.q, v, trial.u)
