"""The Franka plant against a real FCI stack: `ilc-pin run` drives franky-sim (MuJoCo on the
FR3, gravity added by the robot) through libfranka (pylibfranka), in a loopback-only network
namespace; learning, a robot that dies mid-trial, resume, the start-state check and the
errors for a missing server or client library."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml
from conftest import read_line
from fci_sim import Namespace, Simulator  # tests/fci_sim.py

pytest.importorskip("pylibfranka")
pytest.importorskip("franky_sim")

ROOT = Path(__file__).resolve().parent.parent
TORQUE = ROOT / "configs" / "robot" / "fr3_torque_circle.yaml"
IMPEDANCE = ROOT / "configs" / "robot" / "fr3_impedance_circle.yaml"
#: Short trials: half the circle in 1 s (the simulator runs at 0.3-1x real time); the arm
#: ends away from q0, so every trial starts with a real move home.
SHORT = ["--set", "plant.franka.host=127.0.0.1", "--set", "plant.franka.realtime=ignore",
         "--set", "time.T=1.0"]


@pytest.fixture
def ns() -> Iterator[Namespace]:
    ns = Namespace()
    try:
        yield ns
    finally:
        ns.stop()


@pytest.fixture
def sim(ns: Namespace, tmp_path: Path) -> Iterator[Simulator]:
    s = Simulator(ns, tmp_path / "sim.log")
    try:
        yield s
    finally:
        s.stop()


def ilc_pin(ns: Namespace, *args: str) -> list[str]:
    return ns.argv([sys.executable, "-m", "ilc_pin", *args])


def run(ns: Namespace, *args: str, timeout: float = 300) -> subprocess.CompletedProcess:
    env = os.environ | {"PYTHONPATH": str(ROOT)}
    return subprocess.run(ilc_pin(ns, *args), check=False, capture_output=True, text=True,
                          timeout=timeout, env=env, cwd=ROOT)


def summary(out: Path) -> dict[str, Any]:
    return json.loads((out / "summary.json").read_text())


def trials(out: Path) -> list[Path]:
    return sorted((out / "trials").glob("*.npz")) if (out / "trials").is_dir() else []


@pytest.mark.slow
@pytest.mark.parametrize("config", [TORQUE, IMPEDANCE], ids=["torque", "joint_impedance"])
def test_norm_optimal_ilc_on_the_simulated_fr3_lowers_J_fifty_fold_in_two_updates(
        ns: Namespace, sim: Simulator, tmp_path: Path, config: Path) -> None:
    out = tmp_path / "run"
    r = run(ns, "run", str(config), "--out", str(out), *SHORT,
            "--set", "stop.max_iterations=2")
    assert r.returncode == 0, r.stderr
    s = summary(out)
    J = s["J"]
    assert len(J) == 3 and J[2] < J[0] / 50, J
    raw = np.load(out / "robot" / "trial_0002_states.npz")
    # every robot state the client was handed is recorded, the grid read from robot time
    # (1 ms per state); a busy machine makes the client late for a few states (0.05 % in
    # benchmarks/franka_study.py), never for more than max_missed_run in a row
    assert len(raw["time"]) >= 1001 - int(raw["missed"]) and int(raw["missed"]) <= 10
    assert int(raw["longest_gap"]) <= 5
    assert np.allclose(np.diff(raw["time"])[np.diff(raw["index"]) == 1], 1e-3, atol=1e-6)
    # tau_J includes the gravity the robot adds (at rest, joint 4 holds the forearm up)
    assert np.max(np.abs(raw["tau_J"][0] - raw["tau"][0])) > 2.0
    # the 1 kHz loop ran at the default realtime priority (these tests run as root)
    assert float(raw["priority"]) == 80.0


@pytest.mark.slow
def test_homing_through_franky_control_starts_every_trial_at_rest_at_q0_and_learns(
        ns: Namespace, sim: Simulator, tmp_path: Path) -> None:
    out = tmp_path / "run"
    r = run(ns, "run", str(TORQUE), "--out", str(out), *SHORT, "--set",
            "plant.franka.homing=franky", "--set", "stop.max_iterations=1")
    assert r.returncode == 0, r.stderr
    J = summary(out)["J"]
    assert len(J) == 2 and J[1] < J[0] / 50, J
    q0 = yaml.safe_load(TORQUE.read_text())["reference"]["start"]
    for i in range(2):
        raw = np.load(out / "robot" / f"trial_{i:04d}_states.npz")
        # franky's JointMotion ends with the arm lagging its path by up to 0.02 rad on
        # franky-sim; the wait at rest brings it within the start tolerance (1 mrad)
        assert np.max(np.abs(raw["q"][0] - q0)) <= 1e-3
        assert np.max(np.abs(raw["dq"][0])) <= 2e-2
        assert np.isnan(float(raw["home_robot_s"])) and float(raw["home_wall_s"]) > 0.2


def test_homing_through_franky_without_franky_control_names_the_extra(tmp_path: Path
                                                                       ) -> None:
    blocker = tmp_path / "block"
    blocker.mkdir()
    (blocker / "franky.py").write_text("raise ImportError('No module named franky')\n")
    env = os.environ | {"PYTHONPATH": f"{blocker}{os.pathsep}{ROOT}"}
    r = subprocess.run([sys.executable, "-m", "ilc_pin", "run", str(TORQUE), "--out",
                        str(tmp_path / "run"), "--set", "plant.franka.homing=franky"],
                       check=False, capture_output=True, text=True, env=env)
    assert r.returncode == 2, r.stderr
    assert "franky-control" in r.stderr and "ilc_pin[franka]" in r.stderr
    assert "Traceback" not in r.stderr and len(r.stderr.strip().splitlines()) == 1


@pytest.mark.slow
def test_a_simulator_killed_mid_trial_stops_the_run_as_robot_failed_and_resume_continues(
        ns: Namespace, tmp_path: Path) -> None:
    out = tmp_path / "run"
    env = os.environ | {"PYTHONPATH": str(ROOT)}
    sim = Simulator(ns, tmp_path / "sim1.log")
    proc = None
    try:
        proc = subprocess.Popen(ilc_pin(ns, "run", str(TORQUE), "--out", str(out), *SHORT,
                                        "--set", "stop.max_iterations=3"),
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                env=env, cwd=ROOT)
        deadline = time.monotonic() + 200
        while not (out / "commands" / "command_0001.npz").is_file():  # trial 1 is due
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()
            time.sleep(0.05)
        time.sleep(1.0)  # homing and into the trial
        sim.kill()
        _, stderr = proc.communicate(timeout=60)
        assert proc.returncode == 1, stderr
    finally:
        if proc is not None and proc.poll() is None:
            proc.kill()
            proc.wait()
        sim.stop()
    s = summary(out)
    assert s["stop_reason"] == "robot_failed"
    assert "libfranka" in s["stop_detail"] and "trial 1" in s["stop_detail"], s["stop_detail"]
    assert len(trials(out)) == 1
    sim = Simulator(ns, tmp_path / "sim2.log")
    try:
        r = run(ns, "run", str(TORQUE), "--out", str(out), *SHORT,
                "--set", "stop.max_iterations=3", "--resume")
    finally:
        sim.stop()
    assert r.returncode == 0, r.stderr
    s = summary(out)
    assert len(trials(out)) == 4 and s["stop_reason"] in ("max_iterations", "converged")
    assert s["J"][-1] < s["J"][0] / 50


@pytest.mark.slow
def test_auto_gains_from_the_learners_panda_model_give_a_stable_first_trial_on_the_fr3(
        ns: Namespace, sim: Simulator, tmp_path: Path) -> None:
    out = tmp_path / "run"
    r = run(ns, "run", str(TORQUE), "--out", str(out), *SHORT, "--set", "feedback.Kp=auto",
            "--set", "feedback.Kv=auto", "--set", "stop.max_iterations=0")
    assert r.returncode == 0, r.stderr
    s = summary(out)
    # stable and tracking: 1.1e-5 rad^2 measured; the hand-set gains of the config give
    # 1.5e-3 rad^2 on this trial, a diverging loop gives NaN or a stop as diverged
    assert s["stop_reason"] != "diverged" and s["J"][0] < 1e-4, s


@pytest.mark.slow
def test_a_trial_the_client_was_too_late_for_is_played_again(ns: Namespace, sim: Simulator,
                                                             tmp_path: Path) -> None:
    """The client stopped for 50 ms now and then (SIGSTOP, SIGCONT by its pid) misses robot
    states, as a descheduled process does: that attempt is kept aside and the trial played
    again once it misses no more than max_missed_run consecutive cycles."""
    import signal

    out = tmp_path / "run"
    env = os.environ | {"PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen(ilc_pin(ns, "run", str(TORQUE), "--out", str(out), *SHORT,
                                    "--set", "stop.max_iterations=0",
                                    "--set", "plant.franka.retries=20"),
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env, cwd=ROOT)
    rejected = out / "robot" / "trial_0000_attempt0_states.npz"
    try:
        deadline = time.monotonic() + 120
        while not rejected.exists() and proc.poll() is None and time.monotonic() < deadline:
            os.kill(proc.pid, signal.SIGSTOP)
            time.sleep(0.05)
            os.kill(proc.pid, signal.SIGCONT)
            time.sleep(0.3)
        _, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.kill(proc.pid, signal.SIGCONT)
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, stderr
    assert int(np.load(rejected)["longest_gap"]) > 5
    kept = np.load(out / "robot" / "trial_0000_states.npz")
    assert int(kept["longest_gap"]) <= 5
    assert "playing it again" in stderr
    assert summary(out)["iterations"] == 0 and np.isfinite(summary(out)["J"][0])


def test_an_arm_that_cannot_settle_within_the_start_tolerance_plays_no_trial(
        ns: Namespace, sim: Simulator, tmp_path: Path) -> None:
    out = tmp_path / "run"
    r = run(ns, "run", str(TORQUE), "--out", str(out), *SHORT,
            "--set", "plant.franka.start_tolerance=1e-7",
            "--set", "plant.franka.settle_time=0.3")
    assert r.returncode == 1
    s = summary(out)
    assert s["stop_reason"] == "robot_failed" and s["iterations"] == 0
    assert "did not come to rest at q0" in s["stop_detail"]
    assert "rad from q0 at joint" in s["stop_detail"]
    assert not (out / "robot" / "trial_0000_states.npz").exists()


def test_no_simulator_listening_is_reported_within_ten_seconds(
        ns: Namespace, tmp_path: Path) -> None:
    out = tmp_path / "run"
    start = time.monotonic()
    r = run(ns, "run", str(TORQUE), "--out", str(out), *SHORT, timeout=60)
    took = time.monotonic() - start
    assert r.returncode == 1 and "no FCI server at 127.0.0.1:1337" in r.stderr, r.stderr
    assert took < 10.0 + 5.0  # 10 s for the robot side, the rest is ilc-pin's start-up
    assert summary(out)["stop_reason"] == "robot_failed"


def test_a_server_that_accepts_but_never_answers_is_reported_within_ten_seconds(
        ns: Namespace, tmp_path: Path) -> None:
    server = subprocess.Popen(ns.argv([sys.executable, "-c", (
        "import socket, time\n"
        "s = socket.socket(); s.bind(('127.0.0.1', 1337)); s.listen(8)\n"
        "print('listening', flush=True)\n"
        "c = [s.accept() for _ in range(8)]\n")]), stdout=subprocess.PIPE, text=True)
    try:
        assert server.stdout is not None and read_line(server.stdout, 60).strip() == "listening"
        out = tmp_path / "run"
        # the compiled loops, built into the session's (fresh) cache now, not inside the
        # timed run: the time measured is the run's own wait for an answer
        from ilc_pin.sim import fast
        from ilc_pin.sim.fast import linearize as fast_linearize
        fast.available(), fast_linearize.available()
        start = time.monotonic()
        r = run(ns, "run", str(TORQUE), "--out", str(out), *SHORT, timeout=60)
        took = time.monotonic() - start
    finally:
        server.kill()
        server.wait()
    assert r.returncode == 1 and "handshake got no answer" in r.stderr, r.stderr
    assert took < 10.0 + 5.0


def test_realtime_enforce_on_a_kernel_without_realtime_says_how_to_run_a_simulator(
        ns: Namespace, sim: Simulator, tmp_path: Path) -> None:
    if Path("/sys/kernel/realtime").is_file():
        pytest.skip("this kernel is realtime: libfranka accepts enforce")
    out = tmp_path / "run"
    r = run(ns, "run", str(TORQUE), "--out", str(out), *SHORT[:2])
    assert r.returncode == 1
    detail = summary(out)["stop_detail"]
    assert "realtime" in detail and "plant.franka.realtime: ignore" in detail


def test_a_franka_config_without_the_client_library_names_the_extra(tmp_path: Path) -> None:
    blocker = tmp_path / "block"
    blocker.mkdir()
    (blocker / "pylibfranka.py").write_text("raise ImportError('No module named pylibfranka')\n")
    env = os.environ | {"PYTHONPATH": f"{blocker}{os.pathsep}{ROOT}"}
    r = subprocess.run([sys.executable, "-m", "ilc_pin", "run", str(TORQUE), "--out",
                        str(tmp_path / "run")], check=False, capture_output=True, text=True,
                       env=env)
    assert r.returncode == 2
    assert "ilc_pin[franka]" in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("change, says", [
    ({"time": {"dt": 0.002, "T": 1.0}}, "1 kHz"),
    ({"channel": {"type": "torque"}}, "robot_compensates: [gravity]"),
    ({"robot": {"source": "ur5"}}, "7 joints"),
    ({"plant": {"type": "franka", "franka": {
        "host": "127.0.0.1", "interface": "joint_impedance", "stiffness": [300.0] * 7,
        "damping": [40.0] * 7}}}, "the learner's closed-loop model is the impedance"),
])
def test_a_config_the_arm_cannot_play_is_refused_before_connecting(
        tmp_path: Path, change: dict[str, Any], says: str) -> None:
    data = yaml.safe_load(TORQUE.read_text()) | change
    if "robot" in change:
        data["reference"]["start"] = [0.0, -1.571, 1.571, -1.571, -1.571, 0.0]
        data["feedback"] = {"type": "pd", "Kp": 400.0, "Kv": 40.0}
        data["learning"]["updates"][0]["Q"] = 1.0
    path = tmp_path / "c.yaml"
    path.write_text(yaml.safe_dump(data))
    r = subprocess.run([sys.executable, "-m", "ilc_pin", "run", str(path), "--out",
                        str(tmp_path / "run")], check=False, capture_output=True, text=True,
                       env=os.environ | {"PYTHONPATH": str(ROOT)})
    assert r.returncode == 2 and says in r.stderr, r.stderr


@pytest.mark.parametrize("speed", [0.05, 0.2, 1.0])
def test_the_move_to_q0_stays_within_the_speed_factor_of_every_joint_limit(speed: float
                                                                          ) -> None:
    from ilc_pin.session.franka import A_MAX, V_MAX, quintic_time

    rng = np.random.default_rng(3)
    for _ in range(20):
        dq = rng.uniform(-2.0, 2.0, 7) * rng.integers(0, 2, 7)
        T = quintic_time(dq, speed)
        x = np.linspace(0.0, 1.0, 20001)
        v = np.outer(30 * x**2 * (1 - x) ** 2 / T, dq)  # the path the homing plays
        a = np.outer((60 * x - 180 * x**2 + 120 * x**3) / T**2, dq)
        assert np.all(np.abs(v).max(axis=0) <= speed * V_MAX * (1 + 1e-9))
        assert np.all(np.abs(a).max(axis=0) <= speed * A_MAX * (1 + 1e-6))
        # and not needlessly slow: one joint is at its velocity or acceleration limit
        assert T == 0.2 or np.any(np.isclose(np.abs(v).max(axis=0), speed * V_MAX, rtol=1e-3)
                                  | np.isclose(np.abs(a).max(axis=0), speed * A_MAX, rtol=1e-3))


def test_missed_and_extra_cycles_are_counted_from_the_robot_time_index() -> None:
    from ilc_pin.session.franka import cycles, longest_gap

    assert cycles(np.arange(11), 10) == (0, 0)
    assert cycles(np.array([0, 1, 3, 4, 5, 6, 7, 8, 9, 10]), 10) == (1, 0)
    assert cycles(np.array([0, 1, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10]), 10) == (0, 1)
    assert cycles(np.array([0, 2, 2, 5, 10]), 10) == (7, 1)
    assert longest_gap(np.arange(11), 10) == 0
    assert longest_gap(np.array([0, 1, 5, 6, 7, 8, 9, 10]), 10) == 3
    assert longest_gap(np.array([0, 1, 2, 3, 4, 5, 6, 7, 8]), 10) == 2  # the end
    assert longest_gap(np.array([3, 4, 5, 6, 7, 8, 9, 10]), 10) == 3  # the start


def _policy() -> tuple[int, int]:
    return os.sched_getscheduler(0), os.sched_getparam(0).sched_priority


def _cpu_latency() -> int:
    """The kernel's PM QoS CPU latency limit now [us] (2e9: no request held)."""
    import struct

    with open("/dev/cpu_dma_latency", "rb") as f:
        return struct.unpack("i", f.read(4))[0]


def test_the_1khz_loop_runs_under_sched_fifo_at_the_priority_and_drops_it_after() -> None:
    from ilc_pin.session.franka import realtime_priority

    before, idle = _policy(), _cpu_latency()
    assert before[0] != os.SCHED_FIFO and idle > 0
    with realtime_priority(80, enforce=True) as got:
        assert got == 80 and _policy() == (os.SCHED_FIFO, 80)
        assert _cpu_latency() == 0  # no CPU idles deeper than a 0 us wake-up meanwhile
    assert _policy() == before and _cpu_latency() == idle
    with realtime_priority(80, enforce=True, awake=False) as got:  # keep_cpus_awake: false
        assert got == 80 and _cpu_latency() == idle
    with pytest.raises(ZeroDivisionError), realtime_priority(35, enforce=False):
        assert _policy() == (os.SCHED_FIFO, 35)
        1 / 0  # an error in the loop (a reflex) must not leave the learner at realtime
    assert _policy() == before
    with realtime_priority(0, enforce=True) as got:
        assert got == 0 and _policy() == before


#: Calls realtime_priority in a process that may not use realtime scheduling.
REFUSED = """
import logging, os, sys
logging.basicConfig(level=logging.WARNING, format="%(message)s")
from ilc_pin.session.external import RobotFailed
from ilc_pin.session.franka import realtime_priority
try:
    with realtime_priority(80, enforce=sys.argv[1] == "enforce",
                           warn=sys.argv[1] != "ignore_again") as got:
        print("got", got, os.sched_getscheduler(0) == os.SCHED_FIFO)
except RobotFailed as exc:
    print("failed", exc)
"""


@pytest.mark.parametrize("realtime", ["enforce", "ignore", "ignore_again"])
def test_a_refused_realtime_priority_stops_an_enforcing_run_and_only_warns_otherwise(
        realtime: str) -> None:
    # without CAP_SYS_NICE and with an rtprio limit of 0 the kernel refuses SCHED_FIFO (the
    # same user, so that the child can read the repository wherever it is checked out)
    r = subprocess.run(["prlimit", "--rtprio=0:0", "setpriv", "--bounding-set=-sys_nice",
                        "--inh-caps=-sys_nice", sys.executable, "-c", REFUSED, realtime],
                       capture_output=True,
                       text=True, timeout=60, env=os.environ | {"PYTHONPATH": str(ROOT)},
                       cwd="/")
    assert r.returncode == 0, r.stderr
    if realtime == "enforce":
        assert r.stdout.startswith("failed cannot run the 1 kHz loop at realtime priority 80")
        assert "rtprio" in r.stdout and "plant.franka.priority: 0" in r.stdout
    else:
        assert r.stdout.strip() == "got 0 False"
        warned = "runs at normal priority: realtime priority 80 was refused" in r.stderr
        assert warned is (realtime == "ignore")  # once per run, not at every trial


@pytest.mark.slow
def test_constrained_ilc_on_the_simulated_fr3_keeps_its_commands_within_the_hard_limits(
        ns: Namespace, sim: Simulator, tmp_path: Path) -> None:
    """Effort bounds 1.5 N m below the hard limits asserted here (the room for the
    learner's Panda model's error on the FR3: trial 1 measured up to 1.1 N m beyond the
    bound), on joints 2 and 4, whose learned unconstrained torques (26.8, 18.1 N m on
    this trial) reach past them; the rate bound is the FCI's 1000 N m/s."""
    from ilc_pin.store.results import load_run

    bound = [87.0, 25.0, 87.0, 17.0, 12.0, 12.0, 12.0]
    hard = np.array(bound) + 1.5
    data = yaml.safe_load(TORQUE.read_text())
    data["learning"]["updates"][0]["constraints"] = {"effort": bound, "rate": 1000.0,
                                                         "model_passes": 3}
    path = tmp_path / "constrained.yaml"
    path.write_text(yaml.safe_dump(data))
    out = tmp_path / "run"
    r = run(ns, "run", str(path), "--out", str(out), *SHORT, "--set", "stop.max_iterations=2")
    assert r.returncode == 0, r.stderr
    state = json.loads((out / "session.json").read_text())
    assert len(state["commands"]) == 3
    for command in state["commands"]:  # the gate checked each: nothing broken or clipped
        assert command["safety"]["ok"] and command["safety"]["violations"] == []
        assert command["safety"]["clipped"] == []
    trials = load_run(out).trials
    assert np.abs(trials[0].u[:, 3]).max() > hard[3]  # trial 0, feedback only, does not
    for trial in trials[1:]:
        assert np.all(np.abs(trial.u).max(axis=0) <= hard)
        assert np.abs(np.diff(trial.u, axis=0)).max() / 1e-3 <= 1000.0
    J = summary(out)["J"]
    assert J[2] < J[0] / 50, J
