"""The command line: progress, results, help, and one-paragraph errors with exit code 2."""

from __future__ import annotations

import contextlib
import io
import json
import subprocess
import sys

import pytest
import yaml

from conftest import PAPER, paper_config, read_line
from ilc_pin.cli import COMMANDS, build_parser, command_in, main


def cli(*args, cwd=None):
    return subprocess.run([sys.executable, "-m", "ilc_pin", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=120)


def test_run_prints_one_line_per_iteration_and_writes_the_results(tmp_path, capsys) -> None:
    out = tmp_path / "run"
    assert main(["run", str(PAPER / "ex1b_law1a_law2b.yaml"), "--out", str(out)]) == 0
    lines = capsys.readouterr().out.splitlines()
    summary = json.loads((out / "summary.json").read_text())
    progress = [ln for ln in lines if ln.startswith("iter")]
    assert len(progress) == len(summary["J"])
    assert "J =" in progress[0] and "best =" in progress[0] and " s" in progress[0]
    assert lines[-1].startswith("converged after")
    assert (out / "config.yaml").is_file() and (out / "trials" / "trial_0000.npz").is_file()


def test_quiet_prints_only_the_final_line(tmp_path, capsys) -> None:
    assert main(["run", str(PAPER / "ex1b_feedback_only.yaml"), "--out", str(tmp_path / "r"),
                 "--quiet"]) == 0
    assert len(capsys.readouterr().out.strip().splitlines()) == 1


def test_the_default_output_folder_is_runs_slash_name(tmp_path) -> None:
    assert cli("run", PAPER / "ex1b_feedback_only.yaml", "--quiet", cwd=tmp_path).returncode == 0
    assert (tmp_path / "runs" / "ex1b_feedback_only" / "summary.json").is_file()


@pytest.mark.parametrize("command", [[], ["run"], ["reproduce"]])
def test_help_is_useful(command) -> None:
    result = cli(*command, "--help")
    assert result.returncode == 0 and "usage: ilc-pin" in result.stdout
    assert len(result.stdout) > 300


def bad_configs(tmp_path):
    broken = tmp_path / "broken.urdf"
    broken.write_text("<robot name='x'><link name='a'></robot")
    base = paper_config("ex1b_law2b")
    cases = {}
    def case(name, **robot_or_sections):
        data = yaml.safe_load(yaml.safe_dump(base))
        for k, v in robot_or_sections.items():
            section, _, key = k.partition("__")
            if key:
                data[section][key] = v
            else:
                data[section] = v
        cases[name] = data
    case("missing urdf", robot__source=str(tmp_path / "gone.urdf"))
    case("malformed urdf", robot__source=str(broken))
    case("unknown robot", robot__source="ur55")
    case("misspelt key", feedback={"type": "pd", "Kp": 10.0, "Kvv": 50.0})
    case("wrong shape", feedback={"type": "pd", "Kp": [10.0, 10.0, 10.0], "Kv": 50.0})
    case("negative dt", time={"dt": -0.005, "T": 0.5})
    case("T not multiple", time={"dt": 0.005, "T": 0.503})
    case("non-finite", reference={"type": "circle", "amplitude": float("nan"),
                                  "omega": 6.28, "start": [1.0, -1.0]})
    task = yaml.safe_load((PAPER / "ex2a_law2b.yaml").read_text())
    task["output"]["frame"] = "tool"
    cases["unknown frame"] = task
    return cases


EXPECTED = {"unknown frame": "frame 'tool' not in robot 'planar_3link'; frames: ","missing urdf": "not found", "malformed urdf": "malformed URDF",
            "unknown robot": "known robots:", "misspelt key": "unknown key 'Kvv'",
            "wrong shape": "'feedback.Kp'", "negative dt": "'time.dt'",
            "T not multiple": "not a multiple", "non-finite": "finite number"}


def test_bad_input_gives_exit_code_2_and_a_one_paragraph_error(tmp_path) -> None:
    for name, data in bad_configs(tmp_path).items():
        path = tmp_path / f"{name.replace(' ', '_')}.yaml"
        path.write_text(yaml.safe_dump(data))
        result = cli("run", path, "--out", tmp_path / "out")
        assert result.returncode == 2, name
        assert "Traceback" not in result.stderr, name
        assert result.stderr.startswith("error: ") and EXPECTED[name] in result.stderr, name
        assert "\n\n" not in result.stderr.strip(), name
        assert not (tmp_path / "out" / "trials").exists(), name


def test_debug_shows_the_traceback(tmp_path) -> None:
    data = paper_config("ex1b_law2b", time={"dt": -0.005, "T": 0.5})
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(data))
    result = cli("--debug", "run", path)
    assert result.returncode != 0 and "Traceback" in result.stderr


def test_an_unknown_frame_lists_the_frames(tmp_path) -> None:
    from ilc_pin.model.robot import load_robot
    from ilc_pin.errors import RobotError

    with pytest.raises(RobotError, match="frames: .*tool0"):
        load_robot("ur5").frame_id("tool9")


def test_a_missing_config_file_is_exit_code_2(tmp_path) -> None:
    result = cli("run", tmp_path / "nope.yaml")
    assert result.returncode == 2 and "config file not found" in result.stderr


def test_a_diverging_run_reports_diverged_and_keeps_trials(tmp_path) -> None:
    result = cli("run", PAPER / "ex1b_law2a.yaml", "--out", tmp_path / "d", "--quiet")
    assert result.returncode == 0 and result.stdout.startswith("diverged")
    assert len(list((tmp_path / "d" / "trials").glob("*.npz"))) >= 2


def test_reproduce_writes_the_table_with_every_paper_row(tmp_path) -> None:
    result = cli("reproduce", "--out", tmp_path / "rep")
    assert result.returncode == 0, result.stderr
    table = (tmp_path / "rep" / "table.md").read_text()
    for name in ("ex1a_law1a", "ex1b_feedback_only", "ex1b_law1a", "ex1b_law1a_const_inertia",
                 "ex1b_law2a", "ex1b_law2b", "ex1b_law2c", "ex1b_law1a_law2b",
                 "ex1c_step_law2b", "ex1b_law2b_m10"):
        assert f"`{name}`" in table
    assert "[1/" in result.stdout


def test_a_closed_stdout_does_not_stop_the_run(tmp_path) -> None:
    """`ilc-pin run ... | head -2`: the run goes on silently to its end."""
    proc = subprocess.Popen([sys.executable, "-m", "ilc_pin", "run", str(PAPER / "ex1b_law2b.yaml"),
                             "--out", str(tmp_path / "r")], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    read_line(proc.stdout, 120)
    proc.stdout.close()  # like `head -1` exiting
    assert proc.wait(timeout=120) == 0, proc.stderr.read()
    assert json.loads((tmp_path / "r" / "summary.json").read_text())["stop_reason"] == "converged"


@pytest.mark.slow
def test_reproduce_in_parallel_gives_the_table_of_the_serial_run(tmp_path) -> None:
    from ilc_pin.reproduce import reproduce
    from ilc_pin.sweep import make_backend

    configs = [PAPER / "ex1b_law2b.yaml", PAPER / "ex1b_feedback_only.yaml",
               PAPER / "ex1b_law2a.yaml"]
    serial = reproduce(configs, tmp_path / "serial", echo=None).read_text()
    backend = make_backend("processes", 2)
    try:
        lines: list[str] = []
        parallel = reproduce(configs, tmp_path / "par", echo=lines.append, backend=backend)
    finally:
        backend.close()
    table = lambda text: [ln for ln in text.splitlines() if ln.startswith("| 1B")]  # noqa: E731
    assert table(parallel.read_text()) == table(serial) and len(table(serial)) == 3
    assert sorted(ln.split("]")[0] for ln in lines if ln.startswith("[")) == ["[1/3", "[2/3",
                                                                              "[3/3"]


def parse(parser, argv):
    """(exit code or None, stdout, stderr, parsed namespace without func) of parse_args."""
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            ns = vars(parser.parse_args(argv))
            code = None
        except SystemExit as exc:
            ns, code = {}, exc.code
    return code, out.getvalue(), err.getvalue(), {k: v for k, v in ns.items() if k != "func"}


ARGVS = [["--help"], [], ["--no-such-option"], ["x", "y", "z"], ["dir"], ["dir", "--quiet"],
         ["cfg.yaml", "--out", "o", "--resume"], ["--set", "a=1"]]


@pytest.mark.parametrize("command", COMMANDS)
def test_the_parser_of_one_subcommand_answers_like_the_whole_parser(command) -> None:
    for argv in ([command] + a for a in ARGVS):
        assert command_in(argv) == command and command_in(["--debug"] + argv) == command
        whole, one = parse(build_parser(), argv), parse(build_parser(command), argv)
        assert one == whole, argv


@pytest.mark.parametrize("argv", [[], ["--help"], ["-h", "run"], ["--version"], ["compare"],
                                  ["--deb", "run"], ["runn", "x"], ["--", "run"]])
def test_help_version_and_other_names_use_the_whole_parser(argv) -> None:
    assert command_in(argv) is None


@pytest.mark.parametrize("laws,says,not_says", [
    (["norm_optimal"], "damping does not apply to norm-optimal", "damp the pseudoinverse"),
    (["law2"], "damp the pseudoinverse", "norm-optimal"),
    (["norm_optimal", "law1"], "damp the pseudoinverse", "does not apply")])
def test_the_singular_hint_names_what_applies_to_the_runs_laws(tmp_path, laws, says,
                                                                not_says) -> None:
    from ilc_pin.cli.run import singular_hint

    updates = "".join(f"\n    - law: {law}" for law in laws)
    (tmp_path / "config.yaml").write_text(f"learning:\n  updates:{updates}\n")
    text = singular_hint(tmp_path)
    assert text.startswith("  hint: the arm came near a singular posture")
    assert says in text and not_says not in text


def test_the_singular_hint_of_an_unreadable_folder_is_the_general_one(tmp_path) -> None:
    from ilc_pin.cli.run import singular_hint

    assert "damp the pseudoinverse" in singular_hint(tmp_path / "missing")
