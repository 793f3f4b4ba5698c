"""Gains from the model: auto PD gains, norm-optimal weights, plant sub-steps for stiff friction."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from ilc_pin.model import gains
from ilc_pin.config.sections import parse_config
from ilc_pin.errors import ConfigError
from ilc_pin.experiment import build_experiment
from ilc_pin.sim.plant import TorquePlant
from ilc_pin.model.robot import load_robot

ARMS = {"kinova": [0.3, 3.14, 3.14, -0.2, 3.14, 0.1], "xarm7": [0.0, 0.3, 0.0, 1.0, 0.0, 0.7, 0.0],
        "tiago_arm": [0.3, 0.3, -1.0, 1.5, 0.0, 0.5, 0.0], "ur10": [0.0, -1.2, 1.4, -1.2, -1.57, 0.0],
        "solo_leg": [0.3, -0.6]}


def config(robot: str, start: list[float], T: float = 0.5, **changes) -> dict:
    data = {
        "robot": {"source": robot}, "time": {"dt": 0.001, "T": T},
        "reference": {"type": "cosine", "amplitude": [0.2] * len(start), "omega": 2 * np.pi,
                      "start": start},
        "feedback": {"type": "pd", "Kp": "auto", "Kv": "auto"},
        "learning": {"updates": [{"law": "norm_optimal"}]}}
    data.update(changes)
    return data


@pytest.mark.parametrize("robot", sorted(ARMS))
def test_trial_zero_with_auto_gains_is_stable_and_tracks(robot: str) -> None:
    exp = build_experiment(parse_config(config(robot, ARMS[robot])))
    trial = exp.runner.run(0, np.zeros((500, exp.robot.nv)))
    assert not trial.diverged and trial.J < 0.05  # gravity sags the arm a little, no more


def test_fixed_gains_that_suit_one_arm_blow_up_another() -> None:
    # the failure the auto gains remove: Kp = 100 N m/rad on Kinova's light wrist
    exp = build_experiment(parse_config(config("kinova", ARMS["kinova"], feedback={
        "type": "pd", "Kp": 100.0, "Kv": 10.0})))
    assert exp.runner.run(0, np.zeros((500, 6))).diverged


def test_auto_pd_gains_are_the_mass_matrix_times_the_bandwidth() -> None:
    exp = build_experiment(parse_config(config("ur10", ARMS["ur10"],
                                               feedback={"type": "pd", "Kp": "auto", "Kv": "auto",
                                                         "bandwidth_hz": 4.0})))
    M, w = exp.robot.M(exp.runner.q0), 2 * np.pi * 4.0
    np.testing.assert_allclose(exp.feedback.K, np.hstack([w * w * M, 2 * w * M]), rtol=1e-12)


def test_the_default_bandwidth_is_far_below_nyquist() -> None:
    for dt in (0.0001, 0.001, 0.01, 0.05):
        w = gains.bandwidth(dt)
        assert w * dt <= 0.13 and w / (2 * np.pi) <= 10.0


def test_a_bandwidth_near_nyquist_is_refused_naming_the_field() -> None:
    data = config("ur10", ARMS["ur10"], feedback={"type": "pd", "Kp": "auto", "Kv": "auto",
                                                  "bandwidth_hz": 200.0})
    with pytest.raises(ConfigError, match="'feedback.bandwidth_hz': 200 Hz is not safely below "
                       "the Nyquist frequency 500 Hz"):
        build_experiment(parse_config(data))


def test_auto_weights_scale_with_the_arm_so_learning_rate_does_not_change() -> None:
    """Ten times the inertia: R scales by 1/100 (the static gain by 1/10) and Q stays."""
    base = config("solo_leg", ARMS["solo_leg"])
    heavy = config("solo_leg", ARMS["solo_leg"])
    heavy["robot"] = {"source": "solo_leg", "inertia": [
        {"link": link, "scale": 10.0} for link in ("FL_UPPER_LEG", "FL_LOWER_LEG", "FL_FOOT")]}
    a, b = (build_experiment(parse_config(d)).loop.phases[0].updates[0] for d in (base, heavy))
    np.testing.assert_allclose(a.Q, b.Q)
    np.testing.assert_allclose(b.R, a.R / 100.0, rtol=0.02)
    assert np.linalg.eigvalsh(a.R).min() > 0


def test_stiff_urdf_friction_gets_sub_steps_and_says_so(caplog) -> None:
    xarm = load_robot("xarm7")
    q = np.array(ARMS["xarm7"])
    n, stiff = gains.substeps(xarm, q, 0.001)
    assert stiff > 2.79 and n >= stiff  # one RK4 step per sample is unstable
    with caplog.at_level(logging.INFO, logger="ilc_pin.experiment"):
        exp = build_experiment(parse_config(config("xarm7", ARMS["xarm7"])))
    assert exp.plant.substeps == n and "sub-steps" in caplog.text
    assert gains.substeps(load_robot("panda"), load_robot("panda").neutral(), 0.001)[0] == 1


def test_sub_steps_are_stable_where_one_rk4_step_diverges_and_converge_in_the_step() -> None:
    xarm = load_robot("xarm7")
    q0, v0 = np.array(ARMS["xarm7"]), np.zeros(7)
    u = xarm.n(q0, v0)  # hold the arm against gravity
    n = gains.substeps(xarm, q0, 0.001)[0]

    def run(substeps: int, samples: int = 200) -> tuple[np.ndarray, np.ndarray]:
        plant, q, v = TorquePlant(xarm, 0.001, substeps), q0.copy(), v0 + 0.1
        for _ in range(samples):
            q, v = plant.step(q, v, u)
        return q, v

    assert not np.all(np.isfinite(run(1)[1])) or np.abs(run(1)[1]).max() > 1e3
    q_n, v_n = run(n)
    q_fine, v_fine = run(4 * n)
    np.testing.assert_allclose(q_n, q_fine, atol=1e-8)
    np.testing.assert_allclose(v_n, v_fine, atol=1e-6)


def test_a_diverged_trial_zero_of_a_plant_unstable_at_dt_says_so(tmp_path, capsys) -> None:
    import yaml

    from ilc_pin.cli import main

    data = config("xarm7", ARMS["xarm7"], plant={"substeps": 1})
    data["stop"] = {"max_iterations": 3}
    path = tmp_path / "xarm7.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["run", str(path), "--out", str(tmp_path / "run")]) == 0
    out = capsys.readouterr().out
    assert "diverged after 0 iterations" in out
    assert "the plant alone is unstable at dt" in out and "plant.substeps" in out
    assert "feedback is too stiff" not in out


def test_a_diverged_trial_zero_with_a_stable_plant_blames_the_feedback(tmp_path, capsys) -> None:
    import yaml

    from ilc_pin.cli import main

    data = config("kinova", ARMS["kinova"], feedback={"type": "pd", "Kp": 100.0, "Kv": 10.0})
    path = tmp_path / "kinova.yaml"
    path.write_text(yaml.safe_dump(data))
    assert main(["run", str(path), "--out", str(tmp_path / "run")]) == 0
    out = capsys.readouterr().out
    assert "feedback is too stiff" in out and "plant alone" not in out
