"""The safety gate (ilc_pin/safety.py) tested directly, limit by limit: every limit at its
value (allowed), just inside (allowed) and just outside (refused, or clipped with `clip`),
the prediction corrected by a last measured trial that differs from the model, the
clipping and scaling of an update, and the start-state check.

The arm is the paper's planar 2-link (robots/planar_2link.urdf) on a dyadic time grid
(dT = 2^-8 s), so limits set to a predicted peak are met exactly and rates of dyadic
ramps are exact."""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
import pinocchio as pin
import pytest

from ilc_pin.config.sections import parse_config
from ilc_pin.errors import ConfigError
from ilc_pin.experiment import Experiment, build_experiment
from ilc_pin.session.safety import HARD, SafetyGate, Verdict, Violation, start_check, start_error
from ilc_pin.trial import Trial

DT = 2.0 ** -8
N = 64
EPS = 1e-9  # "just": far below every predicted value, far above their rounding

BASE: dict[str, Any] = {
    "robot": {"source": "planar_2link", "gravity": [0.0, 0.0, 0.0]},
    "time": {"dt": DT, "T": N * DT},
    "reference": {"type": "circle", "amplitude": 0.5, "omega": 6.283185307179586,
                  "start": [1.0, -1.0]},
    "initial_state": {"velocity": "on_reference"},
    "feedback": {"type": "pd", "Kp": [10.0, 10.0], "Kv": [50.0, 50.0]},
    "learning": {"updates": [{"law": 2, "operator": "b",
                              "L": [[500.0, 0.0, 50.0, 0.0], [0.0, 500.0, 0.0, 50.0]]}]},
}
#: The same arm on the position channel (a PD servo; ILC learns a joint offset [rad]).
POSITION = dict(BASE, feedback={"type": "none"},
                channel={"type": "position",
                         "servo": {"type": "pd", "Kp": [400.0, 400.0], "Kv": [40.0, 40.0]}})
#: In-plane gravity that the robot compensates itself (Franka-style torque channel).
GRAVITY = dict(BASE, robot={"source": "planar_2link", "gravity": [0.0, -9.81, 0.0]},
               channel={"type": "torque", "robot_compensates": ["gravity"]})
#: The same in-plane gravity, known to the learner's model (the command includes it).
GRAVITY_KNOWN = dict(BASE, robot={"source": "planar_2link", "gravity": [0.0, -9.81, 0.0]})
#: An ideal second-order servo: the learner's model is kinematic (no robot).
KINEMATIC = dict(POSITION, channel={"type": "position", "servo": {
    "type": "second_order", "bandwidth_hz": 5.0, "damping": 0.7}})

CONFIGS = {"base": BASE, "position": POSITION, "gravity": GRAVITY,
           "gravity_known": GRAVITY_KNOWN, "kinematic": KINEMATIC}
_built: dict[str, Experiment] = {}


def experiment(name: str = "base") -> Experiment:
    """The experiment of one of the configs above, built once per test session."""
    if name not in _built:
        _built[name] = build_experiment(parse_config(CONFIGS[name]))
    return _built[name]


def gate(name: str = "base", **safety: Any) -> SafetyGate:
    """A SafetyGate of experiment `name` with config section `safety` set to `safety`
    (the section configures nothing but the gate, so the experiment is reused)."""
    ex = experiment(name)
    cfg = parse_config(dict(CONFIGS[name], safety=safety))
    return SafetyGate(dataclasses.replace(ex, config=cfg))


def zeros() -> np.ndarray:
    return np.zeros((N, 2))


def push() -> np.ndarray:
    """A feedforward torque [N m], shape (N, 2), that speeds both joints up."""
    return np.tile([200.0, -300.0], (N, 1))


def peak(x: np.ndarray, j: int) -> tuple[int, float]:
    """(sample, value) of the largest |x[:, j]|."""
    k = int(np.argmax(np.abs(x[:, j])))
    return k, float(x[k, j])


def only(violations: list[Violation]) -> Violation:
    assert len(violations) == 1, violations
    return violations[0]


# ---- position ----------------------------------------------------------------------------

def test_a_position_at_q_max_passes_just_below_passes_and_just_above_is_refused():
    q = gate().predict(zeros())[1]
    k = int(np.argmax(q[:, 0]))
    top = float(q[k, 0])
    for q_max, allowed in [(top, True), (top + EPS, True), (top - EPS, False)]:
        found = gate(q_max=[q_max, 10.0]).check(zeros())
        if allowed:
            assert found == []
        else:
            v = only(found)
            assert (v.kind, v.joint, v.sample, v.value, v.limit, v.unit) == (
                "position", "joint1", k, top, q_max, "rad")
            assert v.time == pytest.approx(k * DT, abs=1e-15)


def test_a_position_at_q_min_passes_just_above_passes_and_just_below_is_refused():
    q = gate().predict(zeros())[1]
    k = int(np.argmin(q[:, 1]))
    low = float(q[k, 1])
    for q_min, allowed in [(low, True), (low - EPS, True), (low + EPS, False)]:
        found = gate(q_min=[-10.0, q_min]).check(zeros())
        if allowed:
            assert found == []
        else:
            v = only(found)
            assert (v.kind, v.joint, v.sample, v.value, v.limit) == (
                "position", "joint2", k, low, q_min)


def test_a_position_limit_is_reported_with_its_own_sign():
    """The reported limit is q_min itself, even where q_min and the position differ in
    sign (joint 2 moves around -1 rad; q_min = +0.1 rad is broken everywhere)."""
    q = gate().predict(zeros())[1]
    v = only(gate(q_min=[-10.0, 0.1]).check(zeros()))
    k = int(np.argmin(q[:, 1]))
    assert (v.sample, v.value, v.limit) == (k, float(q[k, 1]), 0.1)


def test_the_position_margin_shrinks_both_position_limits():
    q = gate().predict(zeros())[1]
    top, low = float(q[:, 0].max()), float(q[:, 1].min())
    margin = 0.25
    assert gate(q_max=[top + margin, 10.0], position_margin=margin).check(zeros()) == []
    assert only(gate(q_max=[top + margin - EPS, 10.0],
                     position_margin=margin).check(zeros())).joint == "joint1"
    assert gate(q_min=[-10.0, low - margin], position_margin=margin).check(zeros()) == []
    assert only(gate(q_min=[-10.0, low - margin + EPS],
                     position_margin=margin).check(zeros())).joint == "joint2"


@pytest.mark.parametrize("field", ["q_min", "q_max", "v_max", "effort_max", "max_delta",
                                   "rate_limit"])
def test_a_per_joint_limit_of_the_wrong_length_names_its_field(field):
    with pytest.raises(ConfigError, match=rf"^'safety\.{field}': expected 2 values, got 3"):
        gate(**{field: [1.0, 2.0, 3.0]})


def test_the_default_position_limits_are_the_urdf_limits():
    g = gate()
    lim = experiment().robot.limits
    np.testing.assert_array_equal(g.q_min, lim.q_min)
    np.testing.assert_array_equal(g.q_max, lim.q_max)


# ---- velocity ----------------------------------------------------------------------------

@pytest.mark.parametrize("j", [0, 1])
def test_a_velocity_at_v_max_passes_just_below_passes_and_just_above_is_refused(j):
    v = gate().predict(push())[2]
    k, value = peak(v, j)
    for v_max, allowed in [(abs(value), True), (abs(value) + EPS, True),
                           (abs(value) - EPS, False)]:
        limits = [100.0, 100.0]
        limits[j] = v_max
        found = gate(v_max=limits).check(push())
        if allowed:
            assert found == []
        else:
            w = only(found)
            assert (w.kind, w.joint, w.sample, w.value, w.unit) == (
                "velocity", f"joint{j + 1}", k, value, "rad/s")
            assert w.limit == np.copysign(v_max, value)


def test_a_velocity_limit_binds_both_directions():
    """Joint 1 is pushed forwards, joint 2 backwards: each is refused by |q_dot| <= v_max."""
    v = gate().predict(push())[2]
    assert v[:, 0].max() > 0 > v[:, 1].min()
    k, value = peak(v, 1)
    assert value < 0
    w = gate(v_max=[100.0, -value - EPS]).check(push())
    assert [(x.joint, x.sample, x.value, x.limit) for x in w] == [
        ("joint2", k, value, value + EPS)]


def test_the_default_velocity_limit_is_the_urdf_limit():
    np.testing.assert_array_equal(gate().v_max, experiment().robot.limits.v_max)
    np.testing.assert_array_equal(gate(v_max=3.0).v_max, [3.0, 3.0])


# ---- effort ------------------------------------------------------------------------------

@pytest.mark.parametrize("j", [0, 1])
def test_an_effort_at_effort_max_passes_just_below_passes_and_just_above_is_refused(j):
    g = gate()
    tau = g.predict(push())[3]
    k, value = peak(tau, j)
    for limit, allowed in [(abs(value), True), (abs(value) + EPS, True),
                           (abs(value) - EPS, False)]:
        limits = [1e4, 1e4]
        limits[j] = limit
        found = gate(effort_max=limits).check(push())
        if allowed:
            assert found == []
        else:
            w = only(found)
            assert (w.kind, w.joint, w.sample, w.value, w.limit, w.unit) == (
                "effort", f"joint{j + 1}", k, value, np.copysign(limit, value), "N m")
            assert w.time == pytest.approx(k * DT, abs=1e-15)


def test_the_effort_is_the_model_trials_plant_input():
    g = gate()
    new, _, _, tau = g.predict(push())
    np.testing.assert_array_equal(tau, new.u)
    assert tau.shape == (N, 2)
    np.testing.assert_array_equal(g.effort_max, experiment().robot.limits.tau_max)


def test_the_effort_adds_the_gravity_the_robot_compensates_itself():
    """Torque channel with robot_compensates [gravity]: the learner's model has no
    gravity, the arm's effort is the command plus g(q)."""
    g = gate("gravity")
    assert g.add_gravity and not g.kinematic
    new, _, _, tau = g.predict(push())
    robot = experiment("gravity").robot
    data = robot.model.createData()
    gq = np.array([pin.computeGeneralizedGravity(robot.model, data, new.q[k])
                   for k in range(N)])
    assert np.abs(gq).max() > 1.0  # gravity in the plane of motion matters
    np.testing.assert_allclose(tau, new.u + gq, rtol=0, atol=1e-12)
    assert not gate().add_gravity  # no gravity at all: nothing to add


def test_the_effort_adds_no_gravity_the_learners_model_already_has():
    g = gate("gravity_known")
    assert not g.add_gravity
    new, _, _, tau = g.predict(push())
    np.testing.assert_array_equal(tau, new.u)


def test_an_effort_on_the_last_input_sample_is_found_at_its_time():
    u_ff = zeros()
    u_ff[N - 1, 0] = 900.0
    w = only(gate(effort_max=[800.0, 1e4]).check(u_ff))
    assert (w.kind, w.sample, w.time) == ("effort", N - 1, (N - 1) * DT)


def test_the_effort_of_a_kinematic_model_is_the_inverse_dynamics_of_its_motion():
    """Ideal servo (no robot in the learner's model): tau_k = M(q_k) a_k + n(q_k, v_k),
    a_k = (v_{k+1} - v_k) / dT, from the arm's own model (damping included)."""
    g = gate("kinematic")
    assert g.kinematic and not g.add_gravity
    offset = np.tile([0.05, -0.05], (N, 1))
    new, _, _, tau = g.predict(offset)
    robot = experiment("kinematic").robot
    assert np.any(robot.damping)
    a = np.diff(new.v, axis=0) / DT
    want = np.array([robot.M(new.q[k]) @ a[k] + robot.n(new.q[k], new.v[k])
                     for k in range(N)])
    np.testing.assert_allclose(tau, want, rtol=1e-12, atol=1e-9)
    k, value = peak(tau, 0)
    w = only(gate("kinematic", effort_max=[abs(value) - EPS, 1e4]).check(offset))
    assert (w.kind, w.sample, w.value) == ("effort", k, value)


# ---- change per trial --------------------------------------------------------------------

def test_a_change_of_max_delta_passes_just_less_passes_and_just_more_is_refused():
    u_last = zeros()
    step = np.zeros((N, 2))
    step[5, 1] = -0.5  # dyadic: u_ff - u_last is exact
    g = gate(max_delta=0.5)
    assert g.check(u_last + step, None, u_last) == []
    assert g.check(u_last + step * (1 - EPS), None, u_last) == []
    w = only(g.check(u_last + step * (1 + EPS), None, u_last))
    assert (w.kind, w.joint, w.sample, w.value, w.limit, w.unit) == (
        "change", "joint2", 5, -0.5 * (1 + EPS), -0.5, "N m")
    assert w.time == 5 * DT


def test_a_change_on_the_last_input_sample_is_found_at_its_time():
    u_ff = zeros()
    u_ff[N - 1, 1] = 1.0
    w = only(gate(max_delta=0.5).check(u_ff, None, zeros()))
    assert (w.kind, w.joint, w.sample, w.time) == ("change", "joint2", N - 1, (N - 1) * DT)


def test_a_change_is_checked_only_against_a_last_command():
    assert gate(max_delta=0.5).check(push()) == []
    found = gate(max_delta=0.5).check(push(), None, zeros())
    assert [(v.kind, v.joint, v.value, v.limit) for v in found] == [
        ("change", "joint1", 200.0, 0.5), ("change", "joint2", -300.0, -0.5)]


def test_the_default_change_limit_is_half_the_effort_limit_or_a_tenth_of_a_radian():
    np.testing.assert_array_equal(gate().max_delta, 0.5 * experiment().robot.limits.tau_max)
    np.testing.assert_array_equal(gate("position").max_delta, [0.1, 0.1])
    np.testing.assert_array_equal(gate(max_delta=[0.25, 0.5]).max_delta, [0.25, 0.5])


def test_a_change_on_the_position_channel_is_in_radians():
    offset = np.zeros((N, 2))
    offset[3, 0] = 0.02
    w = only(gate("position", max_delta=0.01).check(offset, None, zeros()))
    assert (w.kind, w.joint, w.sample, w.unit) == ("change", "joint1", 3, "rad")


def test_clip_limits_the_change_to_max_delta_and_says_where():
    u_last = np.tile([1.0, -2.0], (N, 1))
    d = np.zeros((N, 2))
    d[2:5, 0] = 0.75
    d[7, 1] = -0.625
    d[9, 1] = 0.25
    d[10, 0] = -0.5  # at the limit: kept, and not counted as clipped
    g = gate(max_delta=0.5)
    u, verdict = g.gate(u_last + d, None, u_last, clip=True)
    assert verdict.ok and verdict.scale == 1.0
    np.testing.assert_array_equal(u, u_last + np.clip(d, -0.5, 0.5))
    assert [v.joint for v in verdict.violations] == ["joint1", "joint2"]
    assert verdict.clipped == ["change of joint joint1 clipped to +-0.5 N m at 3 samples",
                               "change of joint joint2 clipped to +-0.5 N m at 1 samples"]


def test_without_clip_a_change_beyond_max_delta_is_refused_and_nothing_returned():
    u, verdict = gate(max_delta=0.5).gate(np.full((N, 2), 0.75), None, zeros())
    assert u is None and verdict.ok is False and verdict.clipped == [] and verdict.scale == 1.0
    assert [v.kind for v in verdict.violations] == ["change", "change"]


def test_a_change_at_max_delta_is_written_unchanged_with_or_without_clip():
    u_ff = np.full((N, 2), 0.5)
    for clip in (False, True):
        u, verdict = gate(max_delta=0.5).gate(u_ff, None, zeros(), clip=clip)
        assert u is u_ff and verdict == Verdict(True)


# ---- rate within a trial -----------------------------------------------------------------

def ramp(slope: float) -> np.ndarray:
    """A torque ramp on joint 1 rising by `slope` per sample, shape (N, 2)."""
    u = np.zeros((N, 2))
    u[:, 0] = slope * np.arange(N)
    return u


def test_a_rate_at_rate_limit_passes_just_less_passes_and_just_more_is_refused():
    rate = 1.0 / DT  # ramp(1.0): 1 N m per sample = 256 N m/s, exactly
    g = gate(rate_limit=rate)
    assert g.check(ramp(1.0)) == []
    assert g.check(ramp(1.0 - EPS)) == []
    w = only(g.check(ramp(1.0 + EPS)))
    assert (w.kind, w.joint, w.unit) == ("rate", "joint1", "N m/s")
    assert w.value == pytest.approx(rate * (1 + EPS), rel=1e-12)
    assert w.limit == rate and w.value > rate
    assert 0 <= w.sample < N - 1 and w.time == DT * (w.sample + 1)


def test_no_rate_limit_is_checked_unless_one_is_set():
    assert gate().rate_limit is None
    assert gate().check(ramp(5.0)) == []


def test_a_rate_is_the_rate_of_the_command_the_position_channel_plays():
    """Position channel: the command is q_ref + offset, so a zero offset is refused by a
    rate limit below the reference's own speed."""
    g = gate("position")
    q_ref = g.q_ref
    speed = np.abs(np.diff(q_ref[:N], axis=0) / DT).max(axis=0)
    assert gate("position", rate_limit=list(speed + EPS)).check(zeros()) == []
    found = gate("position", rate_limit=[speed[0] - EPS, 100.0]).check(zeros())
    assert [(v.kind, v.joint, v.unit) for v in found] == [("rate", "joint1", "rad/s")]


def test_clip_limits_the_rate_and_keeps_the_limited_command():
    """A ramp of 2 per sample under a limit of 1 per sample becomes a ramp of 1 per sample:
    every step after the first sample is limited."""
    u, verdict = gate(rate_limit=1.0 / DT).gate(ramp(2.0), clip=True)
    assert verdict.ok and verdict.scale == 1.0
    np.testing.assert_array_equal(u, ramp(1.0))
    assert verdict.clipped == [f"rate of joint joint1 limited to {1 / DT:.4g} N m/s at "
                               f"{N - 1} samples"]
    assert [v.kind for v in verdict.violations] == ["rate"]


def test_clip_limits_a_rate_in_both_directions_from_the_first_sample():
    u_ff = np.zeros((N, 2))
    u_ff[0, 1] = 3.0        # the first sample is kept as it is
    u_ff[8:, 1] = -3.0      # a step down, limited to 1 per sample
    u, verdict = gate(rate_limit=1.0 / DT).gate(u_ff, clip=True)
    want = np.zeros(N)
    want[0], want[1], want[2] = 3.0, 2.0, 1.0
    want[8:] = np.maximum(-np.arange(1, N - 7), -3.0)
    np.testing.assert_array_equal(u[:, 1], want)
    assert verdict.clipped == [f"rate of joint joint2 limited to {1 / DT:.4g} N m/s at 4 samples"]


def test_clip_limits_the_rate_of_the_position_command_not_of_the_offset():
    g = gate("position", rate_limit=[1.0, 100.0])
    u, verdict = g.gate(zeros(), clip=True)
    assert verdict.ok
    command = g.q_ref[:N] + u
    assert np.abs(np.diff(command[:, 0])).max() <= 1.0 * DT * (1 + 1e-12)
    assert np.abs(u[:, 0]).max() > 0 and np.array_equal(u[:, 1], np.zeros(N))


def test_a_rate_is_reported_with_the_other_limits_broken():
    found = gate(rate_limit=1.0 / DT, v_max=0.5).check(ramp(2.0))
    assert [v.kind for v in found] == ["velocity", "velocity", "rate"]


# ---- the prediction, corrected by the last measured trial --------------------------------

def measured(g: SafetyGate, u_last: np.ndarray) -> Trial:
    """A measured trial that the model does not predict: joint 1 half a radian off and
    every velocity 1.5 times the model's."""
    model = g.model.run(0, u_last)
    return dataclasses.replace(model, q=model.q + [0.5, 0.0], v=1.5 * model.v)


def test_the_prediction_of_the_last_command_is_the_last_measured_trial():
    g = gate()
    last = measured(g, push())
    _, q, v, _ = g.predict(push(), last, push())
    np.testing.assert_array_equal(q, last.q)
    np.testing.assert_array_equal(v, last.v)


def test_the_prediction_is_the_last_trial_plus_the_change_the_model_predicts():
    g = gate()
    u_last, u_ff = push(), 2.0 * push()
    last = measured(g, u_last)
    new, q, v, tau = g.predict(u_ff, last, u_last)
    a, b = g.model.run(0, u_ff), g.model.run(0, u_last)
    np.testing.assert_allclose(q, last.q + (a.q - b.q), rtol=0, atol=1e-13)
    np.testing.assert_allclose(v, last.v + (a.v - b.v), rtol=0, atol=1e-13)
    np.testing.assert_array_equal(new.q, a.q)
    np.testing.assert_array_equal(tau, a.u)  # the effort is the model's own
    assert np.abs(q - new.q).max() > 0.4


def test_without_a_last_trial_or_command_the_prediction_is_the_model_alone():
    g = gate()
    last = measured(g, zeros())
    alone = g.model.run(0, push())
    for args in [(None, None), (last, None), (None, zeros())]:
        _, q, v, _ = g.predict(push(), *args)
        np.testing.assert_array_equal(q, alone.q)
        np.testing.assert_array_equal(v, alone.v)


def test_a_diverged_last_trial_is_not_used_to_correct_the_prediction():
    g = gate()
    last = dataclasses.replace(measured(g, zeros()), diverged=True)
    _, q, _, _ = g.predict(push(), last, zeros())
    np.testing.assert_array_equal(q, g.model.run(0, push()).q)


def test_the_limits_are_checked_on_the_corrected_prediction():
    """The measured arm moved faster than the model says: a velocity limit the model
    alone keeps is broken by the corrected prediction, and a position limit likewise."""
    g = gate()
    u_last, u_ff = push(), 1.25 * push()
    last = measured(g, u_last)
    v_model = np.abs(g.model.run(0, u_ff).v).max(axis=0)
    v_limit = list(v_model + 1e-6)
    assert gate(v_max=v_limit).check(u_ff) == []
    found = gate(v_max=v_limit).check(u_ff, last, u_last)
    assert {v.kind for v in found} == {"velocity"}
    q_model = g.model.run(0, u_ff).q[:, 0].max()
    q_limit = [q_model + 1e-6, 10.0]
    assert gate(q_max=q_limit).check(u_ff) == []
    assert [v.kind for v in gate(q_max=q_limit).check(u_ff, last, u_last)] == ["position"]


def test_clipping_scales_the_update_by_the_corrected_prediction():
    g = gate()
    u_last, u_ff = push(), 3.0 * push()
    last = measured(g, u_last)
    v_peak = np.abs(g.predict(u_last, last, u_last)[2]).max()
    g = gate(v_max=float(v_peak) * 1.05)
    u, verdict = g.gate(u_ff, last, u_last, clip=True)
    assert verdict.ok and 0 < verdict.scale < 1
    assert [v for v in g.check(u, last, u_last) if v.kind in HARD] == []
    too_far = u_last + 2 * verdict.scale * (u_ff - u_last)
    assert [v.kind for v in g.check(too_far, last, u_last)] != []


# ---- divergence of the prediction --------------------------------------------------------

def test_a_command_that_makes_the_model_diverge_is_refused_from_the_first_bad_sample():
    g = gate()
    u_ff = np.tile([1e7, 0.0], (N, 1))
    new = g.model.run(0, u_ff)
    assert new.diverged
    k = int(np.argmax(~np.isfinite(new.q).all(axis=1)))
    v = only(g.check(u_ff))
    assert (v.kind, v.joint, v.sample, v.time) == ("prediction", "all", k, k * DT)
    assert np.isnan(v.value) and np.isnan(v.limit) and v.unit == ""
    assert str(v) == ("the learner's model diverges with this command (from sample "
                      f"{k}, t = {k * DT:.3f} s)")


def test_a_diverged_prediction_without_a_bad_sample_is_refused_at_the_last_sample():
    """A model trial flagged diverged whose samples are all finite (its J overflowed)."""
    g = gate()
    flagged = dataclasses.replace(g.model.run(0, zeros()), diverged=True)
    g.model = type("Flagged", (), {"run": staticmethod(lambda i, u: flagged)})()
    v = only(g.check(zeros()))
    assert (v.kind, v.sample, v.time) == ("prediction", N, N * DT)


def test_a_non_finite_corrected_prediction_is_refused_at_its_first_bad_sample():
    g = gate()
    last = measured(g, zeros())
    q = last.q.copy()
    q[6, 1] = np.inf
    v = only(g.check(push(), dataclasses.replace(last, q=q), zeros()))
    assert (v.kind, v.sample) == ("prediction", 6)
    w = last.v.copy()
    w[9, 0] = np.nan
    assert only(g.check(push(), dataclasses.replace(last, v=w), zeros())).sample == 9


# ---- the gate: refusing, clipping, scaling -----------------------------------------------

def hard_limit(kind: str, u_ff: np.ndarray) -> dict[str, Any]:
    """A safety section whose `kind` limit lies between the zero command's prediction and
    u_ff's, so the base is safe and the full update is not."""
    g = gate()
    _, q0, v0, t0 = g.predict(zeros())
    _, q1, v1, t1 = g.predict(u_ff)
    if kind == "position":
        return {"q_max": [float(q0[:, 0].max() + q1[:, 0].max()) / 2, 10.0]}
    if kind == "velocity":
        return {"v_max": float(np.abs(v0).max() + np.abs(v1).max()) / 2}
    return {"effort_max": float(np.abs(t0).max() + np.abs(t1).max()) / 2}


@pytest.mark.parametrize("kind", ["position", "velocity", "effort"])
def test_without_clip_a_hard_limit_refuses_the_command(kind):
    u_ff = push()
    u, verdict = gate(**hard_limit(kind, u_ff)).gate(u_ff, None, zeros())
    assert u is None and not verdict.ok
    assert {v.kind for v in verdict.violations} == {kind}
    assert verdict.line().startswith("safety: REFUSED, no command written: " + kind)


@pytest.mark.parametrize("kind", ["position", "velocity", "effort"])
def test_clip_scales_the_update_by_the_largest_power_of_a_half_that_is_safe(kind):
    u_ff = push()
    g = gate(**hard_limit(kind, u_ff))
    u, verdict = g.gate(u_ff, None, zeros(), clip=True)
    s = verdict.scale
    assert verdict.ok and s in {0.5, 0.25, 0.125, 0.0625, 0.03125, 0.015625}
    np.testing.assert_array_equal(u, s * u_ff)
    assert g.check(u, None, zeros()) == []
    assert {v.kind for v in g.check(2 * s * u_ff, None, zeros())} == {kind}
    assert {v.kind for v in verdict.violations} == {kind}
    assert verdict.clipped == [f"update scaled by {s:g} to keep the predicted trial within "
                               "the position, velocity and effort limits"]
    assert verdict.line() == "safety: clipped: " + verdict.clipped[0]


def test_clip_drops_an_update_whose_sixty_fourth_still_breaks_a_limit():
    g = gate()
    u_ff = np.tile([3e4, 0.0], (N, 1))  # 1/64 of it is still ~470 N m
    v0 = np.abs(g.predict(zeros())[2]).max()
    g = gate(v_max=float(v0) + 1e-6, max_delta=1e5)
    assert "velocity" in [v.kind for v in g.check(u_ff / 64)]
    u, verdict = g.gate(u_ff, None, zeros(), clip=True)
    assert verdict.ok and verdict.scale == 0.0
    np.testing.assert_array_equal(u, zeros())
    assert verdict.clipped[-1].startswith("update scaled by 0 to keep")


def test_clip_refuses_when_even_the_last_command_breaks_a_limit():
    g = gate()
    v0 = np.abs(g.predict(zeros())[2]).max()
    g = gate(v_max=float(v0) - 1e-6, max_delta=0.5)
    u, verdict = g.gate(np.full((N, 2), 0.75), None, zeros(), clip=True)
    assert u is None and verdict.ok is False and verdict.scale == 0.0
    assert {v.kind for v in verdict.violations} == {"velocity"}  # the base's, hard only
    assert verdict.clipped[0].startswith("change of joint joint1 clipped")


def test_clip_from_no_last_command_scales_towards_zero():
    g = gate(**hard_limit("velocity", push()))
    u, verdict = g.gate(push(), clip=True)
    assert verdict.ok and 0 < verdict.scale < 1
    np.testing.assert_array_equal(u, verdict.scale * push())


def test_a_safe_command_is_written_unchanged_with_or_without_clip():
    for clip in (False, True):
        u, verdict = gate().gate(push(), None, zeros(), clip=clip)
        assert u is not None and np.array_equal(u, push()) and verdict == Verdict(True)
        assert verdict.line() == "safety: ok (predicted trial within every limit)"


def test_what_rounding_leaves_of_a_clipped_rate_does_not_scale_the_update():
    """A rate limit that is no binary fraction: the limited command's steps differ from
    rate_limit dT in the last bit, so its re-check still flags a rate a hair over the limit;
    only position, velocity, effort and the prediction may scale the update."""
    g = gate(rate_limit=10.0 / 3.0)
    u, verdict = g.gate(ramp(2.0), clip=True)
    left = g.check(u)
    assert {v.kind for v in left} == {"rate"}
    assert max(v.value - v.limit for v in left) < 1e-12
    assert verdict.ok and verdict.scale == 1.0
    assert set(HARD) == {"prediction", "position", "velocity", "effort"}


def test_a_rate_clip_keeps_the_last_command_as_the_base_of_the_update():
    """The rate is limited on the whole command u_last + change, and the change kept is
    what is left of it after the limit."""
    u_last = np.tile([1.0, 0.0], (N, 1))
    u, verdict = gate(rate_limit=1.0 / DT).gate(u_last + ramp(2.0), None, u_last, clip=True)
    assert verdict.ok and verdict.scale == 1.0
    np.testing.assert_array_equal(u, u_last + ramp(1.0))


def the_peak_speed(g: SafetyGate, u_ff: np.ndarray, j: int | None = None) -> float:
    """The largest predicted |q_dot| [rad/s] (of joint j, or of any joint)."""
    v = g.predict(u_ff)[2]
    return float(np.abs(v if j is None else v[:, j]).max())


#: Limits far from this arm's motion but speed (and max_delta, the change per trial).
WIDE = {"q_min": [-100.0, -100.0], "q_max": [100.0, 100.0], "effort_max": 1e5,
        "max_delta": 1e5}


@pytest.mark.parametrize("s", [0.5, 1.0 / 64])
def test_clip_scales_down_to_exactly_the_first_safe_power_of_a_half(s):
    """A speed limit between the predictions of s u_ff and 2 s u_ff: the update is scaled
    by s, the smallest factor tried is 1/64."""
    u_ff = 8.0 * push()
    g = gate()
    low, high = the_peak_speed(g, s * u_ff, 0), the_peak_speed(g, 2 * s * u_ff, 0)
    assert low < high
    u, verdict = gate(v_max=[(low + high) / 2, 1e3], **WIDE).gate(u_ff, None, zeros(),
                                                                   clip=True)
    assert verdict.ok and verdict.scale == s
    np.testing.assert_array_equal(u, s * u_ff)


def test_clip_drops_an_update_rather_than_scale_it_below_a_sixty_fourth():
    """Safe at 1/128 of the update, unsafe at 1/64: the update is dropped (the last
    command is written again), not scaled further."""
    u_ff = 8.0 * push()
    g = gate()
    low, high = the_peak_speed(g, u_ff / 128, 0), the_peak_speed(g, u_ff / 64, 0)
    assert the_peak_speed(g, zeros(), 0) < low < high
    u, verdict = gate(v_max=[(low + high) / 2, 1e3], **WIDE).gate(u_ff, None, zeros(),
                                                                   clip=True)
    assert verdict.ok and verdict.scale == 0.0
    np.testing.assert_array_equal(u, zeros())


def test_the_gate_refuses_a_command_only_the_corrected_prediction_shows_unsafe():
    """The last trial was measured faster than the model predicted it: a command the model
    alone finds safe is refused (without clip) or scaled (with clip), by the prediction
    corrected by that trial."""
    g = gate()
    last = measured(g, zeros())
    u_ff = push()
    alone = the_peak_speed(g, u_ff)
    corrected = float(np.abs(g.predict(u_ff, last, zeros())[2]).max())
    base = float(np.abs(last.v).max())
    assert max(alone, base) < corrected
    limit = gate(v_max=(max(alone, base) + corrected) / 2, max_delta=1e5)
    assert limit.check(u_ff) == []
    u, verdict = limit.gate(u_ff, last, zeros())
    assert u is None and verdict.ok is False
    assert {v.kind for v in verdict.violations} == {"velocity"}
    u, verdict = limit.gate(u_ff, last, zeros(), clip=True)
    assert verdict.ok and 0 < verdict.scale < 1
    assert [v for v in limit.check(u, last, zeros()) if v.kind in HARD] == []


def test_clip_refuses_when_the_last_measured_trial_itself_breaks_a_limit():
    """The model alone finds the last command safe; the trial measured with it was not."""
    g = gate()
    u_last = push()
    last = measured(g, u_last)
    alone = the_peak_speed(g, u_last)
    measured_peak = float(np.abs(last.v).max())
    assert alone < measured_peak
    limit = gate(v_max=(alone + measured_peak) / 2, max_delta=1e5)
    u, verdict = limit.gate(2.0 * u_last, last, u_last, clip=True)
    assert u is None and verdict.ok is False and verdict.scale == 0.0
    assert verdict.violations == [v for v in limit.check(u_last, last, u_last)
                                  if v.kind in HARD] != []


# ---- reporting ---------------------------------------------------------------------------

def test_a_violation_names_the_joint_sample_time_value_limit_and_unit():
    v = Violation("velocity", "joint2", 12, 0.1875, -3.25, -3.0, "rad/s")
    assert str(v) == ("velocity limit: joint joint2 at sample 12 (t = 0.188 s): -3.25 rad/s, "
                      "limit -3 rad/s")


def test_a_verdict_serialises_its_violations_with_their_text():
    v = Violation("effort", "joint1", 3, 0.046875, 12.5, 10.0, "N m")
    d = Verdict(False, [v], ["a note"], 0.25).to_dict()
    assert d == {"ok": False, "clipped": ["a note"], "scale": 0.25, "violations": [
        {"kind": "effort", "joint": "joint1", "sample": 3, "time": 0.046875, "value": 12.5,
         "limit": 10.0, "unit": "N m", "text": str(v)}]}
    w = dataclasses.replace(v, joint="joint2")
    assert Verdict(False, [v, w]).line() == ("safety: REFUSED, no command written: "
                                             f"{v}; {w}")
    assert Verdict(True, [v], ["x", "y"]).line() == "safety: clipped: x; y"


def test_one_violation_per_joint_and_kind_at_its_largest_excess():
    g = gate(v_max=0.001, effort_max=0.001)
    found = g.check(push())
    assert [(v.kind, v.joint) for v in found] == [
        ("velocity", "joint1"), ("velocity", "joint2"), ("effort", "joint1"),
        ("effort", "joint2")]
    v = g.predict(push())[2]
    for w, j in zip(found[:2], (0, 1)):
        assert (w.sample, w.value) == peak(v, j)


# ---- the start state ---------------------------------------------------------------------

def started(offset: list[float]) -> Trial:
    trial = gate().model.run(0, zeros())
    q = trial.q.copy()
    q[0] += offset
    return dataclasses.replace(trial, q=q)


def test_the_start_error_is_the_largest_joint_distance_from_q0():
    q0 = experiment().runner.q0
    assert start_error(started([0.0, 0.0]), q0) == (0.0, 0)
    assert start_error(started([0.001, -0.0625]), q0) == (0.0625, 1)
    assert start_error(started([-0.5, 0.25]), q0) == (0.5, 0)


def test_a_start_at_the_tolerance_passes_just_inside_passes_and_just_outside_is_flagged():
    q0 = experiment().runner.q0
    tol = 0.0078125  # dyadic: q(0) - q0 is exact
    assert start_check(started([0.0, tol]), q0, tol) == (tol, 1, True)
    assert start_check(started([0.0, -tol * (1 - EPS)]), q0, tol)[2]
    assert start_check(started([-tol * (1 + EPS), 0.0]), q0, tol) == (
        pytest.approx(tol * (1 + EPS), rel=1e-12), 0, False)
