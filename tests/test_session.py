"""The learning session of `ilc-pin step`: the first command, its files, the safety gate,
seeding from a simulated run, and a session folder used with another config."""

from __future__ import annotations

import copy
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from ilc_pin.config.sections import parse_config
from ilc_pin.experiment import build_experiment
from ilc_pin.store.results import load_run
from ilc_pin.session.session import Session

pytestmark = pytest.mark.slow  # every test runs the CLI (a few seconds each)

ROOT = Path(__file__).resolve().parent.parent
ROBOT_CONFIGS = ROOT / "configs" / "robot"
KEYS = {"t", "command", "joint_names", "q0", "v0", "channel", "iteration", "q_ref", "v_ref",
        "purpose",
        "Kp", "Kv"}


def cli(*args):
    return subprocess.run([sys.executable, "-m", "ilc_pin", *map(str, args)],
                          capture_output=True, text=True, timeout=300)


def config_file(tmp_path: Path, name: str, filename: str | None = None, **changes) -> Path:
    data = yaml.safe_load((ROBOT_CONFIGS / f"{name}.yaml").read_text())
    for key, value in changes.items():
        data[key] = copy.deepcopy(value)
    path = tmp_path / (filename or f"{name}.yaml")
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def snapshot(directory: Path) -> dict[str, bytes]:
    return {str(p.relative_to(directory)): p.read_bytes()
            for p in sorted(directory.rglob("*")) if p.is_file() and p.name != ".lock"}


@pytest.mark.parametrize("name", ["ur5_position_circle", "panda_torque_circle"])
def test_first_command_files(tmp_path, name):
    cfg = ROBOT_CONFIGS / f"{name}.yaml"
    session = tmp_path / "s"
    out = cli("step", cfg, "--session", session, "--rate", 500)
    assert out.returncode == 0, out.stderr
    assert "command for trial 0 (zero)" in out.stdout and "safety: ok" in out.stdout
    ex = build_experiment(parse_config(yaml.safe_load(cfg.read_text())))
    N, nv = ex.config.time.N, ex.robot.nv
    with np.load(session / "command.npz") as z:
        assert set(z.files) == KEYS
        assert z["t"].shape == (N,) and z["command"].shape == (N, nv)
        assert z["q_ref"].shape == z["v_ref"].shape == (N + 1, nv)
        assert z["Kp"].shape == z["Kv"].shape == (nv, nv)
        assert list(z["joint_names"]) == ex.robot.joint_names
        assert str(z["channel"]) == ex.config.channel.type and int(z["iteration"]) == 0
        assert np.allclose(z["q0"], ex.runner.q0) and np.all(z["v0"] == 0)
        if ex.config.channel.type == "position":  # q_ref + a zero offset; the servo gains
            assert np.array_equal(z["command"], z["q_ref"][:-1])
            assert np.allclose(np.diag(z["Kp"]), ex.config.channel.servo.Kp)
        else:  # a zero torque; the PD of the torque callback
            assert not z["command"].any()
            assert np.allclose(np.diag(z["Kp"]), ex.config.feedback.Kp)
        command, t = z["command"], z["t"]
    lines = (session / "command.csv").read_text().splitlines()
    assert lines[0] == "t," + ",".join(ex.robot.joint_names) and len(lines) == N + 1
    rows = np.loadtxt(session / "command.csv", delimiter=",", skiprows=1)
    assert np.allclose(rows[:, 0], t) and np.allclose(rows[:, 1:], command, atol=1e-9)
    fast = np.loadtxt(session / "command_500hz.csv", delimiter=",", skiprows=1)
    assert len(fast) == 1000 and np.allclose(np.diff(fast[:, 0]), 0.002)
    assert np.allclose(fast[:, 1:], command[::2], atol=1e-9)
    assert (session / "commands" / "command_0000.npz").is_file()
    state = json.loads((session / "session.json").read_text())
    assert state["pending"] == 0 and state["commands"][0]["safety"]["ok"]
    run = load_run(session)  # the run-folder format: plot, view, compare read it
    assert run.config == ex.config.resolved() and run.trials == []


def test_a_session_of_another_config_is_refused_unchanged(tmp_path):
    cfg = config_file(tmp_path, "ur5_position_circle")
    session = tmp_path / "s"
    assert cli("step", cfg, "--session", session).returncode == 0
    before = snapshot(session)
    other = config_file(tmp_path, "ur5_position_circle", "other.yaml",
                        stop={"tolerance": 1e-5, "max_iterations": 30})
    out = cli("step", other, "--session", session)
    assert out.returncode == 2
    assert "session of another config" in out.stderr and "stop" in out.stderr
    assert "Traceback" not in out.stderr
    assert snapshot(session) == before


def test_a_session_written_before_a_config_key_existed_goes_on(tmp_path):
    import hashlib

    cfg = config_file(tmp_path, "ur5_position_circle")
    session = tmp_path / "s"
    assert cli("step", cfg, "--session", session).returncode == 0
    # as an earlier version wrote it: config.yaml without measurement.latency (added since),
    # its hash recorded as that version recorded it
    stored = yaml.safe_load((session / "config.yaml").read_text())
    assert "latency" in stored["measurement"]
    del stored["measurement"]["latency"]
    text = yaml.safe_dump(stored, sort_keys=False).encode()
    (session / "config.yaml").write_bytes(text)
    state = json.loads((session / "session.json").read_text())
    state["config_sha256"] = hashlib.sha256(text).hexdigest()
    (session / "session.json").write_text(json.dumps(state))
    out = cli("step", cfg, "--session", session)
    assert out.returncode == 0, out.stderr
    assert "the command for trial 0 is pending" in out.stdout


def test_a_run_folder_is_not_a_session(tmp_path):
    cfg = config_file(tmp_path, "ur5_position_circle", time={"dt": 0.001, "T": 0.2},
                      stop={"max_iterations": 0})
    run = tmp_path / "run"
    assert cli("run", cfg, "--out", run, "--quiet").returncode == 0
    before = snapshot(run)
    out = cli("step", cfg, "--session", run)
    assert out.returncode == 2 and "not a session" in out.stderr
    assert snapshot(run) == before


def test_seed_starts_from_the_best_feedforward_of_a_simulated_run(tmp_path):
    cfg = config_file(tmp_path, "panda_torque_circle", time={"dt": 0.001, "T": 0.5},
                      stop={"tolerance": 1e-9, "max_iterations": 2})
    run = tmp_path / "run"
    assert cli("run", cfg, "--out", run, "--quiet").returncode == 0
    sim = load_run(run)
    best = sim.trials[sim.summary["best_trial"]]
    out = cli("step", cfg, "--session", tmp_path / "s", "--seed", run)
    assert out.returncode == 0, out.stderr
    assert f"seeded from {run}" in out.stdout
    with np.load(tmp_path / "s" / "command.npz") as z:
        assert np.array_equal(z["command"], best.u_ff)


def test_seed_from_a_run_with_gravity_in_the_plant_subtracts_gravity(tmp_path):
    """A run whose plant had gravity learned the full torque; the robot adds gravity
    itself, so the command is that torque minus the model's gravity along q_ref."""
    import pinocchio as pin

    short = {"dt": 0.001, "T": 0.5}
    with_gravity = config_file(tmp_path, "panda_torque_circle", "full.yaml", time=short,
                               channel={"type": "torque"}, stop={"max_iterations": 1})
    run = tmp_path / "run"
    assert cli("run", with_gravity, "--out", run, "--quiet").returncode == 0
    cfg = config_file(tmp_path, "panda_torque_circle", time=short)
    session = Session(cfg, tmp_path / "s")
    u = session.seed_u_ff(run)
    sim = load_run(run)
    best = sim.trials[sim.summary["best_trial"]].u_ff
    model = session.experiment.robot.model
    data = model.createData()
    g = np.array([pin.computeGeneralizedGravity(model, data, q)
                  for q in session.measured.q_ref[:-1]])
    assert np.abs(g).max() > 10
    assert np.allclose(u, best - g)


def test_a_command_beyond_the_effort_limit_is_refused_with_exit_3(tmp_path):
    """The predicted trial of the first command exceeds an effort limit: exit 3, nothing
    written; --clip scales it down and says so."""
    cfg = yaml.safe_load((ROBOT_CONFIGS / "panda_torque_circle.yaml").read_text())
    N = int(round(cfg["time"]["T"] / cfg["time"]["dt"]))
    u0 = np.zeros((N, 7))
    u0[:, 0] = 100.0  # beyond joint 1's 87 N m from the first sample
    np.save(tmp_path / "u0.npy", u0)
    path = config_file(tmp_path, "panda_torque_circle",
                       learning=cfg["learning"] | {"initial_u_ff": "u0.npy"})
    session = tmp_path / "s"
    out = cli("step", path, "--session", session)
    assert out.returncode == 3, out.stdout + out.stderr
    assert "REFUSED" in out.stdout and "effort limit: joint panda_joint1" in out.stdout
    assert "limit 87" in out.stdout and "sample" in out.stdout
    assert not session.exists() or not any(p.name != ".lock" for p in session.iterdir())
    out = cli("step", path, "--session", session, "--clip")
    assert out.returncode == 0, out.stdout + out.stderr
    assert "safety: clipped" in out.stdout and "update scaled by" in out.stdout
    with np.load(session / "command.npz") as z:
        assert 0 < z["command"][:, 0].max() <= 87.0


def test_a_command_beyond_a_position_limit_is_refused_with_exit_3(tmp_path):
    """safety.q_max below the reference's reach: even the zero offset's predicted trial
    breaks it, so --clip cannot help either."""
    data = yaml.safe_load((ROBOT_CONFIGS / "ur5_position_circle.yaml").read_text())
    q_max = [6.28, -1.571 + 0.3, 3.14, 6.28, 6.28, 6.28]
    path = config_file(tmp_path, "ur5_position_circle",
                       safety=data["safety"] | {"q_max": q_max})
    for extra in ((), ("--clip",)):
        out = cli("step", path, "--session", tmp_path / "s", *extra)
        assert out.returncode == 3, out.stdout + out.stderr
        assert "position limit: joint shoulder_lift_joint" in out.stdout
        assert not (tmp_path / "s" / "command.npz").exists()


def test_a_rate_limit_refuses_a_jump_and_clip_limits_it(tmp_path):
    cfg = yaml.safe_load((ROBOT_CONFIGS / "panda_torque_circle.yaml").read_text())
    N = int(round(cfg["time"]["T"] / cfg["time"]["dt"]))
    u0 = np.zeros((N, 7))
    u0[N // 2:, 6] = 1.0  # a 1 N m step on joint 7: 1000 N m/s at 1 kHz
    np.save(tmp_path / "u0.npy", u0)
    path = config_file(tmp_path, "panda_torque_circle",
                       learning=cfg["learning"] | {"initial_u_ff": "u0.npy"},
                       safety={"rate_limit": 100.0})
    out = cli("step", path, "--session", tmp_path / "s")
    assert out.returncode == 3, out.stdout + out.stderr
    assert f"rate limit: joint panda_joint7 at sample {N // 2 - 1}" in out.stdout
    assert "1000 N m/s, limit 100 N m/s" in out.stdout
    out = cli("step", path, "--session", tmp_path / "s", "--clip")
    assert out.returncode == 0, out.stdout + out.stderr
    assert "rate of joint panda_joint7 limited to 100 N m/s at 10 samples" in out.stdout
    with np.load(tmp_path / "s" / "command.npz") as z:
        assert np.abs(np.diff(z["command"], axis=0)).max() <= 0.1 + 1e-12
        assert np.isclose(z["command"][-1, 6], 1.0)


def test_a_task_space_config_cannot_start_a_session(tmp_path):
    out = cli("step", ROOT / "configs" / "ur5_task_circle.yaml", "--session", tmp_path / "s")
    assert out.returncode == 2 and "joint-space output" in out.stderr
    assert not (tmp_path / "s" / "session.json").exists()


def test_step_set_is_recorded_and_a_step_with_other_set_values_is_refused(tmp_path, capsys):
    """`step --set` like `run --set`: the value used and recorded in config.yaml's
    `overrides`; a later step without it or with another value is refused, unchanged."""
    from ilc_pin.cli import main

    cfg = config_file(tmp_path, "ur5_position_circle", time={"dt": 0.001, "T": 0.2})
    session = tmp_path / "s"
    sets = ["--set", "stop.tolerance=2.5e-7", "--set", "safety.max_delta=0.05"]
    assert main(["step", str(cfg), "--session", str(session), *sets]) == 0
    stored = yaml.safe_load((session / "config.yaml").read_text())
    assert stored["overrides"] == ["stop.tolerance=2.5e-7", "safety.max_delta=0.05"]
    assert stored["stop"]["tolerance"] == 2.5e-7 and stored["safety"]["max_delta"] == 0.05
    before = snapshot(session)
    capsys.readouterr()
    assert main(["step", str(cfg), "--session", str(session), *sets]) == 0
    assert "the command for trial 0 is pending" in capsys.readouterr().out
    for other in ([], sets[:2], ["--set", "stop.tolerance=1e-6", *sets[2:]]):
        assert main(["step", str(cfg), "--session", str(session), *other]) == 2
        err = capsys.readouterr().err
        assert "session of another config" in err and "it was started with --set " \
            "stop.tolerance=2.5e-7 safety.max_delta=0.05" in err, err
        assert "Traceback" not in err
    assert main(["step", str(cfg), "--session", str(session), "--set", "stop.tolerence=1"]) == 2
    assert "tolerence" in capsys.readouterr().err
    assert snapshot(session) == before


def test_a_seeded_session_predicts_its_frozen_model_from_the_seeded_command(tmp_path):
    """`linearize: prediction` after --seed: the frozen linearization is the learner's
    model linearized along its prediction of the seeded command (what the robot plays),
    not of learning.initial_u_ff (zero); the same when the session is opened again."""
    from ilc_pin.experiment import MODEL_UPDATES
    from ilc_pin.learning.linearization import Linearizer
    from ilc_pin.learning.norm_optimal import NormOptimal, predicted_trial

    cfg = config_file(tmp_path, "panda_torque_circle", time={"dt": 0.001, "T": 0.5},
                      stop={"tolerance": 1e-9, "max_iterations": 2})
    run = tmp_path / "run"
    assert cli("run", cfg, "--out", run, "--quiet").returncode == 0
    session = Session(cfg, tmp_path / "s")
    assert session.step(seed=run).command is not None
    with np.load(tmp_path / "s" / "command.npz") as z:
        seeded = np.array(z["command"], float)  # torque channel: the learned torque itself
    assert np.abs(seeded).max() > 1.0

    def frozen_along(u_ff0):
        ex = session.experiment
        update = ex.loop.phases[0].updates[0]
        exact = NormOptimal(ex.learner, update.Q, update.R, update.S, update.solver)
        trial = predicted_trial(ex.learner, ex.runner, u_ff0, ex.config.stop.state_limit,
                                exact, MODEL_UPDATES)
        return Linearizer(ex.learner)(trial)

    want, zero = frozen_along(seeded), frozen_along(np.zeros_like(seeded))
    assert np.abs(want.A - zero.A).max() > 1e-6  # the seed moves the linearization
    for s in (session, Session(cfg, tmp_path / "s")):
        got = s.experiment.loop.phases[0].updates[0].frozen
        assert np.allclose(got.A, want.A, rtol=0, atol=1e-12)
        assert np.allclose(got.B, want.B, rtol=0, atol=1e-12)
