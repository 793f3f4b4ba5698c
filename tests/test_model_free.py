"""Model-free gradient ILC (learning/model_free.py): the probes measure the model's adjoint
gradient on a plant identical to the model, the law learns on a plant its model gets
badly wrong, probe trials are counted apart from learning trials, a run interrupted in
the middle of its probes resumes to the same trials, and bad settings are refused."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from ilc_pin.config.sections import load_config, parse_config
from ilc_pin.errors import ConfigError
from ilc_pin.experiment import build_experiment
from ilc_pin.learning.gradient import adjoint, forward
from ilc_pin.learning.linearization import Linearizer
from ilc_pin.store.results import load_run

ROOT = Path(__file__).resolve().parent.parent
REST = {"type": "cosine", "amplitude": [0.0, 0.0], "omega": 1.0, "start": [1.0, -1.0]}
CIRCLE = {"type": "circle", "amplitude": 0.3, "omega": float(np.pi), "start": [1.0, -1.0],
          "at_rest": True}


def data(reference: dict, law: dict | None = None, half_inertia: bool = False,
         **stop) -> dict:
    """A planar 2-link arm (no gravity), joint PD, 2 s at 200 Hz; half_inertia: the
    learner's links at 0.5 x the URDF's mass and inertia, the plant the URDF's."""
    robot = {"source": "planar_2link", "gravity": [0.0, 0.0, 0.0]}
    out = {"name": "mf", "robot": dict(robot), "time": {"dt": 0.005, "T": 2.0},
           "reference": reference, "initial_state": {"velocity": "at_rest"},
           "feedback": {"type": "pd", "Kp": [400.0, 400.0], "Kv": [80.0, 80.0]},
           "learning": {"updates": [law or {"law": "model_free_gradient"}]},
           "stop": {"tolerance": 1e-6, "max_iterations": 10} | stop}
    if half_inertia:
        out["robot"]["inertia"] = [{"link": "link1", "scale": 0.5},
                                   {"link": "link2", "scale": 0.5}]
        out["plant"] = {"robot": robot}
    return out


def probed(reference: dict, scale: float, baseline: str, u_ff: np.ndarray | None = None):
    """(update, learning trial, its probes, the linearization along the baseline trial)."""
    ex = build_experiment(parse_config(data(reference, {
        "law": "model_free_gradient", "probe_scale": scale, "baseline": baseline})))
    update = ex.loop.phases[0].updates[0]
    N = ex.config.time.N
    trial = ex.runner.run(0, np.zeros((N, 2)) if u_ff is None else u_ff)
    probes: list = []
    for k in range(update.probes):
        probes.append(ex.runner.run(1 + k, update.probe_input(trial, probes)))
    base = trial if baseline == "trial" else probes[0]
    return update, trial, probes, Linearizer(ex.learner)(base)


def relative(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def weighted(trial) -> np.ndarray:
    """[Q e1, 0] at samples 1..N (Q = I on positions): what gradient.adjoint takes."""
    w = np.zeros((trial.N, 4))
    w[:, :2] = trial.e[1:, :2]
    return w


def test_at_rest_the_probes_measure_the_models_adjoint_gradient() -> None:
    """Around the arm at rest (baseline: mean, the mean of a zero-mean signal is zero) the
    closed loop's linearization is time-invariant, so R G R = G^T and the probes' estimate
    is the model's adjoint G^T Q e1 up to the plant's nonlinearity in the probe, which is
    first order in its size: halving the probe halves the difference (measured: 2.3e-5
    relative for probes of up to 0.48 N m; the floor of the linearization's own accuracy
    is below 1e-8)."""
    t = np.arange(400) * 0.005
    u = 0.05 * np.column_stack([np.sin(np.pi * t), np.cos(2 * np.pi * t)])
    u -= u.mean(axis=0)
    gaps = []
    for scale in (4000.0, 2000.0):
        update, trial, probes, lin = probed(REST, scale, "mean", u)
        assert np.allclose(probes[0].e, 0.0, atol=1e-12)  # the mean probe: at rest
        gaps.append(relative(update.gradient(trial, probes), adjoint(lin, weighted(trial))))
    assert gaps[0] < 1e-4
    assert 1.8 < gaps[0] / gaps[1] < 2.2


def test_along_a_motion_the_probes_measure_the_time_reversed_linear_response() -> None:
    """Along the circle the linearization is time-varying: the probes measure R G R Q e1
    (G the lifted linearization along the trial), again to first order in the probe,
    and R G R differs from the adjoint G^T by how the closed loop changes between t and
    T - t, a difference that does not shrink with the probe. It is still a descent
    direction of the linear model's cost. Measured: 3.6e-3 from R G R for probe_scale 400
    (the stiffness, as `auto`), 4.7 % from G^T whatever the probe's size."""
    gaps, adjoint_gaps = [], []
    for scale in (400.0, 200.0):
        update, trial, probes, lin = probed(CIRCLE, scale, "trial")
        g = update.gradient(trial, probes)
        e1 = trial.e[1:, :2]
        mirror = forward(lin, e1[::-1] * scale)[:, :2][::-1] / scale
        gaps.append(relative(g, mirror))
        adjoint_gaps.append(relative(g, adjoint(lin, weighted(trial))))
        assert float(np.sum(e1 * forward(lin, g)[:, :2])) > 0.0
    assert gaps[0] < 1e-2 and 1.8 < gaps[0] / gaps[1] < 2.2
    assert abs(adjoint_gaps[0] - adjoint_gaps[1]) < 0.05 * adjoint_gaps[0]
    assert 0.01 < adjoint_gaps[0] < 0.1


def test_it_learns_the_circle_on_a_plant_twice_as_heavy_as_its_model(tmp_path) -> None:
    """The learner's links at half the URDF's inertia; the law never reads the model and
    reaches J < 1e-6 (measured: 6 updates, 13 trials with the probes)."""
    cfg = parse_config(data(CIRCLE, half_inertia=True))
    summary = build_experiment(cfg).loop.run(tmp_path, cfg.resolved())
    assert summary["converged"] and summary["best_J"] < 1e-6
    J = [j for j, p in zip(summary["J"], summary["purposes"]) if p == "learning"]
    assert all(b < a for a, b in zip(J, J[1:]))


def test_probe_trials_are_stored_marked_and_counted_apart(tmp_path) -> None:
    """max_iterations counts learning updates; every learning trial but the last is
    followed by its probe; the summary's iterations and best trial are learning trials'."""
    cfg = parse_config(data(CIRCLE, tolerance=1e-12, max_iterations=3))
    summary = build_experiment(cfg).loop.run(tmp_path, cfg.resolved())
    assert summary["stop_reason"] == "max_iterations" and summary["iterations"] == 3
    purposes = ["learning", "probe"] * 3 + ["learning"]
    assert summary["purposes"] == purposes
    assert summary["learning_trials"] == 4 and summary["probe_trials"] == 3
    run = load_run(tmp_path)
    assert [t.purpose for t in run.trials] == purposes
    assert purposes[summary["best_trial"]] == "learning"
    learning_J = [t.J for t in run.trials if t.purpose == "learning"]
    assert summary["best_J"] == min(learning_J)


def test_baseline_mean_plays_the_mean_and_the_perturbed_mean(tmp_path) -> None:
    cfg = parse_config(data(CIRCLE, {"law": "model_free_gradient", "baseline": "mean"},
                            tolerance=1e-12, max_iterations=2))
    build_experiment(cfg).loop.run(tmp_path, cfg.resolved())
    trials = load_run(tmp_path).trials
    assert [t.purpose for t in trials] == ["learning", "probe", "probe"] * 2 + ["learning"]
    mean = trials[3].u_ff.mean(axis=0)
    np.testing.assert_array_equal(trials[4].u_ff, np.broadcast_to(mean, trials[4].u_ff.shape))
    reversed_error = trials[3].e[1:, :2][::-1] * 400.0  # probe_scale auto: Kp
    np.testing.assert_allclose(trials[5].u_ff - trials[4].u_ff, reversed_error, atol=1e-12)


class Interrupted(Exception):
    pass


@pytest.mark.parametrize("baseline,stop_after,last", [
    ("trial", 1, "learning"), ("trial", 3, "learning"), ("mean", 2, "probe"),
    ("mean", 5, "probe")])
def test_a_run_interrupted_among_its_probes_resumes_to_the_same_trials(
        tmp_path, baseline, stop_after, last) -> None:
    """Stopped before trial `stop_after`, a probe (after its learning trial, or with
    baseline mean between the two probes), a resumed run plays the same probes and updates
    as a run that was never stopped (the step's normalization, measured on the first
    probes of the run, is read back from the folder when they are already there)."""
    cfg = parse_config(data(CIRCLE, {"law": "model_free_gradient", "baseline": baseline},
                            tolerance=1e-12, max_iterations=3))
    whole = tmp_path / "whole"
    build_experiment(cfg).loop.run(whole, cfg.resolved())

    ex = build_experiment(cfg)
    play = ex.runner.run

    def stopping(index, u_ff, phase="tracking"):
        if index == stop_after:
            raise Interrupted
        return play(index, u_ff, phase)

    ex.loop.source = type("Stopping", (), {"run": staticmethod(stopping)})()
    part = tmp_path / "part"
    with pytest.raises(Interrupted):
        ex.loop.run(part, cfg.resolved())
    stopped = load_run(part, readable_only=True).summary
    assert len(stopped["J"]) == stop_after and stopped["purposes"][-1] == last
    assert stopped["stop_reason"] == "interrupted"
    build_experiment(cfg).loop.run(part, cfg.resolved(), resume=True)
    a, b = load_run(whole), load_run(part)
    assert a.summary == b.summary
    for x, y in zip(a.trials, b.trials):
        assert x.purpose == y.purpose
        np.testing.assert_array_equal(x.u_ff, y.u_ff)


@pytest.mark.parametrize("field,value,message", [
    ("step", -0.5, r"learning\.updates\[0\]\.step"),
    ("step", 2.5, r"learning\.updates\[0\]\.step"),
    ("probe_scale", 0.0, r"learning\.updates\[0\]\.probe_scale"),
    ("baseline", "median", r"learning\.updates\[0\]\.baseline"),
])
def test_bad_settings_are_one_clear_error_naming_the_field(field, value, message) -> None:
    with pytest.raises(ConfigError, match=message) as info:
        parse_config(data(CIRCLE, {"law": "model_free_gradient", field: value}))
    assert "Traceback" not in str(info.value)


def test_a_probe_scale_per_joint_must_have_one_value_per_joint() -> None:
    cfg = parse_config(data(CIRCLE, {"law": "model_free_gradient", "probe_scale": [1.0] * 3}))
    with pytest.raises(ConfigError, match=r"probe_scale'.*expected 2 values"):
        build_experiment(cfg)


def test_a_task_space_output_is_refused_with_the_reason() -> None:
    cfg = load_config(ROOT / "configs" / "ur5_task_circle.yaml")
    updates = [{"law": "model_free_gradient", "probe_scale": 1.0}]
    cfg = cfg.replace(update={"learning": cfg.learning.replace(update={
        "updates": parse_config(data(CIRCLE, updates[0])).learning.updates})})
    with pytest.raises(ConfigError, match="joint-space output"):
        build_experiment(cfg)


def test_auto_probe_scale_without_joint_pd_feedback_asks_for_a_value() -> None:
    d = data(CIRCLE)
    d["feedback"] = {"type": "velocity_damping", "Kv": [10.0, 10.0]}
    with pytest.raises(ConfigError, match="give probe_scale"):
        build_experiment(parse_config(d))


@pytest.mark.slow
def test_the_shipped_ur5_config_converges_on_the_mujoco_robot_as_shipped(tmp_path) -> None:
    """configs/model_free/ur5_mujoco_wrong_model.yaml (MuJoCo, learner inertias 0.5 x):
    J < 1e-6 as shipped (measured: after 1 update, 3 trials with the probe; about 1 s)."""
    cfg = load_config(ROOT / "configs" / "model_free" / "ur5_mujoco_wrong_model.yaml")
    summary = build_experiment(cfg).loop.run(tmp_path, cfg.resolved())
    assert summary["converged"] and summary["best_J"] < 1e-6
    assert summary["probe_trials"] >= 1


def test_a_session_with_every_trial_in_hand_learns_the_runs_next_update(tmp_path) -> None:
    """As `ilc-pin step` does, a fresh loop given every trial so far (next_trial(trials))
    shows the earlier learning trials and probes to the update first, so the step it
    takes is the run's (normalised by the run's first probe, not the latest)."""
    cfg = parse_config(data(CIRCLE, tolerance=1e-12, max_iterations=3))
    build_experiment(cfg).loop.run(tmp_path, cfg.resolved())
    trials = load_run(tmp_path).trials
    loop = build_experiment(cfg).loop
    assert loop.next_trial(trials[:5])[2] == "probe"
    phase, u_ff, purpose = loop.next_trial(trials[:6])
    assert purpose == "learning" and phase == "tracking"
    np.testing.assert_array_equal(u_ff, trials[6].u_ff)
