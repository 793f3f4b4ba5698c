"""The loop on a robot the learner does not know: per shipped robot config, a simulated
robot with inertia +20 %, joint friction and (position channel) servo gains 20 % off plays
each command the session writes; its trial is logged at 500 Hz with 0.1 ms jitter, a 0.3 s
lead-in, a delay of 2 samples and noise 1e-4 rad, written as a file, and given to
`ilc-pin step`. Norm-optimal ILC reaches J < 1e-6 rad^2 within 5 steps, law 2.b within 30."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from ilc_pin.cli import main
from ilc_pin.config.sections import load_config
from ilc_pin.experiment import build_experiment
from ilc_pin.io.logwriters import write_log
from ilc_pin.trial import tracking_cost
from robot_loop import LOG, Robot

ROBOT_CONFIGS = Path(__file__).resolve().parent.parent / "configs" / "robot"
LAW_2B = {  # the gains each config's comment gives for law 2.b
    "ur5_position_circle": {"law": 2, "operator": "b", "Lp": 0.5, "Lv": 0.01},
    "panda_torque_circle": {"law": 2, "operator": "b",
                            "Lp": [53.0, 155.0, 98.0, 96.0, 4.3, 5.4, 0.67],
                            "Lv": [13.3, 38.8, 24.6, 23.9, 1.1, 1.35, 0.17]},
}


def assert_the_true_J_is_the_measured_J_plus_the_logs_delay(name: str, J: float,
                                                            true_J: float) -> None:
    """The robot's own (true) J after learning, bounded from the measured J.

    The log shows the motion tau = delay_samples dT late (measurement.compensate_delay is
    false: the learner learns the motion as logged), with noise n (sigma_q [rad], and the
    time-stamp jitter sigma_t [s] times the speed). So y(t) = q(t - tau) + n and the true
    error is e_true(t) = e_meas(t + tau) + n(t + tau) + (r(t) - r(t + tau)); by the triangle
    inequality in L2,
        sqrt(J_true) <= sqrt(J_meas) + sqrt(J_noise) + sqrt(J_delay),
        sqrt(J_true) >= sqrt(J_delay) - sqrt(J_meas) - sqrt(J_noise),
    J_delay = J of r(t) - r(t + tau), J_noise = nv sigma_q^2 + sigma_t^2 mean ||r_dot||^2.
    The delay sets a floor: J_delay = 5.3e-6 rad^2 for both configs (2 ms x 1.15 rad/s
    RMS), above 1e-2 of trial 0's true J (1.1e-6 for the UR5), so "the robot's J falls
    a hundredfold" cannot hold with the delay left in; the lower bound checks that the
    floor is the delay and nothing else."""
    ex = build_experiment(load_config(ROBOT_CONFIGS / f"{name}.yaml"))
    t, nv, k = ex.runner.t, ex.robot.nv, LOG["delay_samples"]
    q_ref, v_ref = ex.runner.r[:, :nv], ex.runner.r[:, nv:2 * nv]
    later = np.vstack([q_ref[k:], np.repeat(q_ref[-1:], k, axis=0)])  # r(t + tau)
    shift = np.zeros_like(ex.runner.r)
    shift[:, :nv] = q_ref - later
    J_delay = tracking_cost(t, shift)
    speed2 = tracking_cost(t, np.hstack([v_ref, np.zeros_like(v_ref)]))
    J_noise = nv * LOG["noise_std"] ** 2 + LOG["jitter"] ** 2 * speed2
    high = np.sqrt(J) + np.sqrt(J_noise) + np.sqrt(J_delay)
    low = np.sqrt(J_delay) - np.sqrt(J) - np.sqrt(J_noise)
    assert low ** 2 <= true_J <= high ** 2, (J, true_J, J_delay, J_noise)


def learn_on_the_robot(tmp_path: Path, capsys, name: str, law: str, steps: int,
                       formats: tuple[str, ...]) -> tuple[list[float], list[float], str]:
    data = yaml.safe_load((ROBOT_CONFIGS / f"{name}.yaml").read_text())
    if law == "2b":
        data["learning"]["updates"] = [LAW_2B[name]]
    cfg = tmp_path / f"{name}.yaml"
    cfg.write_text(yaml.safe_dump(data, sort_keys=False))
    session = tmp_path / "session"
    robot = Robot(data)
    assert main(["step", str(cfg), "--session", str(session)]) == 0
    true_J, out = [], ""
    for i in range(steps):
        trial, log = robot.play(session / "command.npz")
        true_J.append(trial.J)
        path = write_log(tmp_path / f"trial{i}{formats[i % len(formats)]}", log)
        capsys.readouterr()
        assert main(["step", str(cfg), "--session", str(session), "--measured", str(path)]) == 0
        out = capsys.readouterr().out
        assert f"trial {i} ({path.name}): J = " in out and "safety: " in out
        if "stop rule: converged" in out:
            break
    summary = json.loads((session / "summary.json").read_text())
    return summary["J"], true_J, out


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ur5_position_circle", "panda_torque_circle"])
def test_norm_optimal_learns_on_the_robot_within_5_steps(tmp_path, capsys, name):
    J, true_J, out = learn_on_the_robot(tmp_path, capsys, name, "norm_optimal", 5,
                                        (".csv", ".npz", ".bag"))
    print(f"{name} norm_optimal: measured J {J}; the robot's true J {true_J}")
    assert J[-1] < 1e-6 and len(J) <= 5
    assert "stop rule: converged: no new command written" in out
    assert J[-1] < 1e-2 * J[0] and min(J) == J[-1]
    assert_the_true_J_is_the_measured_J_plus_the_logs_delay(name, J[-1], true_J[-1])
    session = tmp_path / "session"
    assert not (session / "command.npz").exists()  # nothing left to play
    state = json.loads((session / "session.json").read_text())
    assert state["pending"] is None and state["stop_reason"] == "converged"
    for entry in state["trials"]:
        a = entry["alignment"]
        if entry["measured"]["name"].endswith(".bag"):  # the bag's own time stamps
            assert a["method"] in ("command_stamps", "cross_correlation")
            assert abs(a["start"] - 0.3) < 2e-3
        else:
            assert a["method"] == "command_stamps" and abs(a["start"] - 0.3) < 1e-9
        assert len(entry["measured"]["sha256"]) == 64
        assert (session / entry["measured"]["copy"]).exists()


@pytest.mark.slow
@pytest.mark.parametrize("name", ["ur5_position_circle", "panda_torque_circle"])
def test_law_2b_learns_on_the_robot_within_30_steps(tmp_path, capsys, name):
    J, true_J, _ = learn_on_the_robot(tmp_path, capsys, name, "2b", 30, (".csv",))
    print(f"{name} law 2.b: measured J {J}; the robot's true J {true_J}")
    assert J[-1] < 1e-6 and len(J) <= 30
    rises = int(np.sum(np.diff(J) > 0))
    assert min(J) == J[-1] and rises <= len(J) // 5, J  # J falls overall
    assert_the_true_J_is_the_measured_J_plus_the_logs_delay(name, J[-1], true_J[-1])
