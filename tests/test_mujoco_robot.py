"""The MuJoCo stand-in robot (examples/mujoco_robot.py) and the MuJoCo robot configs:
the program's logs read back as the trial it played, and both configs learn with
norm-optimal ILC within 5 trials on a MuJoCo robot the learner does not know exactly."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ilc_pin.config.sections import load_config
from ilc_pin.experiment import build_experiment
from ilc_pin.io.measured import read_measured
from ilc_pin.session.session import Session

pytest.importorskip("mujoco")

ROOT = Path(__file__).resolve().parent.parent
ROBOT = ROOT / "examples" / "mujoco_robot.py"
UR5 = ROOT / "configs" / "robot" / "ur5_mujoco_position.yaml"
PANDA = ROOT / "configs" / "robot" / "panda_mujoco_torque.yaml"
#: The program's options that make the robot of configs/robot/ur5_mujoco_position.yaml.
UR5_ROBOT = ["--robot", "ur5", "--gravity-compensation", "--gain-scale", "0.8",
             "--armature", "0.1", "--frictionloss", "0.5"]


def play(command: Path, measured: Path, *options: str) -> str:
    """Run the robot program's main() in this process (the guide's session test runs it as a
    program); returns what it printed."""
    import contextlib
    import importlib.util
    import io

    spec = importlib.util.spec_from_file_location("mujoco_robot", ROBOT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    out = io.StringIO()
    with contextlib.redirect_stdout(out):
        assert module.main([str(command), str(measured), *options]) == 0
    return out.getvalue()


@pytest.fixture(scope="module")
def ur5_command(tmp_path_factory) -> Path:
    """The first command (zero offset) of a UR5 session on the position channel."""
    folder = tmp_path_factory.mktemp("session")
    Session(UR5, folder).step()
    return folder / "command.npz"


@pytest.mark.slow
def test_the_robot_program_logs_at_1khz_with_jitter_and_a_lead_in(ur5_command, tmp_path) -> None:
    out = play(ur5_command, tmp_path / "trial.csv", *UR5_ROBOT, "--seed", "3")
    assert "played 2000 samples in MuJoCo at 1000 Hz" in out
    names = build_experiment(load_config(UR5)).robot.joint_names
    log = read_measured(tmp_path / "trial.csv", names)
    dt = np.diff(log.t)
    # jittered stamps: independent N(0, sigma = 1e-4 s) on each (clipped at 4 sigma), so a
    # step between two has std sqrt(2) sigma; over the ~2400 steps the sample std is within
    # about 1.5 % of it (10 % is over 6 of those); the median step is the period, to its
    # standard error 1.25 sqrt(2) sigma / sqrt(2400) = 3.6e-6 s (2e-5 is over 5 of those)
    assert abs(np.median(dt) - 1e-3) < 2e-5
    assert dt.std() == pytest.approx(np.sqrt(2) * 1e-4, rel=0.1)
    assert log.command_t0 == pytest.approx(0.3) and log.v is not None
    lead = log.t < log.command_t0
    q0 = np.array([0.0, -1.571, 1.571, -1.571, -1.571, 0.0])
    assert lead.sum() > 250 and np.abs(log.q[lead] - q0).max() < 1e-3  # holds the start pose


@pytest.mark.slow
def test_a_logged_trial_is_the_trial_the_mujoco_plant_plays_in_process(ur5_command,
                                                                       tmp_path) -> None:
    # Without noise and jitter, the program's log, aligned by `ilc-pin step`, is the trial
    # of `plant.type: mujoco` with the same robot: the same MuJoCo model plays the same
    # command, logged at the trial's own 1 kHz grid, so what differs is the CSV's 10
    # significant digits: half a unit of the 10th digit, 5e-10 rad for |q| < 10 rad (plus
    # the resampling's arithmetic, 1e-12). Measured 5.0e-10 rad; J to 1.7e-9 relative.
    play(ur5_command, tmp_path / "trial.csv", *UR5_ROBOT, "--noise", "0", "--jitter", "0")
    session = Session(UR5, ur5_command.parent)
    result = session.step(tmp_path / "trial.csv")
    in_process = build_experiment(load_config(UR5)).runner.run(0, np.zeros((2000, 6)))
    assert result.trial is not None
    assert np.abs(in_process.q).max() < 10.0
    gap = np.abs(result.trial.q - in_process.q).max()
    assert gap <= 5e-10 + 1e-12
    # the triangle inequality of the L2 norm that defines J
    assert abs(np.sqrt(result.trial.J) - np.sqrt(in_process.J)) <= np.sqrt(6) * gap


@pytest.mark.slow
@pytest.mark.parametrize("name", ["trial.mcap", "trial.bag", "trial"])
def test_the_robot_program_writes_ros_bags_that_read_back_as_its_csv(ur5_command, tmp_path,
                                                                     name) -> None:
    pytest.importorskip("rosbags")
    play(ur5_command, tmp_path / "trial.csv", *UR5_ROBOT, "--seed", "5")
    play(ur5_command, tmp_path / name, *UR5_ROBOT, "--seed", "5")
    names = build_experiment(load_config(UR5)).robot.joint_names
    csv = read_measured(tmp_path / "trial.csv", names)
    bag_path = tmp_path / ("trial" if name != "trial.bag" else name)
    bag = read_measured(bag_path, names)
    np.testing.assert_allclose(bag.t - bag.t[0], csv.t - csv.t[0], atol=2e-9)
    np.testing.assert_allclose(bag.q, csv.q, rtol=1e-9, atol=1e-9)


def test_the_mujoco_robot_configs_are_the_robots_the_issue_describes() -> None:
    ur5 = build_experiment(load_config(UR5))
    cfg = load_config(UR5)
    assert cfg.channel.type == "position" and cfg.plant.type == "mujoco"
    np.testing.assert_allclose(np.array(cfg.plant.servo.Kp), 0.8 * np.array(cfg.channel.servo.Kp))
    np.testing.assert_allclose(np.array(cfg.plant.servo.Kv), 0.8 * np.array(cfg.channel.servo.Kv))
    model = ur5.runner.sim.arm.model
    np.testing.assert_allclose(model.dof_armature, 0.1)
    np.testing.assert_allclose(model.dof_frictionloss, 0.5)
    assert model.ngravcomp > 0 and model.opt.gravity[2] < 0  # the servo compensates g(q)
    panda = build_experiment(load_config(PANDA))
    assert load_config(PANDA).channel.robot_compensates == ["gravity"]
    model = panda.runner.sim.arm.model
    assert model.nv == 7 and model.ngravcomp > 0 and (model.dof_frictionloss > 0).all()


@pytest.mark.slow
@pytest.mark.parametrize("path", [UR5, PANDA], ids=["ur5_position", "panda_torque"])
def test_norm_optimal_learns_the_mujoco_robot_within_5_trials(path, tmp_path) -> None:
    cfg = load_config(path)
    cfg = cfg.replace(update={"stop": cfg.stop.replace(update={"max_iterations": 5})})
    summary = build_experiment(cfg).loop.run(tmp_path / "run", cfg.resolved())
    # measured (benchmarks/mujoco_study.py): J < 1e-6 after 1 update (UR5), 3 (Panda)
    assert summary["stop_reason"] == "converged" and summary["J"][-1] < 1e-6


def guide_session() -> list[list[str]]:
    """The commands of the guide's session with the stand-in robot (docs/guide/mujoco.md),
    as argument lists."""
    import shlex

    text = (ROOT / "docs" / "guide" / "mujoco.md").read_text()
    block = text[text.index("A full session with it"):]
    block = block[block.index("```bash") + 7:]
    block = block[:block.index("```")].replace("\\\n", " ")
    commands = []
    for line in block.strip().splitlines():
        argv = shlex.split(line, comments=True)
        if argv[0] == "ilc-pin":
            argv = [sys.executable, "-m", "ilc_pin"] + argv[1:]
        elif argv[0] == "python":
            argv[0] = sys.executable
        commands.append(argv)
    return commands


@pytest.mark.slow
def test_the_guide_session_with_the_stand_in_robot_works_as_typed(tmp_path) -> None:
    import json
    import os

    for name in ("configs", "examples"):
        (tmp_path / name).symlink_to(ROOT / name)
    commands = guide_session()
    assert len(commands) == 5 and "--resume" in commands[3]
    env = os.environ | {"PYTHONPATH": str(ROOT)}
    for argv in commands:
        done = subprocess.run(argv, cwd=tmp_path, capture_output=True, text=True, env=env,
                              timeout=600)
        assert done.returncode == 0, (argv, done.stdout, done.stderr)
    summary = json.loads((tmp_path / "sessions" / "ur5_mujoco" / "summary.json").read_text())
    assert summary["stop_reason"] == "converged" and summary["J"][-1] < 1e-6
    assert (tmp_path / "sessions" / "ur5_mujoco" / "plots" / "J.png").is_file()
