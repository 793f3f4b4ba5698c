"""Steps with measured trials: the trial recorded through the shared learner, the same file
refused twice, crash safety, the start-state check, stopping and --force-next, bad input
leaving the session unchanged, and the session folder read as a run folder."""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from ilc_pin.session import session as session_module
from ilc_pin.cli import main
from ilc_pin.config.sections import parse_config
from ilc_pin.errors import IlcError
from ilc_pin.io.logwriters import write_log
from ilc_pin.store.results import load_run
from ilc_pin.session.session import Session
from robot_loop import Robot

pytestmark = pytest.mark.slow  # each test plays and records trials (seconds each)

ROBOT_CONFIGS = Path(__file__).resolve().parent.parent / "configs" / "robot"


def snapshot(directory: Path) -> dict[str, bytes]:
    return {str(p.relative_to(directory)): p.read_bytes()
            for p in sorted(directory.rglob("*")) if p.is_file() and p.name != ".lock"}


@pytest.fixture
def short(tmp_path):
    """A 0.5 s UR5 position-channel config file, its data and a robot that plays it."""
    data = yaml.safe_load((ROBOT_CONFIGS / "ur5_position_circle.yaml").read_text())
    data["time"] = {"dt": 0.001, "T": 0.5}
    path = tmp_path / "ur5.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path, data, Robot(data)


def started(tmp_path: Path, short) -> Path:
    cfg, _, _ = short
    directory = tmp_path / "s"
    assert main(["step", str(cfg), "--session", str(directory)]) == 0
    return directory


def logged(tmp_path: Path, robot: Robot, directory: Path, name: str, **options) -> Path:
    _, log = robot.play(directory / "command.npz", **options)
    return write_log(tmp_path / name, log)


def test_a_measured_trial_is_the_same_record_as_a_simulated_one(tmp_path, short, capsys):
    """The session's trial: q, v the log on the grid, u_ff the command written, u_fb the
    servo model on the measured states, e and J as `run` computes them."""
    cfg, data, robot = short
    directory = started(tmp_path, short)
    true, log = robot.play(directory / "command.npz", noise_std=0.0, delay_samples=0,
                           jitter=0.0, rate_hz=1000.0)
    path = write_log(tmp_path / "t0.npz", log)
    assert main(["step", str(cfg), "--session", str(directory), "--measured", str(path)]) == 0
    run = load_run(directory)
    trial = run.trials[0]
    assert np.abs(trial.q - true.q).max() < 1e-6  # a clean 1 kHz log reproduces the motion
    assert np.array_equal(trial.u_ff, np.zeros_like(trial.u_ff))
    ex = Session(cfg, directory).experiment
    e = ex.runner.r - np.hstack([trial.q, trial.v])
    K = ex.learner.feedback.linear()[0]
    assert np.allclose(trial.u_fb, e[:-1] @ K.T)
    assert np.allclose(trial.e, e) and abs(trial.J - true.J) < 1e-3 * true.J
    assert run.summary["J"] == [trial.J] and run.summary["stop_reason"] == "running"
    with np.load(directory / "command.npz") as z:
        assert int(z["iteration"]) == 1 and np.abs(z["command"] - z["q_ref"][:-1]).max() > 0


def test_the_same_measured_file_is_refused_twice(tmp_path, short, capsys):
    cfg, _, robot = short
    directory = started(tmp_path, short)
    path = logged(tmp_path, robot, directory, "t0.csv")
    args = ["step", str(cfg), "--session", str(directory), "--measured", str(path)]
    assert main(args) == 0
    before = snapshot(directory)
    copy = tmp_path / "renamed.csv"
    copy.write_bytes(path.read_bytes())
    capsys.readouterr()
    for again in (path, copy):
        assert main(args[:-1] + [str(again)]) == 2
        err = capsys.readouterr().err
        assert "already recorded as trial 0" in err and "t0.csv" in err
    assert snapshot(directory) == before


@pytest.mark.parametrize("when", ["before_commit", "while_moving"])
def test_an_interrupted_step_leaves_the_session_before_or_after_it(tmp_path, short, monkeypatch,
                                                                   when):
    """Interrupted before its commit point, the step is discarded; after it, the next
    open finishes it. Either way the session is whole."""
    cfg, _, robot = short
    directory = started(tmp_path, short)
    path = logged(tmp_path, robot, directory, "t0.csv")
    before = snapshot(directory)
    clean = tmp_path / "clean"
    clean.mkdir()
    import shutil
    shutil.copytree(directory, clean / "s")
    assert main(["step", str(cfg), "--session", str(clean / "s"), "--measured", str(path)]) == 0
    after = snapshot(clean / "s")

    real_replace = session_module.os.replace
    calls = {"n": 0}

    def crash(*args):
        raise KeyboardInterrupt

    def crash_later(src, dst):  # the second move after the commit point
        if (directory / ".pending" / "manifest.json").exists():
            calls["n"] += 1
            if calls["n"] == 2:
                raise KeyboardInterrupt
        real_replace(src, dst)

    if when == "before_commit":
        monkeypatch.setattr(session_module._Transaction, "commit", crash)
    else:
        monkeypatch.setattr(session_module.os, "replace", crash_later)
    with pytest.raises(KeyboardInterrupt):
        Session(cfg, directory).step(path)
    monkeypatch.undo()
    assert (directory / ".pending").exists()
    session_module.recover(directory)
    assert not (directory / ".pending").exists()
    now = snapshot(directory)
    expected = before if when == "before_commit" else after
    assert sorted(now) == sorted(expected)
    assert [k for k in now if now[k] != expected[k]] == []
    load_run(directory)  # readable either way
    if when == "before_commit":  # the trial can be given again, and is counted once
        assert main(["step", str(cfg), "--session", str(directory), "--measured",
                     str(path)]) == 0
        assert snapshot(directory) == after


def test_the_start_state_is_checked(tmp_path, short, capsys):
    """A trial that starts 0.02 rad from q0 (tolerance 0.01): a warning; with
    safety.start_strict a refusal (exit 3) that records nothing."""
    cfg, data, robot = short
    directory = started(tmp_path, short)
    _, log = robot.play(directory / "command.npz")
    off = dataclasses.replace(log, q=log.q + np.array([0.0, 0.02, 0.0, 0.0, 0.0, 0.0]))
    path = write_log(tmp_path / "off.csv", off)
    strict = dict(data, safety=dict(data["safety"], start_strict=True))
    strict_cfg = tmp_path / "strict.yaml"
    strict_cfg.write_text(yaml.safe_dump(strict, sort_keys=False))
    strict_dir = tmp_path / "strict"
    assert main(["step", str(strict_cfg), "--session", str(strict_dir)]) == 0
    before = snapshot(strict_dir)
    capsys.readouterr()
    assert main(["step", str(strict_cfg), "--session", str(strict_dir), "--measured",
                 str(path)]) == 3
    out = capsys.readouterr().out
    assert "REFUSED, nothing recorded" in out and "shoulder_lift_joint" in out
    assert re.search(r"starts 0\.0[12]\d* rad from q0", out), out
    assert snapshot(strict_dir) == before
    # without start_strict: recorded with a warning; the update, chasing an error at t = 0
    # that no input can remove, breaks the gate's limits, so --clip keeps a safe part
    assert main(["step", str(cfg), "--session", str(directory), "--measured", str(path),
                 "--clip"]) == 0
    out = capsys.readouterr().out
    assert "safety: clipped" in out
    assert re.search(r"warning: the measured trial starts 0\.0[12]\d* rad from q0", out), out
    state = json.loads((directory / "session.json").read_text())
    assert abs(state["trials"][0]["start_error"]["rad"] - 0.02) < 1e-3


def test_after_convergence_no_command_unless_forced(tmp_path, capsys):
    """tolerance reached: no command, command.npz gone, another trial is refused;
    --force-next writes the next command."""
    data = yaml.safe_load((ROBOT_CONFIGS / "ur5_position_circle.yaml").read_text())
    data["time"] = {"dt": 0.001, "T": 0.5}
    data["stop"] = {"tolerance": 1.0, "max_iterations": 30}  # trial 0 already converges
    cfg = tmp_path / "loose.yaml"
    cfg.write_text(yaml.safe_dump(data, sort_keys=False))
    robot = Robot(data)
    directory = tmp_path / "s"
    assert main(["step", str(cfg), "--session", str(directory)]) == 0
    path = logged(tmp_path, robot, directory, "t0.csv")
    capsys.readouterr()
    assert main(["step", str(cfg), "--session", str(directory), "--measured", str(path)]) == 0
    out = capsys.readouterr().out
    assert "stop rule: converged: no new command written (--force-next writes one)" in out
    assert not (directory / "command.npz").exists()
    assert json.loads((directory / "summary.json").read_text())["stop_reason"] == "converged"
    other = tmp_path / "t1.csv"
    other.write_text(path.read_text() + "\n")
    assert main(["step", str(cfg), "--session", str(directory), "--measured", str(other)]) == 2
    assert "stopped (converged)" in capsys.readouterr().err
    assert main(["step", str(cfg), "--session", str(directory), "--force-next"]) == 0
    out = capsys.readouterr().out
    assert "command for trial 1 (forced)" in out and (directory / "command.npz").is_file()


@pytest.mark.parametrize("problem, message", [
    ("missing_joint", "elbow_joint"),
    ("short", "shorter"),
    ("not_started", "holds no session yet"),
])
def test_bad_measured_input_leaves_the_session_unchanged(tmp_path, short, capsys, problem,
                                                         message):
    cfg, _, robot = short
    directory = tmp_path / "s"
    if problem == "not_started":
        directory.mkdir()
        path = tmp_path / "t.csv"
        path.write_text("t,q_x\n0,0\n")
    else:
        directory = started(tmp_path, short)
        _, log = robot.play(directory / "command.npz")
        if problem == "missing_joint":
            path = tmp_path / "t.csv"
            write_log(path, log)
            lines = path.read_text().splitlines()
            start = next(i for i, line in enumerate(lines) if line.startswith("t,"))
            header = lines[start].split(",")
            keep = [i for i, h in enumerate(header) if h != "q_elbow_joint"]
            path.write_text("\n".join(lines[:start] + [",".join(
                line.split(",")[i] for i in keep) for line in lines[start:]]) + "\n")
        else:
            cut = dataclasses.replace(log, t=log.t[:200], q=log.q[:200])
            path = write_log(tmp_path / "t.csv", cut)
    before = snapshot(directory)
    capsys.readouterr()
    assert main(["step", str(cfg), "--session", str(directory), "--measured", str(path)]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err, err
    assert snapshot(directory) == before


def test_a_session_folder_is_read_as_a_run_folder(tmp_path, short, capsys):
    cfg, _, robot = short
    directory = started(tmp_path, short)
    for i in range(2):
        path = logged(tmp_path, robot, directory, f"t{i}.npz")
        assert main(["step", str(cfg), "--session", str(directory), "--measured",
                     str(path)]) == 0
    run = load_run(directory)
    assert len(run.trials) == 2 and run.config == parse_config(
        yaml.safe_load(cfg.read_text()), cfg.parent).resolved()
    assert main(["plot", str(directory), "--out", str(tmp_path / "fig")]) == 0
    assert any((tmp_path / "fig").iterdir())
    assert main(["compare", str(directory), str(directory), "--out", str(tmp_path)]) == 0
    assert (tmp_path / "compare_J.png").is_file()
    assert main(["export-html", str(directory), "--out", str(tmp_path / "replay.html")]) == 0
    assert (tmp_path / "replay.html").stat().st_size > 1e5


def test_the_python_api_takes_a_measured_log_object(tmp_path, short):
    cfg, _, robot = short
    s = Session(cfg, tmp_path / "s")
    first = s.step()
    assert first.command is not None and first.verdict.ok
    _, log = robot.play(tmp_path / "s" / "command.npz")
    res = s.step(log)
    assert res.trial is not None and res.trial.index == 0 and res.command is not None
    assert res.alignment["method"] == "command_stamps"
    with pytest.raises(IlcError, match="--seed starts a session"):
        s.step(log, seed=tmp_path)


def test_step_refuses_a_log_beyond_its_size_budget_and_max_log_mb_raises_it(tmp_path, short,
                                                                            capsys):
    cfg, _, robot = short
    directory = started(tmp_path, short)
    path = logged(tmp_path, robot, directory, "t0.csv")
    budget = 0.5 * path.stat().st_size / 1e6
    before = snapshot(directory)
    capsys.readouterr()
    args = ["step", str(cfg), "--session", str(directory), "--measured", str(path)]
    assert main(args + ["--max-log-mb", f"{budget}"]) == 2
    err = capsys.readouterr().err
    assert "more than the size budget" in err and "--max-log-mb" in err, err
    assert snapshot(directory) == before
    assert main(args + ["--max-log-mb", f"{4 * budget}"]) == 0


@pytest.mark.timeout(120)
def test_step_on_a_fifo_exits_2_at_once_and_changes_nothing(tmp_path, short):
    import os
    import subprocess
    import sys

    cfg, _, _ = short
    directory = started(tmp_path, short)
    fifo = tmp_path / "trial.csv"
    os.mkfifo(fifo)
    before = snapshot(directory)
    proc = subprocess.run([sys.executable, "-m", "ilc_pin", "step", str(cfg), "--session",
                           str(directory), "--measured", str(fifo)],
                          capture_output=True, text=True, timeout=100)
    assert proc.returncode == 2 and "is a FIFO (named pipe)" in proc.stderr, proc.stderr
    assert snapshot(directory) == before


def test_the_help_of_max_log_mb_states_the_default_budget(capsys):
    from ilc_pin.io.measured import MAX_LOG_MB

    with pytest.raises(SystemExit):
        main(["step", "--help"])
    help_text = " ".join(capsys.readouterr().out.split())
    assert f"default {MAX_LOG_MB:g} MB" in help_text


def test_a_constrained_law_learns_in_a_session_within_its_bounds(tmp_path, short):
    """Constrained norm-optimal ILC in `step`: the session learns the next command from a
    measured trial, and the safety gate passes it without clipping."""
    cfg, data, robot = short
    data = json.loads(json.dumps(data))
    data["learning"]["updates"][0]["constraints"] = {"effort": "urdf", "effort_factor": 0.5,
                                                     "position_margin": 0.05}
    cfg.write_text(yaml.safe_dump(data, sort_keys=False))
    directory = started(tmp_path, short)
    path = logged(tmp_path, robot, directory, "t0.npz", noise_std=0.0, delay_samples=0,
                  jitter=0.0, rate_hz=1000.0)
    assert main(["step", str(cfg), "--session", str(directory), "--measured", str(path)]) == 0
    state = json.loads((directory / "session.json").read_text())
    verdict = state["commands"][-1]["safety"]
    assert verdict["ok"] and verdict["clipped"] == [] and verdict["violations"] == []
    with np.load(directory / "command.npz") as z:
        assert int(z["iteration"]) == 1


LAG = 0.004  # [s] the logger's lag behind the arm in issue 22's case


def lagging_session(tmp_path: Path, capsys, measurement: dict, steps: int = 5
                    ) -> tuple[list[float], list[float], list[str], Path]:
    """Issue 22's case: the Panda torque config on a robot the learner does not know, a
    logger 4 ms behind the arm, stamps on the trial's own clock after a 0.3 s lead-in, no
    command stamps. Returns the tool's J, the arm's true J, each step's output, the folder."""
    data = yaml.safe_load((ROBOT_CONFIGS / "panda_torque_circle.yaml").read_text())
    data["measurement"] = measurement
    tmp_path.mkdir(parents=True, exist_ok=True)
    cfg = tmp_path / "panda.yaml"
    cfg.write_text(yaml.safe_dump(data, sort_keys=False))
    robot = Robot(data)
    directory = tmp_path / "s"
    assert main(["step", str(cfg), "--session", str(directory)]) == 0
    tool, arm, outs = [], [], []
    for i in range(steps):
        true, log = robot.play(directory / "command.npz", delay_samples=4, lead_in=0.3, t0=-0.3)
        path = write_log(tmp_path / f"t{i}.npz", dataclasses.replace(log, command_t0=None))
        capsys.readouterr()
        assert main(["step", str(cfg), "--session", str(directory), "--measured",
                     str(path)]) == 0
        outs.append(capsys.readouterr().out)
        arm.append(true.J)
        if not (directory / "command.npz").exists():
            break
    tool = json.loads((directory / "summary.json").read_text())["J"]
    return tool, arm, outs, directory


def test_with_the_loggers_latency_given_the_tools_J_is_the_arms_J(tmp_path, capsys):
    """start 0 (the stamps are the trial's clock) and latency 4 ms: every trial's J agrees
    with the simulated arm's own J within a factor 2 (measured 1.00, 1.01, 1.79: the log's
    1e-4 rad noise adds about 6e-8 rad^2 at convergence), and nothing is marked."""
    tool, arm, outs, directory = lagging_session(tmp_path, capsys,
                                                 {"start": 0.0, "latency": LAG})
    assert "stop rule: converged: no new command written" in outs[-1]
    assert arm[-1] < 1e-6 and len(tool) == len(arm)
    for j_tool, j_arm in zip(tool, arm):
        assert 0.5 < j_tool / j_arm < 2.0, (tool, arm)
    summary = json.loads((directory / "summary.json").read_text())
    assert summary["J_relative_to"] == ["stamps"] * len(tool)
    assert not any("relative to a start found from the motion" in out for out in outs)
    state = json.loads((directory / "session.json").read_text())
    assert all(e["alignment"]["latency"] == LAG for e in state["trials"])


def test_without_stamps_every_J_is_marked_and_the_way_out_is_said_once(tmp_path, capsys):
    """start: auto on a log without command stamps: the start is found from the motion;
    every J printed and stored says so, "converged" too, and the note on how to give
    command stamps or a latency comes once, at the first trial."""
    tool, _, outs, directory = lagging_session(tmp_path, capsys, {})
    mark = "relative to a start found from the motion"
    for i, out in enumerate(outs):
        assert re.search(rf"trial {i} \(t{i}\.npz\): J = \S+ rad\^2 \({mark}\); best J = "
                         rf"\S+ \({mark}\)", out), out
        assert ("note: J is relative to a start found from the motion" in out) == (i == 0)
    assert "measurement.latency" in outs[0] and "command_t0" in outs[0]
    assert f"stop rule: converged (on J {mark}): no new command written" in outs[-1]
    summary = json.loads((directory / "summary.json").read_text())
    assert summary["J_relative_to"] == ["motion"] * len(tool) and summary["converged"]
    state = json.loads((directory / "session.json").read_text())
    assert [e["J_relative_to"] for e in state["trials"]] == ["motion"] * len(tool)
    assert all(e["alignment"]["method"] == "cross_correlation" for e in state["trials"])


def test_a_delay_found_without_a_given_latency_is_said_once_and_latency_0_silences_it(
        tmp_path, capsys):
    """start 0 from the stamps but no latency: J is not marked (it is read at the stamps),
    the note that a logger's lag would stay in J comes once; `latency: 0` says the logger
    has none, and no note comes."""
    _, _, outs, _ = lagging_session(tmp_path / "a", capsys, {"start": 0.0}, steps=2)
    for i, out in enumerate(outs):
        assert "relative to a start found from the motion" not in out
        assert ("note: the log lags the command by" in out) == (i == 0), out
    assert "measurement.latency" in outs[0]
    _, _, outs, _ = lagging_session(tmp_path / "b", capsys, {"start": 0.0, "latency": 0.0},
                                    steps=1)
    assert "note:" not in outs[0]


def J_figure_text(directory: Path) -> tuple[str, list[str]]:
    """The y label and legend entries of the J figure `ilc-pin plot` draws for a folder."""
    import matplotlib

    matplotlib.use("Agg")
    from ilc_pin.plots.figures import figures_for

    fig = figures_for(load_run(directory))["J"]()
    return fig.axes[0].get_ylabel(), [t.get_text() for t in fig.legends[0].get_texts()]


def test_without_stamps_each_trial_file_each_plot_of_J_and_compare_carry_the_mark(
        tmp_path, capsys):
    """start: auto on a log without command stamps: every trial file stores
    J_relative_to = "motion", the J figure's axis label and legend say J is relative to a
    start found from the motion, and so does `ilc-pin compare`, on the figure and in its
    printout; with the stamps (start 0, latency given) none of them does."""
    from ilc_pin.store.results import list_trials, read_trial

    mark = "relative to a start found from the motion"
    _, _, _, marked = lagging_session(tmp_path / "a", capsys, {}, steps=2)
    _, _, _, stamped = lagging_session(tmp_path / "b", capsys, {"start": 0.0, "latency": LAG},
                                       steps=2)
    for directory, want in ((marked, "motion"), (stamped, "stamps")):
        files = list_trials(directory)
        assert len(files) == 2
        for path in files:
            with np.load(path) as z:
                assert str(z["J_relative_to"]) == want
            assert read_trial(path).J_relative_to == want
    label, legend = J_figure_text(marked)
    assert mark in label and any(mark in text for text in legend), (label, legend)
    label, legend = J_figure_text(stamped)
    assert mark not in label and not any(mark in text for text in legend), (label, legend)
    capsys.readouterr()
    assert main(["compare", str(marked), str(stamped), "--out", str(tmp_path / "fig")]) == 0
    out = capsys.readouterr().out
    lines = [line for line in out.splitlines() if mark in line]
    assert lines == [f"panda_torque_circle ({marked}): J {mark}"], out
    from ilc_pin.plots.figures import draw_compare
    from ilc_pin.plots.series import cost_series

    fig = draw_compare([cost_series(load_run(d)) for d in (marked, stamped)], "")
    texts = [t.get_text() for t in fig.legends[0].get_texts()]
    assert [mark in t for t in texts[:2]] == [True, False], texts
    assert mark in fig.axes[0].get_ylabel()


def test_a_model_free_session_asks_for_its_probe_and_says_so(tmp_path, short, capsys):
    """Model-free ILC in `step`: after the learning trial the session writes the probe's
    command (purpose "probe" in command.npz and session.json, said in the output); the
    probe's recorded trial is stored marked, and the next command is the learning update,
    whose trial is better than the first. The safety gate checked the probe's command."""
    cfg, data, robot = short
    data = json.loads(json.dumps(data))
    data["learning"]["updates"] = [{"law": "model_free_gradient"}]
    cfg.write_text(yaml.safe_dump(data, sort_keys=False))
    directory = started(tmp_path, short)
    clean = {"noise_std": 0.0, "delay_samples": 0, "jitter": 0.0, "rate_hz": 1000.0}
    purposes = []
    for i in range(3):
        with np.load(directory / "command.npz") as z:
            assert int(z["iteration"]) == i
            purposes.append(str(z["purpose"]))
        path = logged(tmp_path, robot, directory, f"t{i}.npz", **clean)
        capsys.readouterr()
        assert main(["step", str(cfg), "--session", str(directory), "--measured", str(path)]) == 0
        out = capsys.readouterr().out
        if i == 0:
            assert "command for trial 1 (a probe trial of model-free ILC" in out
        if i == 1:
            assert "trial 1 (probe)" in out
    assert purposes == ["learning", "probe", "learning"]
    state = json.loads((directory / "session.json").read_text())
    assert [c.get("purpose") for c in state["commands"][1:]] == ["probe", "learning", "probe"]
    assert all(c["safety"]["ok"] for c in state["commands"])
    run = load_run(directory)
    assert [t.purpose for t in run.trials] == ["learning", "probe", "learning"]
    assert run.trials[2].J < 0.1 * run.trials[0].J
    summary = json.loads((directory / "summary.json").read_text())
    assert summary["iterations"] == 1 and summary["probe_trials"] == 1


def test_the_safety_gate_refuses_a_probe_command_beyond_max_delta(tmp_path, short, capsys):
    """A probe is sent to the robot like any command: one that changes the learned signal
    by more than safety.max_delta is refused (exit 3) and nothing is written."""
    cfg, data, robot = short
    data = json.loads(json.dumps(data))
    data["learning"]["updates"] = [{"law": "model_free_gradient"}]
    data["safety"] = {"max_delta": 1e-5}
    cfg.write_text(yaml.safe_dump(data, sort_keys=False))
    directory = started(tmp_path, short)
    path = logged(tmp_path, robot, directory, "t0.npz", noise_std=0.0, delay_samples=0,
                  jitter=0.0, rate_hz=1000.0)
    before = snapshot(directory)
    capsys.readouterr()
    assert main(["step", str(cfg), "--session", str(directory), "--measured", str(path)]) == 3
    assert "change limit" in capsys.readouterr().out
    assert snapshot(directory) == before
