"""The state of a learning session on disk, checked whole before a step uses any of it.

A session folder (`ilc_pin.session.session`) is the learner's memory between trials on a
real robot: if it was damaged or edited, learning from it would command the robot from a
history that is not the one it played. So before a step reads anything, the session checks
(`check_state`, `check_config_file`, `check_commands`):

- session.json: a regular file of valid JSON (no NaN), an object with the keys of its
  format, `pending` the next trial's index (or null once stopped), one entry per trial and
  per command, in order, every J finite or null;
- the format: `ilc_pin session 2` (this version) or `ilc_pin session 1` (before hashes);
  any other is a session of another version of ilc_pin and is refused;
- config.yaml: a regular text file holding a mapping, byte-identical to the one the
  session was started with (its sha256 is `config_sha256` in session.json);
- every command file commands/command_<i>.npz: present, a readable archive with a finite
  `command` of shape (N, nv), and byte-identical to the one written (its sha256 is in the
  command's entry); command.npz, the copy the robot plays, holds the pending command.

A format-1 session (written before the hashes) has no hashes to compare: its files are
checked for structure only, and the next step writes format 2 with the hashes of
config.yaml and of every command file as they are then (trust on first use).

Any problem is a `SessionError` naming the file and what to do; nothing is changed.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import stat
from pathlib import Path
from typing import Any

import numpy as np

from ilc_pin.errors import IlcError, cut

SESSION_FILE = "session.json"
FORMAT = "ilc_pin session 2"
#: Sessions written before the hashes: checked for structure, upgraded by the next step.
LEGACY_FORMATS = ("ilc_pin session 1",)
#: The largest session.json / config.yaml read [bytes] (a long session's is some 100 kB).
MAX_STATE_BYTES = 64 * 1024 * 1024


class SessionError(IlcError):
    """A session folder cannot be used as asked (another config, not started, stopped,
    damaged or edited)."""


def sha256_bytes(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def read_regular(path: Path, what: str, limit: int = MAX_STATE_BYTES) -> bytes:
    """The bytes of `path` if it is a regular file (not a link, FIFO or device) of at most
    `limit` bytes; SessionError otherwise."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_NOFOLLOW | os.O_CLOEXEC)
    except FileNotFoundError:
        raise SessionError(f"{cut(path, 160)} is missing: {what}") from None
    except OSError as exc:
        raise SessionError(f"cannot read {cut(path, 160)} ({exc.strerror or exc}): "
                           f"{what}") from None
    with os.fdopen(fd, "rb") as f:
        st = os.fstat(f.fileno())
        if not stat.S_ISREG(st.st_mode):
            raise SessionError(f"{cut(path, 160)} is not a regular file: {what}")
        if st.st_size > limit:
            raise SessionError(f"{cut(path, 160)} is {st.st_size / 1e6:.1f} MB, more than a "
                               f"session file can be ({limit / 1e6:g} MB): {what}")
        return f.read(limit + 1)


def _no_constant(name: str) -> float:
    raise ValueError(f"{name} is not a JSON number")


def read_state(directory: Path) -> Any:
    """The parsed session.json (any JSON value; `check_state` says if it is a session)."""
    path = directory / SESSION_FILE
    fix = _restore(directory)
    data = read_regular(path, fix)
    try:
        return json.loads(data.decode("utf-8"), parse_constant=_no_constant)
    except (ValueError, UnicodeDecodeError, RecursionError) as exc:
        raise SessionError(f"{cut(path, 160)} is not valid JSON "
                           f"({cut(' '.join(str(exc).split()), 160)}): {fix}") from None


def _restore(directory: Path) -> str:
    return (f"the session in {cut(directory, 160)} is damaged; restore the folder from a "
            "backup, or start a new session in another folder")


def _fail(directory: Path, what: str) -> SessionError:
    return SessionError(f"{cut(directory / SESSION_FILE, 160)}: {what}; {_restore(directory)}")


def _is_int(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


def _is_hash(x: Any) -> bool:
    return isinstance(x, str) and len(x) == 64 and all(c in "0123456789abcdef" for c in x)


def check_state(directory: Path, state: Any, channel: str) -> dict[str, Any]:
    """`state` if it is a well-formed session.json of this version (or a legacy one) for a
    session of `channel`; SessionError naming the first problem otherwise."""
    if not isinstance(state, dict):
        raise _fail(directory, f"it holds a JSON {type(state).__name__}, not a session "
                    "(an object with format, pending, trials and commands)")
    if "format" not in state:
        raise _fail(directory, "it has no 'format' (a session.json says which format it is)")
    fmt = state.get("format")
    if fmt != FORMAT and fmt not in LEGACY_FORMATS:
        raise SessionError(
            f"{cut(directory / SESSION_FILE, 160)}: the session format is {cut(repr(fmt))}, "
            f"this ilc_pin reads '{FORMAT}' (and {', '.join(map(repr, LEGACY_FORMATS))}): the "
            "session was written by another version of ilc_pin (or edited); continue it "
            "with that version, or start a new session in another folder")
    legacy = fmt in LEGACY_FORMATS
    keys = {"format", "channel", "pending", "stop_reason", "trials", "commands"}
    missing = sorted(keys - set(state))
    if missing:
        raise _fail(directory, f"it has no {', '.join(missing)}")
    if state["channel"] != channel:
        raise _fail(directory, f"its channel is {cut(repr(state['channel']))}, the config's "
                    f"is '{channel}'")
    if not isinstance(state["stop_reason"], (str, type(None))):
        raise _fail(directory, "'stop_reason' must be a text or null")
    trials, commands = state["trials"], state["commands"]
    if not isinstance(trials, list) or not isinstance(commands, list):
        raise _fail(directory, "'trials' and 'commands' must be lists")
    for i, entry in enumerate(trials):
        _check_trial_entry(directory, i, entry)
    for i, entry in enumerate(commands):
        _check_command_entry(directory, i, entry, legacy)
    pending = state["pending"]
    if pending is None:
        if len(commands) != len(trials):
            raise _fail(directory, f"no command is pending (pending: null) but it lists "
                        f"{len(commands)} commands for {len(trials)} trials")
    elif not _is_int(pending) or pending != len(trials) or len(commands) != pending + 1:
        raise _fail(directory, f"'pending' is {cut(repr(pending))}; with {len(trials)} "
                    f"recorded trials and {len(commands)} commands it must be {len(trials)} "
                    "(the next trial's index, its command the last one) or null")
    if not legacy and not _is_hash(state.get("config_sha256")):
        raise _fail(directory, "'config_sha256' (the hash of config.yaml) is missing or not "
                    "a sha256")
    return state


def _check_trial_entry(directory: Path, i: int, entry: Any) -> None:
    where = f"trials[{i}]"
    if not isinstance(entry, dict) or entry.get("index") != i or not _is_int(entry["index"]):
        raise _fail(directory, f"'{where}' must be the record of trial {i} (with index {i})")
    J = entry.get("J")
    if J is not None and not (isinstance(J, (int, float)) and not isinstance(J, bool)
                              and math.isfinite(J)):
        raise _fail(directory, f"'{where}.J' is {cut(repr(J))}; a trial's J is a finite "
                    "number, or null for a diverged trial")
    measured = entry.get("measured")
    if not isinstance(measured, dict) or not isinstance(measured.get("name"), str) or (
            measured.get("sha256") is not None and not _is_hash(measured.get("sha256"))):
        raise _fail(directory, f"'{where}.measured' must name the measured file and its "
                    "sha256")


def _check_command_entry(directory: Path, i: int, entry: Any, legacy: bool) -> None:
    where = f"commands[{i}]"
    want = f"commands/command_{i:04d}.npz"
    if (not isinstance(entry, dict) or entry.get("iteration") != i
            or not _is_int(entry["iteration"]) or entry.get("file") != want):
        raise _fail(directory, f"'{where}' must be the command of trial {i} (iteration {i}, "
                    f"file {want})")
    if not isinstance(entry.get("phase"), str):
        raise _fail(directory, f"'{where}.phase' must be a phase name")
    if entry.get("purpose", "learning") not in ("learning", "probe"):
        raise _fail(directory, f"'{where}.purpose' must be 'learning' or 'probe' (a probe "
                    "trial of model-free ILC)")
    if not legacy and not _is_hash(entry.get("sha256")):
        raise _fail(directory, f"'{where}.sha256' (the hash of {want}) is missing or not a "
                    "sha256")


def check_config_file(directory: Path, state: dict[str, Any]) -> bytes:
    """config.yaml's bytes, checked: a regular text file, the one the session was started
    with (by its hash; a legacy session has none)."""
    path = directory / "config.yaml"
    data = read_regular(path, _restore(directory))
    expected = state.get("config_sha256")
    if expected is not None and sha256_bytes(data) != expected:
        raise SessionError(
            f"{cut(path, 160)} was changed after the session started (its sha256 differs from "
            "the one in session.json): the trials so far were learned with the config it "
            "held. Restore it (from a backup or version control), or start a new session "
            "in another folder for the new config")
    try:
        data.decode("utf-8")
    except UnicodeDecodeError:
        raise SessionError(f"{cut(path, 160)} is not text: {_restore(directory)}") from None
    return data


def check_commands(directory: Path, state: dict[str, Any], shape: tuple[int, int]
                   ) -> None:
    """Every command file present, readable, of `shape` (N, nv), finite, unchanged; and
    command.npz, when a command is pending, the pending one."""
    for entry in state["commands"]:
        path = directory / entry["file"]
        data = read_regular(path, f"the command of trial {entry['iteration']} is lost; "
                            + _restore(directory))
        _check_hash(path, data, entry.get("sha256"), directory)
        _check_command_array(path, data, shape, directory)
    pending = state["pending"]
    if pending is not None and state["commands"][pending].get("sha256") is not None:
        path = directory / "command.npz"
        data = read_regular(path, f"it is the command to play for trial {pending}; copy "
                            f"commands/command_{pending:04d}.npz to it")
        if sha256_bytes(data) != state["commands"][pending]["sha256"]:
            raise SessionError(
                f"{cut(path, 160)} is not the command the session wrote for trial {pending} "
                f"(its sha256 differs from commands/command_{pending:04d}.npz): a trial "
                "played with another command cannot be learned from. Copy "
                f"commands/command_{pending:04d}.npz to command.npz, play it and record "
                "that trial")


def _check_hash(path: Path, data: bytes, expected: str | None, directory: Path) -> None:
    if expected is not None and sha256_bytes(data) != expected:
        raise SessionError(
            f"{cut(path, 160)} is not the file the session wrote (its sha256 differs from the "
            "one in session.json): it was replaced or edited, so the learner would not know "
            f"what the robot played. {_restore(directory).capitalize()}")


def _check_command_array(path: Path, data: bytes, shape: tuple[int, int],
                         directory: Path) -> None:
    import io
    import zipfile

    try:
        with np.load(io.BytesIO(data), allow_pickle=False) as z:
            command = z["command"]
    except (ValueError, OSError, KeyError, EOFError, zipfile.BadZipFile) as exc:
        raise SessionError(f"{cut(path, 160)} cannot be read as a command "
                           f"({cut(type(exc).__name__ + ': ' + str(exc), 120)}): "
                           f"{_restore(directory)}") from None
    if command.shape != shape or command.dtype.kind != "f" or not np.isfinite(command).all():
        raise SessionError(f"{cut(path, 160)}: its command is {command.dtype} of shape "
                           f"{command.shape}, expected finite floats of shape {shape}: "
                           f"{_restore(directory)}")
