"""Non-ideal conditions: the learner sees measured signals only, noise and disturbances are
reproducible per trial index, and bad settings are config errors naming the field."""

from __future__ import annotations

import dataclasses

import shutil

import numpy as np
import pytest

from noilc_helpers import NOILC, PAPER, config, config_data
from ilc_pin.errors import ConfigError
from ilc_pin.experiment import build_experiment
from ilc_pin.store.results import load_run

N, NV = 100, 2


def experiment(conditions=None, **changes):
    data = config_data(PAPER / "ex1b_law2b.yaml")
    if conditions is not None:
        data["conditions"] = conditions
    data.update(changes)
    return build_experiment(config(data))


def trial(exp, index=0, u_ff=None):
    return exp.runner.run(index, np.zeros((N, NV)) if u_ff is None else u_ff)


NOISE = {"seed": 3, "noise": {"q_std": 1e-4, "v_std": [1e-3, 2e-3]}}


def test_zero_conditions_give_the_ideal_trial_and_store_the_true_state() -> None:
    exp = experiment()
    exp.runner = dataclasses.replace(exp.runner, use_fast=False)  # the same (Python) loop
    ideal = trial(exp)
    zero = trial(experiment({"noise": {}, "initial_error": {}, "disturbance": {}}))
    for name in ("q", "v", "u", "u_fb", "e"):
        np.testing.assert_array_equal(getattr(zero, name), getattr(ideal, name))
    np.testing.assert_array_equal(zero.extra["q_true"], ideal.q)
    assert "q_true" not in ideal.extra


def test_the_learner_sees_measured_signals_and_the_true_state_is_kept() -> None:
    exp = experiment(NOISE)
    tr = trial(exp)
    q_noise, v_noise = tr.q - tr.extra["q_true"], tr.v - tr.extra["v_true"]
    assert 0.5e-4 < q_noise.std() < 2e-4
    assert np.all(v_noise.std(axis=0) > [0.5e-3, 1.5e-3])
    np.testing.assert_allclose(tr.y, np.hstack([tr.q, tr.v]), atol=1e-15)  # y from measured
    np.testing.assert_allclose(tr.e, tr.r - tr.y, atol=1e-15)
    np.testing.assert_allclose(tr.u_fb, tr.e[:-1] @ exp.feedback.K.T, atol=1e-12)  # PD on e


def test_noise_depends_only_on_seed_and_trial_index() -> None:
    exp = experiment(NOISE)
    a3, a1, b3 = trial(exp, 3), trial(exp, 1), trial(exp, 3)
    np.testing.assert_array_equal(a3.q, b3.q)
    assert not np.array_equal(a3.q, a1.q)
    other_seed = trial(experiment(dict(NOISE, seed=4)), 3)
    assert not np.array_equal(a3.q, other_seed.q)


def test_initial_state_error_offsets_the_plant_every_trial_and_draws_are_per_trial() -> None:
    exp = experiment({"initial_error": {"q": [0.01, -0.02], "v": [0.0, 0.1]}})
    tr = trial(exp)
    np.testing.assert_allclose(tr.extra["q_true"][0], exp.runner.q0 + [0.01, -0.02])
    np.testing.assert_allclose(tr.extra["v_true"][0], exp.runner.v0 + [0.0, 0.1])
    random = experiment({"initial_error": {"q_std": 0.01}})
    q0 = [trial(random, i).extra["q_true"][0] for i in (0, 1, 0)]
    assert not np.allclose(q0[0], q0[1]) and np.array_equal(q0[0], q0[2])


def test_a_repeating_disturbance_acts_like_the_same_extra_torque_in_every_trial() -> None:
    d = {"repeating": {"constant": [1.0, -2.0], "amplitude": [3.0, 0.0], "frequency_hz": 2.0}}
    exp = experiment({"disturbance": d})
    t = exp.runner.t[:-1]
    torque = np.c_[1.0 + 3.0 * np.sin(4 * np.pi * t), np.full(N, -2.0)]
    with_d = trial(exp, 5)
    as_u_ff = trial(experiment(), 0, torque)  # no saturation: the plant sees u + d either way
    np.testing.assert_allclose(with_d.extra["q_true"], as_u_ff.q, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(with_d.u_ff, np.zeros((N, NV)))  # the learner never sees d
    np.testing.assert_array_equal(trial(exp, 6).q, with_d.q)


def test_a_non_repeating_disturbance_changes_from_trial_to_trial_reproducibly() -> None:
    exp = experiment({"disturbance": {"non_repeating": {"std": 2.0}}})
    a, b, a2 = trial(exp, 0), trial(exp, 1), trial(exp, 0)
    assert not np.allclose(a.q, b.q)
    np.testing.assert_array_equal(a.q, a2.q)


def test_resuming_a_noisy_mismatched_run_repeats_it_exactly(tmp_path) -> None:
    data = config_data(PAPER / "ex1b_law2b.yaml")
    data["plant"] = {"robot": {"source": "planar_2link", "gravity": [0.0, 0.0, 0.0],
                               "inertia": [{"link": "link1", "scale": 1.2}],
                               "payloads": [{"frame": "ee", "mass": 0.3}],
                               "damping": {"joint1": 1.5}}}
    data["conditions"] = {"seed": 1, "noise": {"q_std": 1e-4, "v_std": 1e-3},
                          "initial_error": {"q_std": 1e-3},
                          "disturbance": {"repeating": {"constant": [0.5, 0.0]},
                                          "non_repeating": {"std": 0.2}}}
    data["stop"] = {"max_iterations": 6}
    cfg = config(data)
    build_experiment(cfg).loop.run(tmp_path / "a", cfg.resolved())
    shutil.copytree(tmp_path / "a", tmp_path / "b")
    for i in (4, 5, 6):
        (tmp_path / "b" / "trials" / f"trial_{i:04d}.npz").unlink()
    build_experiment(cfg).loop.run(tmp_path / "b", cfg.resolved(), resume=True)
    a, b = load_run(tmp_path / "a").trials, load_run(tmp_path / "b").trials
    assert [t.J for t in a] == [t.J for t in b] and len(a) == 7
    np.testing.assert_array_equal(a[-1].extra["q_true"], b[-1].extra["q_true"])


def test_the_mismatch_config_has_a_heavier_plant_than_the_learner_model() -> None:
    exp = build_experiment(config(config_data(NOILC / "ex1b_noilc_mismatch.yaml"), NOILC))
    q = np.array([1.0, -1.0])
    np.testing.assert_allclose(exp.plant.robot.M(q), 1.2 * exp.robot.M(q), rtol=1e-12)


@pytest.mark.parametrize("conditions, message", [
    ({"noise": {"q_std": -1e-4}}, "'conditions.noise.q_std': Value error, must be >= 0"),
    ({"noise": {"v_std": [1e-3, -1e-3]}}, "'conditions.noise.v_std': Value error, must be >= 0"),
    ({"noise": {"q_std": [1e-4, 1e-4, 1e-4]}},
     "'conditions.noise.q_std': expected one number or 2 values"),
    ({"initial_error": {"q": [0.1]}}, "'conditions.initial_error.q': expected one number or 2"),
    ({"disturbance": {"non_repeating": {"std": -1.0}}},
     "'conditions.disturbance.non_repeating.std': Value error, must be >= 0"),
    ({"noise": {"qstd": 1e-4}}, "unknown key 'qstd' in 'conditions.noise'; did you mean 'q_std'"),
])
def test_bad_conditions_are_config_errors_naming_the_field(conditions, message) -> None:
    with pytest.raises(ConfigError) as err:
        experiment(conditions)
    assert message in str(err.value)


@pytest.mark.parametrize("robot, message", [
    ({"payloads": [{"frame": "tool", "mass": 1.0}]},
     "'plant.robot.payloads[0].frame': payload frame 'tool' not in robot 'planar_2link'; "
     "frames: universe"),
    ({"inertia": [{"link": "link1", "scale": 1.1}, {"link": "link9", "scale": 1.2}]},
     "'plant.robot.inertia[1].link': inertia override: link 'link9'"),
    ({"damping": {"joint7": 1.0}}, "'plant.robot.damping.joint7': damping: joint 'joint7'"),
])
def test_bad_plant_changes_are_config_errors_naming_the_field(robot, message) -> None:
    plant = {"robot": dict({"source": "planar_2link", "gravity": [0.0, 0.0, 0.0]}, **robot)}
    with pytest.raises(ConfigError) as err:
        experiment(plant=plant)
    assert message in str(err.value)
