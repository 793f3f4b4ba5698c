"""One writer per result folder: a second writer is refused, a killed holder frees it."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import yaml

from conftest import PAPER, ROOT, paper_config, read_line
from ilc_pin.errors import ResultsError
from ilc_pin.store.lock import folder_lock

HOLD = textwrap.dedent("""
    import sys, time
    from ilc_pin.store.lock import folder_lock
    with folder_lock(sys.argv[1], "test holder"):
        print("locked", flush=True)
        time.sleep(60)
""")


def env():
    return {**os.environ, "PYTHONPATH": str(ROOT)}


def hold(folder: Path) -> subprocess.Popen:
    """A real second process that takes the folder's lock and keeps it."""
    proc = subprocess.Popen([sys.executable, "-c", HOLD, str(folder)], stdout=subprocess.PIPE,
                            text=True, env=env())
    assert proc.stdout is not None and read_line(proc.stdout, 60).strip() == "locked"
    return proc


def cli(*args):
    return subprocess.run([sys.executable, "-m", "ilc_pin", *map(str, args)], env=env(),
                          capture_output=True, text=True, timeout=120)


def test_a_second_writer_is_refused_naming_the_folder_and_the_holders_pid(tmp_path) -> None:
    holder = hold(tmp_path / "run")
    try:
        with pytest.raises(ResultsError) as err:
            with folder_lock(tmp_path / "run"):
                pass
        assert str(tmp_path / "run") in str(err.value)
        assert f"pid {holder.pid}" in str(err.value) and "test holder" in str(err.value)
        result = cli("run", PAPER / "ex1b_law2b.yaml", "--out", tmp_path / "run")
        assert result.returncode == 2 and "Traceback" not in result.stderr
        assert f"pid {holder.pid}" in result.stderr and "in use" in result.stderr
        assert not (tmp_path / "run" / "trials").exists()
    finally:
        holder.kill()
        holder.wait()


def test_a_sigkilled_holder_does_not_leave_the_folder_locked(tmp_path) -> None:
    holder = hold(tmp_path / "run")
    os.kill(holder.pid, signal.SIGKILL)
    holder.wait()
    assert (tmp_path / "run" / ".lock").exists()  # the file stays; only the flock counted
    with folder_lock(tmp_path / "run"):
        pass
    result = cli("run", PAPER / "ex1b_feedback_only.yaml", "--out", tmp_path / "run", "--quiet")
    assert result.returncode == 0, result.stderr


def test_the_lock_is_reentrant_in_one_process_and_released_after(tmp_path) -> None:
    with folder_lock(tmp_path):
        with folder_lock(tmp_path):
            pass
        probe = subprocess.run([sys.executable, "-c", HOLD.replace("time.sleep(60)", ""),
                                str(tmp_path)], capture_output=True, text=True, env=env())
        assert probe.returncode == 1 and "in use" in probe.stderr
    probe = subprocess.run([sys.executable, "-c", HOLD.replace("time.sleep(60)", ""),
                            str(tmp_path)], capture_output=True, text=True, env=env())
    assert probe.returncode == 0, probe.stderr


def test_two_runs_started_together_into_one_folder_leave_one_consistent_result(
        tmp_path, write_config) -> None:
    slow = paper_config("ex1b_law2b")
    other = {**paper_config("ex1b_law2b", stop={"max_iterations": 3}), "name": "other"}
    paths = [write_config(slow, "a.yaml"), write_config(other, "b.yaml")]
    out = tmp_path / "shared"
    procs = [subprocess.Popen([sys.executable, "-m", "ilc_pin", "run", str(p), "--out",
                               str(out), "--quiet"], env=env(), stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for p in paths]
    codes = [p.wait(timeout=120) for p in procs]
    errors = [p.stderr.read() for p in procs]
    assert sorted(codes) == [0, 2], errors
    loser = codes.index(2)
    assert "Traceback" not in errors[loser] and str(out) in errors[loser]
    winner = yaml.safe_load((out / "config.yaml").read_text())["name"]
    assert winner == ["ex1b_law2b", "other"][codes.index(0)]
    summary = json.loads((out / "summary.json").read_text())
    assert len(list((out / "trials").glob("trial_*.npz"))) == len(summary["J"])

