"""External trials: `ilc-pin run` with `plant.type: external` gets every trial from a robot
outside the learner (a Python object or a program), through the session of `ilc-pin step`;
the robot side failing stops the run cleanly, keeping every finished trial."""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import pytest
import yaml

from ilc_pin.cli import main
from ilc_pin.store.results import load_run

ROOT = Path(__file__).resolve().parent.parent
TESTS = Path(__file__).resolve().parent


def learner_config(plant: dict[str, Any], **stop: Any) -> dict[str, Any]:
    """A planar 2-link arm, torque channel, PD feedback, norm-optimal ILC, N = 100."""
    return {
        "robot": {"source": "planar_2link", "gravity": [0.0, 0.0, 0.0]},
        "plant": plant,
        "time": {"dt": 0.01, "T": 1.0},
        "reference": {"type": "circle", "amplitude": 0.4, "omega": 6.283185307179586,
                      "start": [1.0, -1.0], "at_rest": True},
        "initial_state": {"velocity": "at_rest"},
        "feedback": {"type": "pd", "Kp": 100.0, "Kv": 20.0},
        "learning": {"updates": [{"law": "norm_optimal", "Q": [1.0, 1.0, 0.01, 0.01],
                                  "R": 1.0e-6}]},
        "stop": {"tolerance": 1.0e-6, "max_iterations": 6} | stop,
    }


@pytest.fixture
def configs(tmp_path: Path):
    """write(plant, **stop) -> path of a learner config whose object robot is SimRobot on
    an arm with 20 % more inertia in link 1 than the learner's model."""
    true = learner_config({"type": "torque", "robot": {
        "source": "planar_2link", "gravity": [0.0, 0.0, 0.0],
        "inertia": [{"link": "link1", "scale": 1.2}]}})
    (tmp_path / "true.yaml").write_text(yaml.safe_dump(true))

    def write(plant: dict[str, Any] | None = None, name: str = "learner.yaml",
              **stop: Any) -> Path:
        plant = plant or {"type": "external", "external": {
            "object": "external_robots:SimRobot",
            "options": {"config": str(tmp_path / "true.yaml")}}}
        path = tmp_path / name
        path.write_text(yaml.safe_dump(learner_config(plant, **stop)))
        return path
    return write


def summary(out: Path) -> dict[str, Any]:
    return json.loads((out / "summary.json").read_text())


def object_plant(tmp_path: Path, **options: Any) -> dict[str, Any]:
    return {"type": "external", "external": {
        "object": "external_robots:SimRobot",
        "options": {"config": str(tmp_path / "true.yaml")} | options}}


def test_run_learns_from_an_external_robot_object_and_writes_a_session_folder(
        configs, tmp_path, capsys) -> None:
    out = tmp_path / "run"
    assert main(["run", str(configs()), "--out", str(out)]) == 0
    s = summary(out)
    assert s["stop_reason"] == "converged" and s["J"][-1] < 1e-6 and s["session"]
    assert s["iterations"] <= 5  # norm-optimal on a 20 % inertia error
    run = load_run(out)  # the folder reads as a run: plot, view and export-html work on it
    assert len(run.trials) == len(s["J"])
    state = json.loads((out / "session.json").read_text())
    assert [t["alignment"]["start"] for t in state["trials"]][0] == pytest.approx(0.2, abs=2e-3)
    assert len(list((out / "commands").glob("command_*.npz"))) == len(s["J"])
    assert "iter   0" in capsys.readouterr().out


def test_an_external_run_without_command_stamps_marks_every_J_and_says_why_once(
        configs, tmp_path, capsys, caplog) -> None:
    """The robot's logs do not say when the command started: every progress line, the
    final line, summary.json and each trial file say the J is relative to a start found
    from the motion; the note on command stamps and measurement.latency comes once."""
    out = tmp_path / "run"
    path = configs(object_plant(tmp_path, stamps=False), max_iterations=2)
    assert main(["run", str(path), "--out", str(out)]) == 0
    captured = capsys.readouterr()
    mark = "(relative to a start found from the motion)"
    iters = [line for line in captured.out.splitlines() if line.startswith("iter ")]
    assert len(iters) == len(summary(out)["J"]) == 3 and all(mark in line for line in iters)
    final = captured.out.splitlines()[-1]
    assert final.startswith("max_iterations after 2 iterations: J = ") and mark in final
    assert summary(out)["J_relative_to"] == ["motion"] * 3
    from ilc_pin.store.results import list_trials, read_trial

    assert [read_trial(p).J_relative_to for p in list_trials(out)] == ["motion"] * 3
    notes = [r.getMessage() for r in caplog.records
             if "J is relative to a start found from the motion" in r.getMessage()]
    assert len(notes) == 1 and "measurement.latency" in notes[0]


@pytest.mark.parametrize("returns", ["path", "dict"])
def test_the_robot_object_may_return_a_file_or_arrays(configs, tmp_path, returns) -> None:
    out = tmp_path / "run"
    path = configs(object_plant(tmp_path, returns=returns), max_iterations=1)
    assert main(["run", str(path), "--out", str(out)]) == 0
    assert len(summary(out)["J"]) == 2 and summary(out)["J"][1] < summary(out)["J"][0]


def test_a_robot_object_failing_stops_the_run_keeping_trials_and_resume_continues(
        configs, tmp_path, capsys) -> None:
    out, marker = tmp_path / "run", tmp_path / "estop-released"
    path = configs(object_plant(tmp_path, fail_at=2, marker=str(marker)))
    assert main(["run", str(path), "--out", str(out)]) == 1
    s = summary(out)
    assert s["stop_reason"] == "robot_failed" and "emergency stop" in s["stop_detail"]
    assert len(s["J"]) == 2 and len(load_run(out).trials) == 2
    assert "robot_failed" in capsys.readouterr().err
    assert (out / "command.npz").is_file()  # the pending command of trial 2 is kept
    assert main(["run", str(path), "--out", str(out), "--resume"]) == 0
    s = summary(out)
    assert s["stop_reason"] == "converged" and len(load_run(out).trials) == len(s["J"]) >= 3


def test_a_finished_run_folder_is_not_overwritten_without_resume(configs, tmp_path) -> None:
    out = tmp_path / "run"
    path = configs(max_iterations=0)
    assert main(["run", str(path), "--out", str(out)]) == 0
    assert main(["run", str(path), "--out", str(out)]) == 2


@pytest.mark.parametrize("target, message", [
    ("no_such_module_xyz:Robot", "cannot import module 'no_such_module_xyz'"),
    ("external_robots:Missing", "has no attribute 'Missing'"),
    ("external_robots:NoPlay", "does not implement the robot protocol"),
])
def test_a_robot_object_that_does_not_import_or_lacks_the_protocol_exits_2(
        configs, tmp_path, capsys, target, message) -> None:
    path = configs({"type": "external", "external": {"object": target}})
    out = tmp_path / "run"
    assert main(["run", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert not (out / "trials").exists()


def test_a_robot_object_returning_garbage_stops_with_robot_failed(configs, tmp_path) -> None:
    path = configs({"type": "external", "external": {"object": "external_robots:garbage_robot"}})
    out = tmp_path / "run"
    assert main(["run", str(path), "--out", str(out)]) == 1
    assert summary(out)["stop_reason"] == "robot_failed"
    assert "returned int" in summary(out)["stop_detail"]


def program(tmp_path: Path, code: str, timeout: float = 60.0, **extra: Any) -> dict[str, Any]:
    """A robot program: python -c CODE {measured} {iteration}."""
    return {"type": "external", "external": {
        "program": ["python", "-c", code, "{command}", "{measured}", "{iteration}"],
        "timeout": timeout} | extra}


#: A robot program that plays the command on the true arm (SimRobot) and writes the CSV.
PLAYER = ("import sys; sys.path.insert(0, {tests!r}); from external_robots import SimRobot; "
          "from ilc_pin.session.external import Command; from ilc_pin.io.logwriters import write_log; "
          "c = Command.load(sys.argv[1]); "
          "write_log(sys.argv[2], SimRobot({true!r}).play(c))")


def test_run_learns_from_a_robot_program(configs, tmp_path) -> None:
    code = PLAYER.format(tests=str(TESTS), true=str(tmp_path / "true.yaml"))
    out = tmp_path / "run"
    assert main(["run", str(configs(program(tmp_path, code), max_iterations=1)),
                 "--out", str(out)]) == 0
    s = summary(out)
    assert len(s["J"]) == 2 and s["J"][1] < 0.1 * s["J"][0]
    assert (out / "robot" / "trial_0001.csv").is_file()
    assert (out / "measured" / "trial_0001.csv").is_file()  # the session's copy


@pytest.mark.parametrize("code, message", [
    ("import sys; print('servo fault on joint 2', file=sys.stderr); sys.exit(3)",
     "exited with code 3 in trial 0: servo fault on joint 2"),
    ("pass", "wrote no measured file"),
    ("import sys; open(sys.argv[2], 'w').write('garbage\\n1,2\\n')", "unusable"),
    ("import os, sys; os.mkfifo(sys.argv[2])", "is a FIFO (named pipe), not a regular file"),
    ("import os, sys; os.symlink('/dev/zero', sys.argv[2])", "as a symbolic link"),  # refused before it is opened
    ("import sys; open(sys.argv[2], 'wb').write(bytes(10000))", "holds NUL bytes"),
])
def test_a_robot_program_that_fails_stops_the_run_with_robot_failed(
        configs, tmp_path, capsys, code, message) -> None:
    out = tmp_path / "run"
    assert main(["run", str(configs(program(tmp_path, code))), "--out", str(out)]) == 1
    s = summary(out)
    assert s["stop_reason"] == "robot_failed" and message in s["stop_detail"]
    assert s["J"] == [] and (out / "command.npz").is_file()
    assert message in capsys.readouterr().err


def test_a_robot_program_past_its_timeout_is_stopped(configs, tmp_path) -> None:
    pid_file = tmp_path / "pid"
    code = (f"import os, time; open({str(pid_file)!r}, 'w').write(str(os.getpid())); "
            "time.sleep(120)")
    out = tmp_path / "run"
    start = time.monotonic()
    assert main(["run", str(configs(program(tmp_path, code, timeout=3.0))),
                 "--out", str(out)]) == 1
    assert time.monotonic() - start < 60
    s = summary(out)
    assert s["stop_reason"] == "robot_failed" and "within plant.external.timeout = 3 s" in \
        s["stop_detail"]
    pid = int(pid_file.read_text())
    assert not Path(f"/proc/{pid}").exists() or "zombie" in Path(
        f"/proc/{pid}/status").read_text().lower()


@pytest.mark.parametrize("argv", [["no_such_robot_xyz"],
                                  ["python", "no_such_robot_xyz.py", "--fast"]])
def test_a_missing_robot_program_is_a_config_error(configs, tmp_path, capsys, argv) -> None:
    plant = {"type": "external", "external": {"program": argv}}
    assert main(["run", str(configs(plant)), "--out", str(tmp_path / "run")]) == 2
    err = capsys.readouterr().err
    assert "no_such_robot_xyz" in err and "Traceback" not in err
    assert not (tmp_path / "run" / "trials").exists()


@pytest.mark.parametrize("external, message", [
    ({}, "exactly one of 'object'"),
    ({"object": "a:b", "program": ["x"]}, "exactly one of 'object'"),
    ({"object": "nocolon"}, "module:attribute"),
    ({"program": []}, "'program' is empty"),
])
def test_external_sections_are_validated(configs, tmp_path, capsys, external, message) -> None:
    path = configs({"type": "external", "external": external})
    assert main(["run", str(path), "--out", str(tmp_path / "run")]) == 2
    assert message in capsys.readouterr().err


def test_plant_type_external_needs_its_section(configs, tmp_path, capsys) -> None:
    assert main(["run", str(configs({"type": "external"})), "--out",
                 str(tmp_path / "run")]) == 2
    assert "needs section 'external'" in capsys.readouterr().err


# ---- robot code that ends itself; the robot program's output ------------------------------

def test_robot_code_calling_sys_exit_in_play_is_a_robot_failure_and_resume_continues(
        configs, tmp_path, capsys) -> None:
    out, marker = tmp_path / "run", tmp_path / "estop-released"
    path = configs(object_plant(tmp_path, fail_at=2, marker=str(marker), exit_code=7))
    assert main(["run", str(path), "--out", str(out)]) == 1  # robot_failed, not exit 7
    s = summary(out)
    assert s["stop_reason"] == "robot_failed" and "sys.exit(7) in trial 2" in s["stop_detail"]
    assert len(load_run(out).trials) == 2 and (out / "command.npz").is_file()
    assert "Traceback" not in capsys.readouterr().err
    assert main(["run", str(path), "--out", str(out), "--resume"]) == 0
    assert summary(out)["stop_reason"] == "converged"


def test_a_robot_module_calling_sys_exit_on_import_is_a_robot_failure(
        configs, tmp_path, capsys) -> None:
    (tmp_path / "exits_on_import.py").write_text(
        "import sys\nprint('no robot connected')\nsys.exit(7)\n")
    path = configs({"type": "external", "external": {"object": "exits_on_import:Robot"}})
    out = tmp_path / "run"
    assert main(["run", str(path), "--out", str(out)]) == 1
    s = summary(out)
    assert s["stop_reason"] == "robot_failed" and "sys.exit(7)" in s["stop_detail"]
    assert "exits_on_import" in s["stop_detail"] and "Traceback" not in capsys.readouterr().err


def test_a_robot_programs_output_is_kept_as_a_bounded_tail(configs, tmp_path) -> None:
    from ilc_pin.session.external import LOG_TAIL

    # 3 LOG_TAIL of numbered lines, then a last line and a failure
    code = (f"import sys\nfor k in range(3 * {LOG_TAIL} // 16): print(str(k).zfill(15))"
            "\nprint('the last words', flush=True)\nsys.exit(4)")
    out = tmp_path / "run"
    assert main(["run", str(configs(program(tmp_path, code))), "--out", str(out)]) == 1
    log = (out / "robot" / "trial_0000.log").read_bytes()
    assert LOG_TAIL < len(log) < LOG_TAIL + 200  # the tail and one line saying what was cut
    first, _, rest = log.partition(b"\n")
    assert b"were cut" in first and rest.endswith(b"the last words\n")
    assert summary(out)["stop_detail"].count("the last words") == 1


def test_a_retried_trial_keeps_the_log_of_each_failed_attempt(configs, tmp_path) -> None:
    marker = tmp_path / "attempts"
    code = ("import sys, pathlib\nm = pathlib.Path(%r)\nn = len(m.read_text()) if m.exists() "
            "else 0\nm.write_text('x' * (n + 1))\nprint('attempt', n + 1, flush=True)\n"
            "if n < 2: sys.exit(9)\n" % str(marker)) + PLAYER.format(
                tests=str(TESTS), true=str(tmp_path / "true.yaml")).replace("; ", "\n")
    path, out = configs(program(tmp_path, code), max_iterations=0), tmp_path / "run"
    assert main(["run", str(path), "--out", str(out)]) == 1
    assert main(["run", str(path), "--out", str(out), "--resume"]) == 1
    assert main(["run", str(path), "--out", str(out), "--resume"]) == 0
    robot = out / "robot"
    assert (robot / "trial_0000.attempt_1.log").read_text() == "attempt 1\n"
    assert (robot / "trial_0000.attempt_2.log").read_text() == "attempt 2\n"
    assert (robot / "trial_0000.log").read_text().startswith("attempt 3")
