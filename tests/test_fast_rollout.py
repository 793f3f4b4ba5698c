"""The compiled trial loop (ilc_pin.sim.fast) reproduces the Python loop, the reference.

Skipped, with a message, only where no C++ compiler exists; where one does, a failing build
fails these tests.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import shutil
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from ilc_pin import build_experiment, load_config, load_robot
from ilc_pin.sim import fast
from ilc_pin.sim.fast.build import build_key, find_toolchain
from ilc_pin.sim.feedback import PD, Feedback, NoFeedback, VelocityDamping
from ilc_pin.model.outputs import JointOutput
from ilc_pin.sim.plant import TorquePlant
from ilc_pin.model.robot import Robot
from ilc_pin.sim.rollout import CHECK_EVERY, TrialRunner
from ilc_pin.trial import Trial

RTOL = 1e-10
CONFIGS = Path(__file__).resolve().parent.parent / "configs"
PLANAR_GRAVITY = (0.0, -9.81, 0.0)  # in the plane of motion


@pytest.fixture(scope="module", autouse=True)
def compiled() -> None:
    if shutil.which(os.environ.get("CXX", "g++")) is None:
        pytest.skip("no C++ compiler (g++ or $CXX) on PATH: the compiled rollout is not "
                    "built here and trials use the Python loop")
    fast.build()  # raises BuildError, failing every test here, if the build is broken
    assert fast.available()


@pytest.fixture(autouse=True)
def fast_enabled(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("ILC_PIN_FAST", raising=False)


@pytest.fixture
def calls(monkeypatch: pytest.MonkeyPatch) -> list[int]:
    """Counts calls of fast.rollout, to tell which loop a trial ran."""
    seen: list[int] = []
    original = fast.rollout

    def spy(*args, **kwargs):  # type: ignore[no-untyped-def]
        seen.append(1)
        return original(*args, **kwargs)

    monkeypatch.setattr(fast, "rollout", spy)
    return seen


def make_runner(robot: Robot, feedback: Feedback, N: int, dt: float,
                u_limit: np.ndarray | None = None, state_limit: float = 1e3) -> TrialRunner:
    """A joint-space runner on a circle-like reference around the robot's neutral pose."""
    nv = robot.nv
    t = np.arange(N + 1) * dt
    q0 = robot.neutral() + 0.3
    phase = np.arange(nv)
    q_ref = q0 + 0.2 * np.sin(3.0 * t[:, None] + phase)
    v_ref = 0.6 * np.cos(3.0 * t[:, None] + phase)
    r = np.hstack([q_ref, v_ref])
    return TrialRunner(TorquePlant(robot, dt), JointOutput(nv), feedback, t, r, r[0, :nv],
                       r[0, nv:], u_limit, state_limit)


def pd(nv: int, kp: float, kv: float) -> PD:
    return PD(kp * np.eye(nv), kv * np.eye(nv))


def u_ff(N: int, nv: int, scale: float, seed: int = 0) -> np.ndarray:
    return scale * np.random.default_rng(seed).standard_normal((N, nv))


def run_both(runner: TrialRunner, u: np.ndarray) -> tuple[Trial, Trial]:
    return runner.run(0, u), dataclasses.replace(runner, use_fast=False).run(0, u)


def assert_close(a: np.ndarray, b: np.ndarray, name: str) -> None:
    """Same NaN pattern; elsewhere max|a - b| <= RTOL * max|b| (relative to the array)."""
    assert np.array_equal(np.isnan(a), np.isnan(b)), f"{name}: NaN samples differ"
    finite = ~np.isnan(b)
    scale = max(float(np.abs(b[finite]).max(initial=0.0)), 1e-300)
    error = float(np.abs(a[finite] - b[finite]).max(initial=0.0))
    assert error <= RTOL * scale, f"{name}: max error {error:.3e} vs scale {scale:.3e}"


def assert_same_trial(a: Trial, b: Trial) -> None:
    assert a.diverged == b.diverged
    for name in ("q", "v", "u", "u_fb", "y", "e"):
        assert_close(getattr(a, name), getattr(b, name), name)
    assert np.isnan(a.J) == np.isnan(b.J)
    if not np.isnan(b.J):
        assert abs(a.J - b.J) <= RTOL * abs(b.J)


@pytest.fixture(scope="module")
def planar() -> Robot:
    return load_robot("planar_2link", gravity=PLANAR_GRAVITY)


@pytest.mark.parametrize("feedback", ["pd", "none", "velocity_damping"])
def test_planar_arm_with_gravity_matches_the_python_loop(planar: Robot, feedback: str,
                                                         calls: list[int]) -> None:
    nv = planar.nv
    fb = {"pd": pd(nv, 10.0, 50.0), "none": NoFeedback(nv),
          "velocity_damping": VelocityDamping(5.0 * np.eye(nv))}[feedback]
    runner = make_runner(planar, fb, N=200, dt=0.005)
    a, b = run_both(runner, u_ff(200, nv, 5.0))
    assert calls == [1]
    assert not b.diverged
    assert_same_trial(a, b)


def test_no_feedback_is_bit_identical_to_the_python_loop(planar: Robot) -> None:
    a, b = run_both(make_runner(planar, NoFeedback(2), N=100, dt=0.005), u_ff(100, 2, 5.0))
    assert np.array_equal(a.q, b.q) and np.array_equal(a.v, b.v)


def test_active_saturation_matches_and_u_fb_is_taken_before_saturation(planar: Robot) -> None:
    limit = np.array([3.0, 2.0])
    runner = make_runner(planar, pd(2, 10.0, 50.0), N=200, dt=0.005, u_limit=limit)
    u = u_ff(200, 2, 8.0)
    a, b = run_both(runner, u)
    assert_same_trial(a, b)
    saturated = np.abs(u + a.u_fb) > limit
    assert saturated.mean() > 0.2  # the limit binds often
    assert np.allclose(np.abs(a.u[saturated]), np.broadcast_to(limit, a.u.shape)[saturated])


@pytest.mark.parametrize("name", ["panda", "ur5"])
def test_arms_with_pd_and_gravity_match_the_python_loop(name: str, calls: list[int]) -> None:
    exp = build_experiment(load_config(CONFIGS / f"{name}_joint_circle.yaml"))
    assert isinstance(exp.feedback, PD) and exp.plant.robot.model.gravity.linear[2] < 0
    runner = dataclasses.replace(exp.runner, t=exp.runner.t[:501], r=exp.runner.r[:501])
    a, b = run_both(runner, u_ff(500, exp.robot.nv, 2.0))
    assert calls == [1]
    assert not b.diverged
    assert_same_trial(a, b)


def test_divergence_is_detected_at_the_same_sample_with_nan_fill(planar: Robot) -> None:
    runner = make_runner(planar, pd(2, 1.0, 1.0), N=200, dt=0.005, state_limit=50.0)
    a, b = run_both(runner, np.full((200, 2), 200.0))
    assert a.diverged and b.diverged
    assert_same_trial(a, b)
    first_nan = int(np.isnan(a.q).any(axis=1).argmax())
    assert first_nan > CHECK_EVERY and (first_nan - 1) % CHECK_EVERY == 0
    assert np.isnan(a.v[first_nan:]).all()
    assert not a.u[first_nan:].any() and not a.u_fb[first_nan:].any()


def test_divergence_seen_only_by_the_final_check_agrees(planar: Robot) -> None:
    runner = make_runner(planar, NoFeedback(2), N=12, dt=0.005, state_limit=5.0)
    a, b = run_both(runner, np.full((12, 2), 100.0))
    assert a.diverged and b.diverged
    assert not np.isnan(a.q).any()  # between checks: flagged, not NaN-filled
    assert_same_trial(a, b)


def test_a_non_finite_input_diverges_the_same_way(planar: Robot) -> None:
    u = u_ff(100, 2, 5.0)
    u[5, 0] = np.nan
    a, b = run_both(make_runner(planar, pd(2, 10.0, 50.0), N=100, dt=0.005), u)
    assert a.diverged and b.diverged
    assert_same_trial(a, b)


def continuous_joint_robot() -> Robot:
    """A pendulum on an unbounded revolute joint: nq = 2 (cos, sin), nv = 1."""
    model = pin.Model()
    joint = model.addJoint(0, pin.JointModelRUBZ(), pin.SE3.Identity(), "hinge")
    model.appendBodyToJoint(joint, pin.Inertia.FromSphere(1.0, 0.1),
                            pin.SE3(np.eye(3), np.array([0.5, 0.0, 0.0])))
    model.damping[:] = 0.1
    return Robot("pendulum", Path("pendulum.urdf"), [], model)


def test_a_model_with_nq_not_nv_falls_back_to_the_python_loop(calls: list[int]) -> None:
    robot = continuous_joint_robot()
    assert (robot.nq, robot.nv) == (2, 1)
    t = np.arange(11) * 0.01
    runner = TrialRunner(TorquePlant(robot, 0.01), JointOutput(1), VelocityDamping(np.eye(1)),
                         t, np.zeros((11, 3)), pin.neutral(robot.model), np.zeros(1))
    q, v = np.full((11, 2), np.nan), np.full((11, 1), np.nan)
    diverged = runner._simulate(np.ones((10, 1)), q, v, np.zeros((10, 1)), np.zeros((10, 1)))
    assert calls == [] and not diverged and np.isfinite(q).all()
    with pytest.raises(ValueError, match="nq == nv"):
        fast.rollout(robot.model, q[0], v[0], np.ones((10, 1)), np.zeros((1, 2)),
                     robot.damping, None, 0.01, 1e3, CHECK_EVERY)


def test_ilc_pin_fast_0_forces_the_python_loop(planar: Robot, calls: list[int],
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("ILC_PIN_FAST", "0")
    make_runner(planar, NoFeedback(2), N=20, dt=0.005).run(0, np.zeros((20, 2)))
    assert calls == []


def test_a_missing_compiler_is_logged_once_and_trials_use_the_python_loop(
        planar: Robot, calls: list[int], monkeypatch: pytest.MonkeyPatch, tmp_path: Path,
        caplog: pytest.LogCaptureFixture) -> None:
    monkeypatch.setenv("CXX", str(tmp_path / "no-such-compiler"))
    monkeypatch.setenv("ILC_PIN_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(fast, "_module", None)
    monkeypatch.setattr(fast, "_failure", None)
    runner = make_runner(planar, NoFeedback(2), N=20, dt=0.005)
    with caplog.at_level(logging.WARNING, logger="ilc_pin.sim.fast"):
        assert not fast.available()
        trial = runner.run(0, np.zeros((20, 2)))
        assert not fast.available()
    assert calls == [] and np.isfinite(trial.q).all()
    messages = [r.getMessage() for r in caplog.records if "unavailable" in r.getMessage()]
    assert len(messages) == 1 and "no C++ compiler" in messages[0]


def test_a_second_build_is_served_from_the_cache() -> None:
    report = fast.build()
    assert report.cached and report.path.is_file()
    assert report.path.parent.name == f"rollout-{build_key(find_toolchain())}"


def test_the_compile_definitions_are_pins_own() -> None:
    defines = find_toolchain().defines
    assert "PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION" in defines  # aba from libpinocchio
    assert "BOOST_MPL_LIMIT_LIST_SIZE=30" in defines  # variant sizes as pin was built
    assert not any("$<" in d for d in defines)


def test_a_failed_build_is_remembered_until_forced(monkeypatch: pytest.MonkeyPatch,
                                                  tmp_path: Path) -> None:
    monkeypatch.setenv("CXX", shutil.which("false") or "false")  # a "compiler" that fails
    monkeypatch.setenv("ILC_PIN_CACHE", str(tmp_path))
    with pytest.raises(fast.BuildError, match="failed"):
        fast.build()
    with pytest.raises(fast.BuildError, match="--force"):
        fast.build()
    with pytest.raises(fast.BuildError, match=r"failed \(exit 1\)"):
        fast.build(force=True)
    assert not [p for p in tmp_path.iterdir() if p.is_dir()]  # no half-built folder left


def test_sub_stepped_plant_for_stiff_friction_matches_the_python_loop(calls: list[int]) -> None:
    xarm = load_robot("xarm7")  # URDF damping on light wrists: 15 RK4 steps per sample
    runner = make_runner(xarm, pd(7, 20.0, 2.0), N=100, dt=0.001)
    stepped = dataclasses.replace(runner, plant=TorquePlant(xarm, 0.001, 15))
    a, b = run_both(stepped, u_ff(100, 7, 0.5))
    assert calls == [1] and not b.diverged
    assert_same_trial(a, b)
    assert runner.run(0, u_ff(100, 7, 0.5)).diverged  # one RK4 step per sample blows up
