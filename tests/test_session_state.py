"""A damaged or edited session folder: every damage is a one-paragraph error (exit 2), the
folder stays byte-identical and no .pending/ is left; a legacy session (no hashes) is
accepted and upgraded."""

from __future__ import annotations

import json
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml
from robot_loop import Robot

from ilc_pin.cli import main
from ilc_pin.io.logwriters import write_log
from ilc_pin.session.state import FORMAT

pytestmark = pytest.mark.slow  # the session is played and recorded once, then copied

ROBOT_CONFIGS = Path(__file__).resolve().parent.parent / "configs" / "robot"


def snapshot(directory: Path) -> dict[str, bytes]:
    return {str(p.relative_to(directory)): p.read_bytes()
            for p in sorted(directory.rglob("*")) if p.is_file() and p.name != ".lock"}


@pytest.fixture(scope="module")
def template(tmp_path_factory):
    """A 0.5 s UR5 session with one recorded trial and the command of trial 1 pending, and
    the log of trial 1 (as the robot played it)."""
    root = tmp_path_factory.mktemp("session")
    data = yaml.safe_load((ROBOT_CONFIGS / "ur5_position_circle.yaml").read_text())
    data["time"] = {"dt": 0.001, "T": 0.5}
    cfg = root / "ur5.yaml"
    cfg.write_text(yaml.safe_dump(data, sort_keys=False))
    robot, directory = Robot(data), root / "s"
    assert main(["step", str(cfg), "--session", str(directory)]) == 0
    first = write_log(root / "t0.csv", robot.play(directory / "command.npz")[1])
    assert main(["step", str(cfg), "--session", str(directory), "--measured", str(first)]) == 0
    second = write_log(root / "t1.csv", robot.play(directory / "command.npz")[1])
    return cfg, directory, second


@pytest.fixture
def session(template, tmp_path):
    cfg, directory, log = template
    copy = tmp_path / "s"
    shutil.copytree(directory, copy)
    return cfg, copy, log


def edit_state(directory: Path, change) -> None:
    path = directory / "session.json"
    state = json.loads(path.read_text())
    path.write_text(json.dumps(change(state), allow_nan=True))


def truncate(path: Path) -> None:
    path.write_bytes(path.read_bytes()[:100])


def swap_command(directory: Path) -> None:
    c = directory / "commands"
    (c / "command_0001.npz").write_bytes((c / "command_0000.npz").read_bytes())


DAMAGE = {
    "session.json is a list": (lambda d: (d / "session.json").write_text("[]"),
                               "a JSON list, not a session"),
    "session.json is empty": (lambda d: (d / "session.json").write_text("{}"),
                              "it has no 'format'"),
    "session.json not JSON": (lambda d: (d / "session.json").write_text("{\"format\": "),
                              "not valid JSON"),
    "pending 5": (lambda d: edit_state(d, lambda s: s | {"pending": 5}), "'pending' is 5"),
    "pending -1": (lambda d: edit_state(d, lambda s: s | {"pending": -1}), "'pending' is -1"),
    "pending x": (lambda d: edit_state(d, lambda s: s | {"pending": "x"}), "'pending' is 'x'"),
    "pending true": (lambda d: edit_state(d, lambda s: s | {"pending": True}),
                     "'pending' is True"),
    "J NaN": (lambda d: edit_state(d, lambda s: s | {"trials": [s["trials"][0] | {
        "J": float("nan")}]}), "not valid JSON (NaN is not a JSON number)"),
    "J text": (lambda d: edit_state(d, lambda s: s | {"trials": [s["trials"][0] | {
        "J": "small"}]}), "'trials[0].J' is 'small'"),
    "format of another version": (lambda d: edit_state(d, lambda s: s | {
        "format": "ilc_pin session 9"}), "written by another version of ilc_pin"),
    "commands/ missing": (lambda d: shutil.rmtree(d / "commands"),
                          "command_0000.npz is missing"),
    "one command missing": (lambda d: (d / "commands" / "command_0001.npz").unlink(),
                            "command_0001.npz is missing"),
    "one command truncated": (lambda d: truncate(d / "commands" / "command_0000.npz"),
                              "command_0000.npz is not the file the session wrote"),
    "a command swapped for another": (swap_command,
                                      "command_0001.npz is not the file the session wrote"),
    "command.npz swapped": (lambda d: (d / "command.npz").write_bytes(
        (d / "commands" / "command_0000.npz").read_bytes()),
        "command.npz is not the command the session wrote for trial 1"),
    "config.yaml missing": (lambda d: (d / "config.yaml").unlink(), "config.yaml is missing"),
    "config.yaml not text": (lambda d: (d / "config.yaml").write_bytes(bytes(range(256))),
                             "config.yaml was changed after the session started"),
    "config.yaml edited": (lambda d: (d / "config.yaml").write_text(
        (d / "config.yaml").read_text() + "# tuned\n"), "config.yaml was changed"),
    "session.json a FIFO": (lambda d: ((d / "session.json").unlink(),
                                       os.mkfifo(d / "session.json")),
                            "session.json is not a regular file"),
    "trial file truncated": (lambda d: truncate(d / "trials" / "trial_0000.npz"),
                             "trial_0000.npz"),
    "manifest damaged": (lambda d: ((d / ".pending").mkdir(), (d / ".pending" / "manifest.json")
                                    .write_text("{\"ops\": [[\"delete\", \"../../x\"]]}")),
                         "lists operations a step does not make"),
}


@pytest.mark.parametrize("damage", sorted(DAMAGE))
def test_a_damaged_session_is_one_paragraph_error_and_stays_unchanged(session, capsys,
                                                                      damage):
    cfg, directory, log = session
    change, message = DAMAGE[damage]
    change(directory)
    had_pending = (directory / ".pending").exists()
    before = snapshot(directory) if damage != "session.json a FIFO" else None
    capsys.readouterr()
    # without --measured a step only reports the pending command: it reads no trial file
    reads = [["--measured", str(log)]] + ([[]] if "trial" not in damage else [])
    for args in reads:
        code = main(["step", str(cfg), "--session", str(directory), *args])
        err = capsys.readouterr().err
        assert code == 2, err
        assert message in err and "Traceback" not in err, err
        assert err.count("\n") == 1 and len(err) < 1200, err
        if before is not None:
            assert snapshot(directory) == before
        assert (directory / ".pending").exists() == had_pending


def test_an_intact_session_records_the_trial_and_hashes_the_new_command(session, capsys):
    cfg, directory, log = session
    assert main(["step", str(cfg), "--session", str(directory), "--measured", str(log)]) == 0
    state = json.loads((directory / "session.json").read_text())
    assert state["format"] == FORMAT and state["pending"] == 2
    import hashlib
    for entry in state["commands"]:
        assert entry["sha256"] == hashlib.sha256((directory / entry["file"]).read_bytes()
                                                 ).hexdigest()
    assert (directory / "command.npz").read_bytes() == (
        directory / "commands" / "command_0002.npz").read_bytes()


def test_a_legacy_session_without_hashes_is_accepted_and_upgraded(session, capsys):
    """Format 1 (before the hashes): structure checked, the hashes of the files as they are
    recorded by the next step (trust on first use), which writes format 2."""
    cfg, directory, log = session

    def legacy(state):
        state = {k: v for k, v in state.items() if k != "config_sha256"}
        state["commands"] = [{k: v for k, v in c.items() if k != "sha256"}
                             for c in state["commands"]]
        return state | {"format": "ilc_pin session 1"}

    edit_state(directory, legacy)
    config_bytes = (directory / "config.yaml").read_bytes()
    assert main(["step", str(cfg), "--session", str(directory), "--measured", str(log)]) == 0
    state = json.loads((directory / "session.json").read_text())
    assert state["format"] == FORMAT
    import hashlib
    assert state["config_sha256"] == hashlib.sha256(config_bytes).hexdigest()
    assert all(len(c["sha256"]) == 64 for c in state["commands"])
    with np.load(directory / "commands" / "command_0002.npz") as z:
        assert int(z["iteration"]) == 2
