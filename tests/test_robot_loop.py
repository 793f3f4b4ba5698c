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
from ilc_pin.io.logwriters import write_log
from robot_loop import Robot

ROBOT_CONFIGS = Path(__file__).resolve().parent.parent / "configs" / "robot"
LAW_2B = {  # the gains each config's comment gives for law 2.b
    "ur5_position_circle": {"law": 2, "operator": "b", "Lp": 0.5, "Lv": 0.01},
    "panda_torque_circle": {"law": 2, "operator": "b",
                            "Lp": [53.0, 155.0, 98.0, 96.0, 4.3, 5.4, 0.67],
                            "Lv": [13.3, 38.8, 24.6, 23.9, 1.1, 1.35, 0.17]},
}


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
    # the robot itself tracks better too, down to what the log's 2 ms delay (left in the
    # data, measurement.compensate_delay: false) hides: about (2 ms x 1 rad/s)^2
    assert true_J[-1] < 0.1 * true_J[0] and true_J[-1] < 1e-5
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
    assert true_J[-1] < 0.1 * true_J[0] and true_J[-1] < 1e-5
