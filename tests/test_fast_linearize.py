"""The compiled norm-optimal update (ilc_pin.sim.fast.linearize) reproduces the Python path,
the reference: the closed-loop linearization and the Riccati update to 1e-9.

Skipped, with a message, only where no C++ compiler exists; where one does, a failing build
fails these tests.
"""

from __future__ import annotations

import os
import shutil
from typing import Iterator

import numpy as np
import pytest

from noilc_helpers import PlanarTaskOutput, closed_loop, planar
from ilc_pin.sim.fast import linearize as fast_linearize
from ilc_pin.learning.linearization import Linearizer
from ilc_pin.learning.norm_optimal import (NormOptimal, riccati_apply, riccati_apply_python,
                                           riccati_gains, riccati_gains_python, riccati_python,
                                           solve_riccati)
from ilc_pin.model.outputs import JointOutput
from ilc_pin.model.robot import load_robot

DT = 0.005
TOL = 1e-9  # relative to the largest entry


@pytest.fixture(scope="module", autouse=True)
def compiled() -> Iterator[None]:
    """The compiled update on (ILC_PIN_FAST unset) for this module's tests; the variable
    is restored afterwards."""
    if shutil.which(os.environ.get("CXX", "g++")) is None:
        pytest.skip("no C++ compiler (g++ or $CXX) on PATH: the compiled update is not "
                    "built here and the Python path is used")
    with pytest.MonkeyPatch.context() as mp:
        mp.delenv("ILC_PIN_FAST", raising=False)
        assert fast_linearize.available(), "the compiled norm-optimal update failed to build"
        yield


def gains(nv: int, m: int, kp: float, kv: float) -> np.ndarray:
    return np.hstack([kp * np.eye(nv, m), kv * np.eye(nv, m)])


CASES = {
    "planar, gravity, friction, saturation": lambda: closed_loop(
        planar(True, 0.7), JointOutput(2), gains(2, 2, 40, 20), DT, 80, np.full(2, 15.0),
        u_scale=4.0),
    "panda, 7 joints, gravity, saturation": lambda: closed_loop(
        load_robot("panda"), JointOutput(7), gains(7, 7, 8, 3), 0.002, 60, np.full(7, 20.0)),
    "planar 3-link, task-space output and feedback": lambda: closed_loop(
        load_robot("planar_3link", gravity=(0.0, -9.81, 0.0)),
        PlanarTaskOutput(load_robot("planar_3link"), "ee"),
        np.vstack([gains(2, 2, 20, 5), np.zeros((1, 4))]), DT, 40, None, u_scale=2.0),
}


def close(a: np.ndarray, b: np.ndarray) -> None:
    np.testing.assert_allclose(a, b, rtol=0, atol=TOL * max(1.0, np.abs(b).max()))


@pytest.mark.parametrize("case", list(CASES))
def test_the_compiled_linearization_matches_the_python_one(case: str) -> None:
    learner, _, trial = CASES[case]()
    fast, slow = Linearizer(learner)(trial), Linearizer(learner, use_fast=False)(trial)
    for name in ("A", "B", "C"):
        close(getattr(fast, name), getattr(slow, name))
    assert np.abs(fast.B).max() > 0 and not np.array_equal(fast.A, slow.A * 0)


def test_the_compiled_linearization_matches_the_python_one_with_sub_steps() -> None:
    import dataclasses

    learner, _, trial = CASES["planar, gravity, friction, saturation"]()
    learner = dataclasses.replace(learner, substeps=3)
    fast, slow = Linearizer(learner)(trial), Linearizer(learner, use_fast=False)(trial)
    for name in ("A", "B", "C"):
        close(getattr(fast, name), getattr(slow, name))


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("S", [0.0, 1e-5])
def test_the_compiled_riccati_sweep_matches_the_python_one(case: str, S: float) -> None:
    learner, _, trial = CASES[case]()
    lin = Linearizer(learner, use_fast=False)(trial)
    ny, nv = lin.C.shape[1], lin.B.shape[2]
    Q = np.diag([1.0] * (ny // 2) + [0.01] * (ny // 2))
    R, S_ = 1e-6 * np.eye(nv), S * np.eye(nv)
    e, u = trial.e[1:], trial.u_ff
    slow = riccati_python(lin, e, u, Q, R, S_)
    close(solve_riccati(lin, e, u, Q, R, S_), slow)
    assert np.abs(slow).max() > 0


@pytest.mark.parametrize("case", list(CASES))
@pytest.mark.parametrize("S", [0.0, 1e-5])
def test_the_compiled_gains_and_their_application_match_the_python_ones(case: str,
                                                                         S: float) -> None:
    learner, _, trial = CASES[case]()
    lin = Linearizer(learner, use_fast=False)(trial)
    ny, nv = lin.C.shape[1], lin.B.shape[2]
    Q = np.diag([1.0] * (ny // 2) + [0.01] * (ny // 2))
    R, S_ = 1e-6 * np.eye(nv), S * np.eye(nv)
    slow = riccati_gains_python(lin, Q, R, S_)
    fast = riccati_gains(lin, Q, R, S_)
    for name in ("K", "L"):
        np.testing.assert_allclose(getattr(fast, name), getattr(slow, name), rtol=0,
                                   atol=1e-12 * np.abs(getattr(slow, name)).max())
    e, u = trial.e[1:], trial.u_ff + 1.0
    du = riccati_apply_python(lin, slow, e, u, Q, S_)
    np.testing.assert_allclose(riccati_apply(lin, fast, e, u, Q, S_), du, rtol=0,
                               atol=1e-12 * np.abs(du).max())
    assert np.abs(du).max() > 0


def test_threads_split_the_samples_without_changing_a_bit() -> None:
    robot = load_robot("panda")
    rng = np.random.default_rng(1)
    q = robot.neutral() + rng.uniform(-0.5, 0.5, (37, 7))
    v, u = rng.normal(size=(37, 7)), rng.normal(size=(37, 7))
    one = fast_linearize.step_jacobians(robot.model, q, v, u, robot.damping, 1e-3)
    two = fast_linearize.step_jacobians(robot.model, q, v, u, robot.damping, 1e-3, threads=3)
    assert all(np.array_equal(a, b) for a, b in zip(one, two))


def test_sub_steps_chain_the_jacobians_of_each_step() -> None:
    robot = planar(True, 0.7)
    rng = np.random.default_rng(2)
    q, v, u = rng.normal(size=(5, 2)), rng.normal(size=(5, 2)), rng.normal(size=(5, 2))
    A, B = fast_linearize.step_jacobians(robot.model, q, v, u, robot.damping, 0.01, substeps=2)
    A1, B1 = fast_linearize.step_jacobians(robot.model, q, v, u, robot.damping, 0.005)
    h = 0.005  # the state after the first half step, by the same RK4
    data = robot.model.createData()
    import pinocchio as pin

    def f(qs, vs, uk):  # noqa: ANN001, ANN202
        return vs, pin.aba(robot.model, data, qs, vs, uk - robot.damping * vs)

    mid = []
    for k in range(5):
        k1 = f(q[k], v[k], u[k])
        k2 = f(q[k] + h / 2 * k1[0], v[k] + h / 2 * k1[1], u[k])
        k3 = f(q[k] + h / 2 * k2[0], v[k] + h / 2 * k2[1], u[k])
        k4 = f(q[k] + h * k3[0], v[k] + h * k3[1], u[k])
        mid.append((q[k] + h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]),
                    v[k] + h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])))
    qm, vm = (np.array(x) for x in zip(*mid))
    A2, B2 = fast_linearize.step_jacobians(robot.model, qm, vm, u, robot.damping, 0.005)
    close(A, A2 @ A1)
    close(B, A2 @ B1 + B2)


def test_ilc_pin_fast_0_keeps_the_python_path(monkeypatch: pytest.MonkeyPatch) -> None:
    learner, _, trial = CASES["planar, gravity, friction, saturation"]()
    monkeypatch.setenv("ILC_PIN_FAST", "0")
    called: list[str] = []
    monkeypatch.setattr(fast_linearize, "step_jacobians", lambda *a, **k: called.append("j"))
    for name in ("riccati", "riccati_gains", "riccati_apply"):
        monkeypatch.setattr(fast_linearize, name, lambda *a, **k: called.append("r"))
    update = NormOptimal(learner, np.eye(4), 1e-6 * np.eye(2))
    frozen = NormOptimal(learner, np.eye(4), 1e-6 * np.eye(2), along=trial)
    assert np.isfinite(update.delta(trial)).all() and np.isfinite(frozen.delta(trial)).all()
    assert called == []


def test_the_kinematic_model_stays_on_the_python_path(monkeypatch: pytest.MonkeyPatch) -> None:
    import dataclasses

    learner, _, trial = CASES["planar, gravity, friction, saturation"]()
    kinematic = dataclasses.replace(learner, robot=None)
    monkeypatch.setattr(fast_linearize, "step_jacobians",
                        lambda *a, **k: pytest.fail("compiled path used without a robot"))
    lin = Linearizer(kinematic)(trial)
    assert np.isfinite(lin.A).all()


def test_without_a_compiler_the_update_takes_the_python_path(
        monkeypatch: pytest.MonkeyPatch, tmp_path) -> None:  # type: ignore[no-untyped-def]
    learner, _, trial = CASES["planar, gravity, friction, saturation"]()
    reference = NormOptimal(learner, np.eye(4), 1e-6 * np.eye(2)).delta(trial)
    monkeypatch.setenv("CXX", str(tmp_path / "no-such-compiler"))
    monkeypatch.setenv("ILC_PIN_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(fast_linearize, "_module", None)
    monkeypatch.setattr(fast_linearize, "_failure", None)
    assert not fast_linearize.available()
    du = NormOptimal(learner, np.eye(4), 1e-6 * np.eye(2)).delta(trial)
    close(du, reference)
    assert "no C++ compiler" in str(fast_linearize._failure)
