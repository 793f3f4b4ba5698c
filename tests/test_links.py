"""Nothing ilc_pin removes, truncates or overwrites is reached through a symbolic link
(`ilc_pin.safe_fs`): a link inside a result, session, sweep or cache folder that points to
a file or folder OUTSIDE it (here: a separate temporary folder) leaves that file
byte-identical and in place; the command either refuses in one paragraph (exit 2) or
removes only the link."""

from __future__ import annotations

import json
import os
import shutil
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import yaml

from ilc_pin import safe_fs
from ilc_pin.cli import main
from ilc_pin.errors import MeasuredDataError, ResultsError

ROOT = Path(__file__).resolve().parent.parent
TESTS = Path(__file__).resolve().parent
PLANAR = TESTS / "data" / "planar_joint.yaml"
PRECIOUS = b"a file ilc_pin did not create and must never touch\n"

sys.path.insert(0, str(TESTS))
from test_external import PLAYER, learner_config, program  # noqa: E402


@pytest.fixture
def outside(tmp_path_factory) -> Path:
    """A folder outside every folder ilc_pin writes, holding precious.txt."""
    folder = tmp_path_factory.mktemp("outside")
    (folder / "precious.txt").write_bytes(PRECIOUS)
    return folder


def untouched(folder: Path, names: set[str] | None = None) -> None:
    """precious.txt byte-identical, and the folder holds what it held (names)."""
    assert (folder / "precious.txt").read_bytes() == PRECIOUS
    assert {p.name for p in folder.iterdir()} == (names or {"precious.txt"})


def refused(capsys, *words: str) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err and "symbolic link" in err, err
    for w in words:
        assert w in err, err
    return err


def summary(out: Path) -> dict[str, Any]:
    return json.loads((out / "summary.json").read_text())


# ---- the external plant (the reproduction) ------------------------------------

def true_config(tmp_path: Path) -> Path:
    true = learner_config({"type": "torque", "robot": {
        "source": "planar_2link", "gravity": [0.0, 0.0, 0.0],
        "inertia": [{"link": "link1", "scale": 1.2}]}})
    path = tmp_path / "true.yaml"
    path.write_text(yaml.safe_dump(true))
    return path


def program_config(tmp_path: Path, before: str) -> Path:
    """A learner whose robot program first runs `before` (may exit), then plays the trial
    on the true arm and writes the CSV at {measured}."""
    code = before + "\n" + PLAYER.format(tests=str(TESTS), true=str(true_config(tmp_path)))
    path = tmp_path / "learner.yaml"
    path.write_text(yaml.safe_dump(learner_config(program(tmp_path, code), max_iterations=1)))
    return path


def test_a_resume_removes_the_link_a_failed_robot_program_left_never_its_target(
        tmp_path, outside, capsys) -> None:
    # the issue: a failed attempt leaves DIR/robot/trial_0000.csv as a link to a file
    # outside; --resume resolved it, deleted the target and had the robot write there
    marker, target = tmp_path / "failed-once", outside / "precious.txt"
    before = (f"import os, sys\nif not os.path.exists({str(marker)!r}):\n"
              f"    open({str(marker)!r}, 'w').close()\n"
              f"    os.symlink({str(target)!r}, sys.argv[2])\n"
              "    print('servo fault', flush=True)\n    sys.exit(5)")
    config, out = program_config(tmp_path, before), tmp_path / "run"
    assert main(["run", str(config), "--out", str(out)]) == 1
    assert summary(out)["stop_reason"] == "robot_failed"
    left = out / "robot" / "trial_0000.csv"
    assert left.is_symlink() and os.readlink(left) == str(target)
    assert main(["run", str(config), "--out", str(out), "--resume"]) == 0
    untouched(outside)
    assert left.is_file() and not left.is_symlink()  # the robot wrote the trial's own log
    assert summary(out)["stop_reason"] != "running" and len(summary(out)["J"]) == 2
    # the failed attempt's output is kept beside the retried trial's
    assert "servo fault" in (out / "robot" / "trial_0000.attempt_1.log").read_text()


def test_a_measured_file_the_robot_program_leaves_as_a_link_is_a_robot_failure(
        tmp_path, outside) -> None:
    target = outside / "precious.txt"
    before = f"import os, sys\nos.symlink({str(target)!r}, sys.argv[2])\nsys.exit(0)"
    config, out = program_config(tmp_path, before), tmp_path / "run"
    assert main(["run", str(config), "--out", str(out)]) == 1
    s = summary(out)
    assert s["stop_reason"] == "robot_failed" and "symbolic link" in s["stop_detail"]
    untouched(outside)


@pytest.fixture
def failed_program_run(tmp_path) -> tuple[Path, Path]:
    """(config, DIR) of an external run whose robot program failed trial 0 once (the
    pending command kept, robot/ a real folder); a resume plays it again."""
    marker = tmp_path / "failed-once"
    before = (f"import os, sys\nif not os.path.exists({str(marker)!r}):\n"
              f"    open({str(marker)!r}, 'w').close()\n    sys.exit(5)")
    config, out = program_config(tmp_path, before), tmp_path / "run"
    assert main(["run", str(config), "--out", str(out)]) == 1
    assert (out / "robot").is_dir() and (out / "command.npz").is_file()
    return config, out


def test_a_robot_folder_that_is_a_link_is_refused_and_nothing_is_written_outside(
        failed_program_run, outside, capsys) -> None:
    config, out = failed_program_run
    (outside / "trial_0000.csv").write_bytes(PRECIOUS)
    shutil.rmtree(out / "robot")
    (out / "robot").symlink_to(outside, target_is_directory=True)
    capsys.readouterr()
    assert main(["run", str(config), "--out", str(out), "--resume"]) == 2
    refused(capsys, str(out / "robot"))
    untouched(outside, {"precious.txt", "trial_0000.csv"})
    assert (outside / "trial_0000.csv").read_bytes() == PRECIOUS


def test_a_commands_folder_that_is_a_link_is_refused_and_the_session_kept(
        failed_program_run, outside, capsys) -> None:
    config, out = failed_program_run
    for p in (out / "commands").iterdir():
        shutil.copy(p, outside / p.name)
    shutil.rmtree(out / "commands")
    (out / "commands").symlink_to(outside, target_is_directory=True)
    state = (out / "session.json").read_bytes()
    capsys.readouterr()
    assert main(["run", str(config), "--out", str(out), "--resume"]) == 2
    refused(capsys, "commands")
    untouched(outside, {"precious.txt", "command_0000.npz", "command_0000.csv"})
    assert (out / "session.json").read_bytes() == state and not (out / ".pending").exists()


# ---- a simulated run's result folder ---------------------------------------------------

@pytest.fixture(scope="module")
def finished_run(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("finished") / "run"
    assert main(["run", str(PLANAR), "--out", str(out)]) == 0
    return out


def copy_run(finished_run: Path, tmp_path: Path) -> Path:
    out = tmp_path / "run"
    shutil.copytree(finished_run, out)
    return out


def test_a_trials_folder_that_is_a_link_is_refused(tmp_path, outside, capsys) -> None:
    (outside / "trial_0000.npz").write_bytes(PRECIOUS)
    out = tmp_path / "run"
    out.mkdir()
    (out / "trials").symlink_to(outside, target_is_directory=True)
    assert main(["run", str(PLANAR), "--out", str(out)]) == 2
    refused(capsys, str(out / "trials"))
    untouched(outside, {"precious.txt", "trial_0000.npz"})
    assert (outside / "trial_0000.npz").read_bytes() == PRECIOUS


def test_restart_never_deletes_trial_files_through_a_linked_trials_folder(
        finished_run, tmp_path, outside, capsys) -> None:
    out = copy_run(finished_run, tmp_path)
    (outside / "trial_0000.npz").write_bytes(PRECIOUS)
    shutil.rmtree(out / "trials")
    (out / "trials").symlink_to(outside, target_is_directory=True)
    assert main(["run", str(PLANAR), "--out", str(out), "--restart"]) == 2
    refused(capsys, "--restart")
    untouched(outside, {"precious.txt", "trial_0000.npz"})
    assert (outside / "trial_0000.npz").read_bytes() == PRECIOUS


def test_a_lock_file_that_is_a_link_is_refused_not_truncated(tmp_path, outside,
                                                             capsys) -> None:
    out = tmp_path / "run"
    out.mkdir()
    (out / ".lock").symlink_to(outside / "precious.txt")
    assert main(["run", str(PLANAR), "--out", str(out)]) == 2
    refused(capsys, ".lock")
    untouched(outside)


def test_a_summary_that_is_a_link_is_refused_on_resume(finished_run, tmp_path, outside,
                                                       capsys) -> None:
    out = copy_run(finished_run, tmp_path)
    (out / "summary.json").unlink()
    (out / "summary.json").symlink_to(outside / "precious.txt")
    assert main(["run", str(PLANAR), "--out", str(out), "--resume"]) == 2
    refused(capsys, "summary.json")
    untouched(outside)


def test_a_leftover_temporary_that_is_a_link_goes_itself(finished_run, tmp_path,
                                                         outside) -> None:
    from ilc_pin.store.results import remove_leftovers

    out = copy_run(finished_run, tmp_path)
    leftover = out / "trials" / ".trial_0009.npz.abcd.npz"
    leftover.symlink_to(outside / "precious.txt")
    assert remove_leftovers(out) == [leftover]
    assert not os.path.lexists(leftover)
    untouched(outside)


def test_leftovers_are_not_looked_for_through_a_linked_trials_folder(
        finished_run, tmp_path, outside) -> None:
    from ilc_pin.store.results import remove_leftovers

    (outside / ".trial_0001.npz.x").write_bytes(PRECIOUS)
    out = copy_run(finished_run, tmp_path)
    shutil.rmtree(out / "trials")
    (out / "trials").symlink_to(outside, target_is_directory=True)
    with pytest.raises(ResultsError, match="symbolic link"):
        remove_leftovers(out)
    untouched(outside, {"precious.txt", ".trial_0001.npz.x"})


def test_the_background_writer_refuses_a_linked_trials_folder(finished_run, tmp_path,
                                                              outside) -> None:
    from ilc_pin.store.results import read_trial, trial_path, write_trial
    from ilc_pin.store.writer import Writer

    out = copy_run(finished_run, tmp_path)
    trial = read_trial(trial_path(out, 0))
    shutil.rmtree(out / "trials")
    (out / "trials").symlink_to(outside, target_is_directory=True)
    with Writer() as writer, pytest.raises(ResultsError, match="symbolic link"):
        write_trial(out, trial, writer)
    untouched(outside)


def test_plots_and_export_never_write_through_a_link(finished_run, tmp_path, outside,
                                                     capsys) -> None:
    out = copy_run(finished_run, tmp_path)
    (out / "plots").symlink_to(outside, target_is_directory=True)
    assert main(["plot", str(out)]) == 2
    refused(capsys, "plots")
    untouched(outside)
    page = tmp_path / "replay.html"
    page.symlink_to(outside / "precious.txt")
    assert main(["export-html", str(out), "-o", str(page)]) == 2
    refused(capsys, "replay.html")
    untouched(outside)


# ---- a learning session (`ilc-pin step`) -------------------------------------------------

def session_config(tmp_path: Path) -> Path:
    path = tmp_path / "session.yaml"
    path.write_text(yaml.safe_dump(learner_config({"type": "torque"})))
    return path


def test_a_pending_folder_that_is_a_link_goes_itself(tmp_path, outside) -> None:
    (outside / "manifest.json").write_text(json.dumps({"ops": [["delete", "x"]]}))
    config, session = session_config(tmp_path), tmp_path / "s"
    assert main(["step", str(config), "--session", str(session)]) == 0
    (session / ".pending").symlink_to(outside, target_is_directory=True)
    assert main(["step", str(config), "--session", str(session)]) == 0  # reports the command
    assert not os.path.lexists(session / ".pending")
    untouched(outside, {"precious.txt", "manifest.json"})


def test_a_measured_file_inside_a_session_that_is_a_link_is_refused(tmp_path, outside,
                                                                    capsys) -> None:
    config, session = session_config(tmp_path), tmp_path / "s"
    assert main(["step", str(config), "--session", str(session)]) == 0
    (session / "robot").mkdir()
    log = session / "robot" / "trial_0000.csv"
    log.symlink_to(outside / "precious.txt")
    before = {p.name: p.read_bytes() for p in session.iterdir() if p.is_file()}
    assert main(["step", str(config), "--session", str(session), "--measured", str(log)]) == 2
    refused(capsys, "trial_0000.csv", "real file")
    untouched(outside)
    assert {p.name: p.read_bytes() for p in session.iterdir() if p.is_file()} == before


def test_a_cached_linearization_reached_through_a_link_is_not_read(tmp_path,
                                                                   outside) -> None:
    from ilc_pin.learning.linearization import Linearization
    from ilc_pin.store.linearization_cache import FOLDER, LinearizationCache, file_name

    key = "0" * 64
    writer = LinearizationCache(tmp_path / "elsewhere")  # a valid cache file, outside
    N, nx, nv = 3, 4, 2
    writer.put(key, Linearization(np.zeros((N, nx, nx)), np.ones((N, nx, nv)),
                                  np.zeros((N + 1, 2, nx))), None)
    valid = outside / "valid.npz"
    valid.write_bytes(writer.pending[file_name(key)])
    session = tmp_path / "s"
    (session / FOLDER).mkdir(parents=True)
    (session / file_name(key)).symlink_to(valid)
    assert LinearizationCache(session).get(key) is None  # it would read as a valid entry
    shutil.rmtree(session / FOLDER)
    (session / FOLDER).symlink_to(outside, target_is_directory=True)
    shutil.copy(valid, outside / Path(file_name(key)).name)
    assert LinearizationCache(session).get(key) is None
    assert (outside / "precious.txt").read_bytes() == PRECIOUS


def test_a_step_never_stages_a_file_for_a_linked_cache_folder(tmp_path, outside) -> None:
    from ilc_pin.session.session import PENDING, _Transaction

    session = tmp_path / "s"
    session.mkdir()
    (session / "cache").symlink_to(outside, target_is_directory=True)
    tx = _Transaction(session)
    with pytest.raises(ResultsError, match="symbolic link"):
        tx.write_bytes("cache/norm_optimal_0.npz", b"data")
    untouched(outside)
    assert not os.path.lexists(session / PENDING)  # the refused step left nothing


# ---- sweeps -----------------------------------------------------------------------------

def sweep_file(tmp_path: Path) -> Path:
    data = {"name": "links", "base": str(PLANAR), "set": {"stop.max_iterations": 1},
            "parameters": [{"path": "feedback.Kv", "values": [[50.0, 50.0]]}]}
    path = tmp_path / "sweep.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.fixture(scope="module")
def finished_sweep(tmp_path_factory) -> tuple[Path, Path]:
    folder = tmp_path_factory.mktemp("sweep")
    spec, out = sweep_file(folder), folder / "out"
    assert main(["sweep", str(spec), "--out", str(out), "--backend", "processes",
                 "--workers", "1", "--quiet"]) == 0
    return spec, out


def test_a_member_folder_that_is_a_link_is_never_emptied(finished_sweep, tmp_path, outside,
                                                         capsys) -> None:
    spec, done = finished_sweep
    out = tmp_path / "out"
    shutil.copytree(done, out)
    member = out / "members" / "m0000"
    row = json.loads((member / "member.json").read_text()) | {"status": "failed"}
    (outside / "member.json").write_text(json.dumps(row))  # a failed member is redone
    shutil.rmtree(member)
    member.symlink_to(outside, target_is_directory=True)
    assert main(["sweep", str(spec), "--out", str(out), "--backend", "processes",
                 "--workers", "1", "--quiet"]) == 2
    refused(capsys, "m0000")
    untouched(outside, {"precious.txt", "member.json"})


def test_a_sweep_table_that_is_a_link_is_refused(finished_sweep, tmp_path, outside,
                                                 capsys) -> None:
    spec, done = finished_sweep
    out = tmp_path / "out"
    shutil.copytree(done, out)
    (out / "sweep.csv").unlink()
    (out / "sweep.csv").symlink_to(outside / "precious.txt")
    (out / ".sweep.csv.tmp").symlink_to(outside / "precious.txt")
    assert main(["sweep", str(spec), "--out", str(out), "--backend", "processes",
                 "--workers", "1", "--quiet"]) == 2
    refused(capsys, "sweep.csv")
    untouched(outside)


def test_reproduce_removes_a_linked_run_folder_itself_and_refuses_a_foreign_folder(
        tmp_path, outside) -> None:
    from ilc_pin.reproduce import _clear

    out = tmp_path / "repro"
    out.mkdir()
    (out / "ex1").symlink_to(outside, target_is_directory=True)
    _clear(out / "ex1", out)
    assert not os.path.lexists(out / "ex1")
    untouched(outside)
    (out / "ex2").mkdir()
    (out / "ex2" / "notes.txt").write_bytes(PRECIOUS)
    with pytest.raises(ResultsError, match="not an ilc-pin result folder"):
        _clear(out / "ex2", out)
    assert (out / "ex2" / "notes.txt").read_bytes() == PRECIOUS


# ---- measured-log writers ------------------------------------------------------------------

def a_log():
    from ilc_pin.io.measured import MeasuredLog

    t = np.linspace(1.0, 1.1, 11)
    return MeasuredLog(t, np.zeros((11, 2)), None, None, ("joint1", "joint2"), "test", None)


@pytest.mark.parametrize("name", ["log.csv", "log.npz", "log.bag"])
def test_log_writers_refuse_a_link_at_the_file(tmp_path, outside, name) -> None:
    from ilc_pin.io.logwriters import write_log

    (tmp_path / name).symlink_to(outside / "precious.txt")
    with pytest.raises(ResultsError, match="symbolic link"):
        write_log(tmp_path / name, a_log())
    untouched(outside)


def test_a_ros2_bag_replaces_only_a_bag_folder(tmp_path, outside) -> None:
    from ilc_pin.io.logwriters import write_log

    mine = tmp_path / "notes"
    mine.mkdir()
    (mine / "metadata.yaml").write_bytes(PRECIOUS)
    (mine / "thesis.tex").write_bytes(PRECIOUS)
    with pytest.raises(MeasuredDataError, match="not a ROS 2 bag"):
        write_log(tmp_path / "notes.mcap", a_log())
    assert sorted(p.name for p in mine.iterdir()) == ["metadata.yaml", "thesis.tex"]
    (tmp_path / "linked").symlink_to(outside, target_is_directory=True)
    with pytest.raises(ResultsError, match="symbolic link"):
        write_log(tmp_path / "linked.db3", a_log())
    untouched(outside)
    assert write_log(tmp_path / "bag.mcap", a_log()).is_dir()  # its own bag: replaced
    assert write_log(tmp_path / "bag.mcap", a_log()).is_dir()


# ---- the caches --------------------------------------------------------------------------

def test_the_urdf_check_cache_is_never_written_through_a_link(tmp_path, outside,
                                                             monkeypatch) -> None:
    from ilc_pin.model.robot import urdf_stamp, validate_urdf

    cache = tmp_path / "cache"
    monkeypatch.setenv("ILC_PIN_CACHE", str(cache))
    urdf = ROOT / "robots" / "planar_2link" / "planar_2link.urdf"
    if not urdf.is_file():
        urdf = next((ROOT / "robots").rglob("*.urdf"))
    cache.mkdir()
    (cache / "urdf-valid").symlink_to(outside, target_is_directory=True)
    validate_urdf(urdf)
    untouched(outside)  # no stamp made in the linked folder
    (cache / "urdf-valid").unlink()
    (cache / "urdf-valid").mkdir()
    stamp = urdf_stamp(urdf)
    stamp.symlink_to(outside / "precious.txt")
    mtime = (outside / "precious.txt").stat().st_mtime_ns
    validate_urdf(urdf)  # checked again (a link is no stamp), and the link stays unfollowed
    untouched(outside)
    assert (outside / "precious.txt").stat().st_mtime_ns == mtime


def test_the_build_cache_stamp_is_never_written_through_a_link(tmp_path, outside,
                                                               monkeypatch) -> None:
    import importlib

    build = importlib.import_module("ilc_pin.sim.fast.build")

    monkeypatch.setenv("ILC_PIN_CACHE", str(tmp_path / "cache"))
    (tmp_path / "cache").mkdir()
    stamp = build.stamp_path()
    # the old code wrote through a temporary of a predictable name, then renamed it
    stamp.with_name(f".{stamp.name}.{os.getpid()}").symlink_to(outside / "precious.txt")
    stamp.symlink_to(outside / "precious.txt")
    build._write_stamp(tmp_path / "module.so", build.find_toolchain())
    untouched(outside)
    assert stamp.is_symlink()  # refused (logged), not replaced


def test_the_compiled_notice_marker_is_never_written_through_a_link(tmp_path, outside,
                                                                    monkeypatch) -> None:
    from ilc_pin.sim.fast import notice

    monkeypatch.setenv("ILC_PIN_CACHE", str(tmp_path))
    (tmp_path / notice.MARKER).symlink_to(outside / "precious.txt")
    os.utime(outside / "precious.txt", ns=(10**18, 10**18))
    notice.mark_shown()
    untouched(outside)
    assert (outside / "precious.txt").stat().st_mtime_ns == 10**18  # not even touched


# ---- the helper itself -------------------------------------------------------------------

def test_a_fifo_or_a_link_at_a_file_name_is_refused_before_open(tmp_path, outside) -> None:
    os.mkfifo(tmp_path / "fifo")
    with pytest.raises(ResultsError, match="not a regular file"):
        safe_fs.open_write(tmp_path / "fifo")  # open() would block until a reader came
    (tmp_path / "link").symlink_to(outside / "precious.txt")
    for write in (lambda p: safe_fs.open_write(p), lambda p: safe_fs.write_bytes(p, b"x")):
        with pytest.raises(ResultsError, match="symbolic link"):
            write(tmp_path / "link")
    untouched(outside)


def test_remove_deletes_a_link_itself_and_refuses_a_linked_folder_on_the_way(
        tmp_path, outside) -> None:
    (tmp_path / "link").symlink_to(outside, target_is_directory=True)
    with pytest.raises(ResultsError, match="symbolic link"):
        safe_fs.remove(tmp_path / "link" / "precious.txt", tmp_path)
    assert safe_fs.remove(tmp_path / "link", tmp_path)
    assert not os.path.lexists(tmp_path / "link")
    untouched(outside)


def test_the_folder_the_user_named_may_itself_be_a_link(tmp_path, outside) -> None:
    (tmp_path / "out").symlink_to(outside, target_is_directory=True)
    safe_fs.write_bytes(tmp_path / "out" / "trials" / "a.bin", b"data", tmp_path / "out")
    assert (outside / "trials" / "a.bin").read_bytes() == b"data"
    assert (outside / "precious.txt").read_bytes() == PRECIOUS


def test_long_paths_are_cut_in_messages(tmp_path) -> None:
    name = "x" * 5000
    assert len(safe_fs.shown(tmp_path / name)) <= safe_fs.SHOWN + 5
