"""Fuzzing measured logs and session folders: any mutation of a real log (CSV, NPZ, ROS 1
bag, MCAP bag: bytes flipped, cut, inserted) is read and aligned or refused with a
`MeasuredDataError`; any mutation of a real session folder (session.json's values and
text, its files cut, removed, replaced by a FIFO or a link to a device) gives a step or an
`IlcError` that leaves the folder as it was. Never another exception, never a hang; the
command line exits 0, 2 or 3 without a traceback."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from measured_helpers import NAMES, planar_trial
from robot_loop import Robot
from test_fuzz_config import time_limit, values

from ilc_pin.config.sections import MeasurementCfg
from ilc_pin.errors import IlcError, MeasuredDataError
from ilc_pin.io.alignment import align
from ilc_pin.io.logwriters import write_bag, write_csv, write_log, write_npz
from ilc_pin.io.measured import read_measured
from ilc_pin.io.recording import record
from ilc_pin.session.session import Session

pytestmark = pytest.mark.slow

EXAMPLES = int(os.environ.get("ILC_FUZZ_EXAMPLES", "150"))
FUZZ = settings(max_examples=EXAMPLES, deadline=None,
                derandomize=not os.environ.get("ILC_FUZZ_RANDOM"),
                suppress_health_check=[HealthCheck.too_slow,
                                       HealthCheck.function_scoped_fixture])
ROBOT_CONFIGS = Path(__file__).resolve().parent.parent / "configs" / "robot"

pieces = st.one_of(st.binary(max_size=16), st.sampled_from([
    b"\0" * 10_000, b"9" * 70_000, b"\n" * 50, b",,,", b"1e308", b"nan", b"-inf", b"1e-400",
    b"# command_t0: 5\n", b"# command_t0: x\n", b"t,q_joint1\n", b"\xff\xfe", b"\r"]))
edits = st.lists(st.tuples(st.sampled_from(["flip", "cut", "insert", "repeat"]),
                           st.floats(0, 1), pieces), min_size=1, max_size=4)


def mutated(data: bytes, changes: list[tuple[str, float, bytes]]) -> bytes:
    """data with each (kind, where in [0, 1], piece) change applied in order."""
    out = bytearray(data)
    for kind, where, piece in changes:
        i = min(int(where * len(out)), max(len(out) - 1, 0))
        if kind == "flip" and out:
            out[i:i + len(piece) or 1] = piece or bytes([out[i] ^ 0xFF])
        elif kind == "cut":
            del out[i:]
        elif kind == "insert":
            out[i:i] = piece
        else:
            out[i:i] = out[i:i + 4096]
    return bytes(out)


@pytest.fixture(scope="module")
def logs(tmp_path_factory) -> dict[str, Path]:
    """One real log of the planar arm's trial in each format (the bags' data file named)."""
    root = tmp_path_factory.mktemp("logs")
    log = record(planar_trial(), NAMES, velocity=True, effort=True, t0=1.7658e9, seed=0)
    mcap = write_bag(root / "mcap", log, "mcap", compress=True)
    return {"csv": write_csv(root / "t.csv", log), "npz": write_npz(root / "t.npz", log),
            "bag": write_bag(root / "t.bag", log, "ros1", compress=True),
            "mcap": next(mcap.glob("*.mcap"))}


def copy_of(source: Path, tmp: Path) -> Path:
    """A fresh copy of a log (a bag's whole folder), and the path of its data file in it."""
    if source.suffix == ".mcap":
        shutil.copytree(source.parent, tmp / "bag", dirs_exist_ok=True)
        return tmp / "bag" / source.name
    return Path(shutil.copy(source, tmp / source.name))


@FUZZ
@given(kind=st.sampled_from(["csv", "npz", "bag", "mcap"]), changes=edits,
       budget=st.sampled_from([64.0, 0.05]))
def test_a_mutated_log_is_read_and_aligned_or_refused(logs, tmp_path, kind, changes, budget):
    path = copy_of(logs[kind], tmp_path)
    path.write_bytes(mutated(logs[kind].read_bytes(), changes))
    trial = planar_trial()
    with time_limit(60):
        try:
            log = read_measured(path.parent if kind == "mcap" else path, NAMES, max_mb=budget)
            align(log, trial.t, trial.r[:, :2], MeasurementCfg(), q_pred=trial.q)
            event(f"{kind}: aligned")
        except MeasuredDataError as exc:
            message = str(exc)
            assert "\n" not in message and len(message) < 2000, message
            event(f"{kind}: refused: " + message.split(": ", 1)[-1][:40])


tokens = st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(repr), st.sampled_from([
    "1e308", "-1e308", "nan", "inf", "", " ", "1e-400", "0x10", "1,2", "abc", "1e6", "9" * 400,
    "\t", "1_000", "+0.5", "--1"]))


@FUZZ
@given(cells=st.lists(st.tuples(st.floats(0, 1), st.floats(0, 1), tokens), min_size=1,
                      max_size=5))
def test_a_csv_with_bad_values_is_read_and_aligned_or_refused(logs, tmp_path, cells):
    """Values replaced cell by cell (the reader's parse, its bounds and the resampling)."""
    lines = logs["csv"].read_text().splitlines()
    first = next(i for i, line in enumerate(lines) if line.startswith("t,")) + 1
    for row, col, token in cells:
        i = first + min(int(row * (len(lines) - first)), len(lines) - first - 1)
        values = lines[i].split(",")
        values[min(int(col * len(values)), len(values) - 1)] = token
        lines[i] = ",".join(values)
    path = tmp_path / "t.csv"
    path.write_text("\n".join(lines) + "\n")
    trial = planar_trial()
    with time_limit(60):
        try:
            log = read_measured(path, NAMES)
            align(log, trial.t, trial.r[:, :2], MeasurementCfg(), q_pred=trial.q)
            event("aligned")
        except MeasuredDataError as exc:
            assert "\n" not in str(exc) and len(str(exc)) < 2000, str(exc)
            event("refused: " + str(exc).split(": ", 1)[-1][:40])


# ---- session folders ----------------------------------------------------------------------

@pytest.fixture(scope="module")
def session_template(tmp_path_factory):
    """A 0.3 s UR5 session with one recorded trial and trial 1 pending, and trial 1's log."""
    root = tmp_path_factory.mktemp("session")
    data = yaml.safe_load((ROBOT_CONFIGS / "ur5_position_circle.yaml").read_text())
    data["time"] = {"dt": 0.002, "T": 0.3}
    cfg = root / "ur5.yaml"
    cfg.write_text(yaml.safe_dump(data, sort_keys=False))
    robot, directory = Robot(data), root / "s"
    Session(cfg, directory).step()
    first = write_log(root / "t0.csv", robot.play(directory / "command.npz")[1])
    Session(cfg, directory).step(first)
    second = write_log(root / "t1.csv", robot.play(directory / "command.npz")[1])
    return cfg, directory, second


def snapshot(directory: Path) -> dict[str, bytes]:
    return {str(p.relative_to(directory)): p.read_bytes()
            for p in sorted(directory.rglob("*")) if p.is_file() and p.name != ".lock"}


def json_paths(data: Any, prefix: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    found = []
    items = data.items() if isinstance(data, dict) else (
        enumerate(data) if isinstance(data, list) else ())
    for key, value in items:
        found.append(prefix + (key,))
        found += json_paths(value, prefix + (key,))
    return found


@st.composite
def session_damage(draw: st.DrawFn, files: list[str]) -> tuple[str, Any]:
    """("value", (json path index, new value or a deletion)), ("text", changes) of
    session.json, or (a file's damage, which file, changes)."""
    kind = draw(st.sampled_from(["value", "value", "text", "file"]))
    if kind == "value":
        return kind, (draw(st.floats(0, 1)), draw(st.one_of(st.just("<delete>"), values)))
    if kind == "text":
        return kind, draw(edits)
    how = draw(st.sampled_from(["bytes", "remove", "fifo", "device", "empty"]))
    return how, (draw(st.sampled_from(files)), draw(edits))


def damage(directory: Path, kind: str, detail: Any) -> None:
    state_path = directory / "session.json"
    if kind == "value":
        where, value = detail
        state = json.loads(state_path.read_text())
        options = json_paths(state)
        path = options[min(int(where * len(options)), len(options) - 1)]
        node = state
        for key in path[:-1]:
            node = node[key]
        if value == "<delete>":
            del node[path[-1]]
        else:
            node[path[-1]] = value
        state_path.write_text(json.dumps(state))
        return
    if kind == "text":
        state_path.write_bytes(mutated(state_path.read_bytes(), detail))
        return
    name, changes = detail
    target = directory / name
    if kind == "bytes":
        target.write_bytes(mutated(target.read_bytes(), changes))
    elif kind == "empty":
        target.write_bytes(b"")
    else:
        target.unlink()
        if kind == "fifo":
            os.mkfifo(target)
        elif kind == "device":
            target.symlink_to("/dev/zero")


def session_files(template: Path) -> list[str]:
    return sorted(str(p.relative_to(template)) for p in template.rglob("*")
                  if p.is_file() and p.name != ".lock")


def damaged_copy(template: Path, directory: Path, data: st.DataObject) -> Path:
    """A fresh copy of the session template at `directory` with one drawn damage."""
    shutil.rmtree(directory, ignore_errors=True)
    shutil.copytree(template, directory)
    damage(directory, *data.draw(session_damage(session_files(template))))
    return directory


@FUZZ
@given(data=st.data())
def test_a_step_on_a_mutated_session_records_or_refuses_it_unchanged(session_template,
                                                                     tmp_path, data):
    cfg, template, log = session_template
    directory = damaged_copy(template, tmp_path / "s", data)
    before = snapshot(directory)
    with time_limit(120):
        try:
            Session(cfg, directory).step(log)
            event("recorded")
        except IlcError as exc:
            event("refused: " + str(exc).split(": ", 1)[-1][:40])
            assert "\n" not in str(exc) and len(str(exc)) < 2000, str(exc)
            assert snapshot(directory) == before
            assert not (directory / ".pending").exists()


@settings(max_examples=max(4, EXAMPLES // 25), deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_step_on_a_mutated_session_exits_0_2_or_3_without_a_traceback(session_template,
                                                                      tmp_path, data):
    cfg, template, log = session_template
    directory = damaged_copy(template, tmp_path / "s", data)
    before = snapshot(directory)
    proc = subprocess.run([sys.executable, "-m", "ilc_pin", "step", str(cfg), "--session",
                           str(directory), "--measured", str(log)],
                          capture_output=True, text=True, timeout=180, check=False)
    assert proc.returncode in (0, 2, 3), proc.stderr
    assert "Traceback" not in proc.stderr, proc.stderr
    if proc.returncode == 2:
        assert proc.stderr.startswith("error: ") and proc.stderr.count("\n") == 1, proc.stderr
        assert snapshot(directory) == before
