"""External trials: `ilc-pin run` with the robot outside the process (`plant.type: external`).

Every trial goes through the learning session of `ilc-pin step` (`session.py`): the
session writes the command (after the safety gate), the robot plays it, the session reads
the measured trial (alignment, start-state check), records it, applies the stop rules and
learns the next command. The result folder is a session folder, so `ilc-pin step` can
continue it by hand, and `plot`, `view` and `export-html` read it as a run.

The robot is one of:

- a Python object (`plant.external.object: "module:attribute"`) with the protocol

      class Robot:
          def start(self, q0, v0): ...      # optional: bring the arm to the start state
          def play(self, command): ...      # play it; return the measured trial

  `command` is a `Command` (the arrays of command.npz, plus its path); `play` returns a
  `MeasuredLog`, a path to a measured file in a format `ilc-pin step` reads, or a mapping
  with t, q and optionally v, u (arrays in the model's joint order). An attribute without
  `play` that is callable (a class, a factory) is called with `plant.external.options`.
- a program (`plant.external.program: [...]`) run once per trial: it reads the command
  file (command.npz; command.csv beside it) and writes the measured file, within
  `timeout` seconds. "python" as the program's first word is the Python running ilc-pin.

A trial the robot side fails (an exception or a `sys.exit` in the robot code, also at
import; a non-zero exit, a timeout, no file, one that cannot be read, or one left as a
symbolic link) stops the run with stop reason `robot_failed` and the message in the
summary's `stop_detail`; every finished trial is kept, and `--resume` plays the pending
command again. A command the safety gate refuses stops the run with `refused`.

A program's stdout and stderr go to robot/trial_<i>.log: its last `LOG_TAIL` bytes (1 MiB;
a first line says how much was cut). When a trial is played again (`--resume`), the log of
the earlier attempt is kept as robot/trial_<i>.attempt_<k>.log (k = 1, 2, ...).
"""

from __future__ import annotations

import collections
import importlib
import json
import logging
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Mapping

import numpy as np

from ilc_pin import safe_fs
from ilc_pin.store import results
from ilc_pin.config.sections import Config, ExternalCfg
from ilc_pin.errors import ConfigError, IlcError, MeasuredDataError, ResultsError
from ilc_pin.loop import Progress

log = logging.getLogger(__name__)

#: Where the program's measured files and output logs go, inside the result folder.
ROBOT_DIR = "robot"
#: File name suffix of each measured format ("ros2": a ROS 2 bag folder).
SUFFIX = {"csv": ".csv", "npz": ".npz", "bag": ".bag", "ros2": ""}
#: Bytes of a robot program's output kept per attempt (its last ones, in
#: robot/trial_<i>.log): enough for any traceback or fault report, bounded whatever the
#: program prints (a program printing every sample of a 30-minute 1 kHz log writes ~100 MB).
LOG_TAIL = 1 << 20


class RobotFailed(IlcError):
    """The robot side failed a trial; the run stops with `robot_failed`."""


@dataclass(frozen=True)
class Command:
    """The command of one trial, as in command.npz: t (N,) [s]; command (N, nv) (torque
    [N m] or joint positions [rad], see `channel`); joint_names; q0, v0 (nv,) the start
    state; iteration; q_ref, v_ref (N+1, nv); Kp, Kv (nv, nv) the robot's own feedback
    gains; path: the command.npz file."""

    t: np.ndarray
    command: np.ndarray
    joint_names: tuple[str, ...]
    q0: np.ndarray
    v0: np.ndarray
    channel: str
    iteration: int
    q_ref: np.ndarray
    v_ref: np.ndarray
    Kp: np.ndarray
    Kv: np.ndarray
    path: Path

    @classmethod
    def load(cls, path: str | Path) -> "Command":
        with np.load(path) as z:
            return cls(z["t"], z["command"], tuple(str(n) for n in z["joint_names"]), z["q0"],
                       z["v0"], str(z["channel"]), int(z["iteration"]), z["q_ref"],
                       z["v_ref"], z["Kp"], z["Kv"], Path(path))


#: play(command) -> what `session.step` takes (a MeasuredLog or a file path)
Player = Callable[[Command], Any]


# ---- the two kinds of robot --------------------------------------------------------------

def object_player(cfg: ExternalCfg, joint_names: tuple[str, ...]) -> Player:
    """The player of `object: module:attribute`; ConfigError if it does not import or lacks
    the protocol."""
    assert cfg.object is not None
    module_name, attr = cfg.object.split(":")
    path = "'plant.external.object'"
    added = cfg.cwd is not None and cfg.cwd not in sys.path
    if added:
        sys.path.insert(0, str(cfg.cwd))  # a robot module next to the config imports
    try:
        module = importlib.import_module(module_name)
    except SystemExit as exc:  # the robot code ended itself: the robot side failed
        raise RobotFailed(f"{path}: importing module '{module_name}' called "
                          f"sys.exit({safe_fs.shown(repr(exc.code))}); the robot side ended "
                          "itself before the first trial (see its output above)") from None
    except Exception as exc:  # ImportError, or any error the module raises on import
        raise ConfigError(f"{path}: cannot import module '{module_name}': "
                          f"{type(exc).__name__}: {exc}. Give an importable module (on "
                          "PYTHONPATH or in the config's folder) as 'module:attribute'") from None
    finally:
        if added:
            sys.path.remove(str(cfg.cwd))
    target: Any = module
    for part in attr.split("."):
        if not hasattr(target, part):
            names = [n for n in dir(module) if not n.startswith("_")]
            raise ConfigError(f"{path}: module '{module_name}' has no attribute '{attr}'; "
                              f"it has: {', '.join(names) or '(nothing public)'}")
        target = getattr(target, part)
    if isinstance(target, type) or (callable(target)
                                    and not callable(getattr(target, "play", None))):
        try:
            target = target(**cfg.options)
        except SystemExit as exc:
            raise RobotFailed(f"{path}: calling {cfg.object}(**options) called "
                              f"sys.exit({safe_fs.shown(repr(exc.code))})") from None
        except Exception as exc:
            raise ConfigError(f"{path}: calling {cfg.object}(**options) failed: "
                              f"{type(exc).__name__}: {exc}") from None
    elif cfg.options:
        raise ConfigError(f"{path}: {cfg.object} is an object, not a class or factory; "
                          "remove 'options'")
    if not callable(getattr(target, "play", None)):
        raise ConfigError(f"{path}: {cfg.object} does not implement the robot protocol: it "
                          "needs a method play(command) returning the measured trial (and "
                          "optionally start(q0, v0)); see ilc_pin.session.external")
    robot = target

    def play(command: Command) -> Any:
        try:
            if callable(getattr(robot, "start", None)):
                robot.start(command.q0.copy(), command.v0.copy())
            out = robot.play(command)
        except SystemExit as exc:  # not this process's exit: the robot side failed
            raise RobotFailed(f"{cfg.object} called sys.exit({safe_fs.shown(repr(exc.code))}) "
                              f"in trial {command.iteration}") from None
        except Exception as exc:
            raise RobotFailed(f"{cfg.object} raised {type(exc).__name__} in trial "
                              f"{command.iteration}: {exc}") from exc
        return _measured(out, joint_names, f"{cfg.object}.play")
    return play


def _measured(out: Any, joint_names: tuple[str, ...], who: str) -> Any:
    from ilc_pin.io.measured import MeasuredLog, validated

    if isinstance(out, MeasuredLog):
        return out
    if isinstance(out, (str, os.PathLike)):
        return Path(out)
    if isinstance(out, Mapping) and "t" in out and "q" in out:
        try:
            arrays = {k: None if out.get(k) is None else np.asarray(out[k], float)
                      for k in ("t", "q", "v", "u")}
            return validated(MeasuredLog(arrays["t"], arrays["q"], arrays["v"], arrays["u"],
                                         joint_names, who, out.get("command_t0")))
        except IlcError as exc:
            raise RobotFailed(f"{who} returned an unusable trial: {exc}") from None
        except (TypeError, ValueError) as exc:
            raise RobotFailed(f"{who} returned arrays that are not numbers: {exc}") from None
    raise RobotFailed(f"{who} returned {type(out).__name__}; expected a MeasuredLog, the path "
                      "of a measured file, or a mapping with 't' and 'q' (and optionally 'v', "
                      "'u')")


def program_argv(cfg: ExternalCfg) -> list[str]:
    """The program's command line ('python' is this Python); ConfigError if not found."""
    assert cfg.program is not None
    argv = list(cfg.program)
    if argv[0] in ("python", "python3"):
        argv[0] = sys.executable
    exe = argv[0]
    where = Path(cfg.cwd or ".")
    found = shutil.which(exe) if os.sep not in exe else (
        exe if (where / exe).is_file() or Path(exe).is_file() else None)
    if found is None:
        raise ConfigError(f"'plant.external.program': '{exe}' is not a program on PATH nor a "
                          f"file (relative to {where}); give the robot program's command line, "
                          "e.g. [python, robot.py]")
    script = argv[1] if len(argv) > 1 and argv[0] == sys.executable else None
    if script is not None and script.endswith(".py") and not (where / script).is_file():
        raise ConfigError(f"'plant.external.program': the robot program {script} does not "
                          f"exist (relative to {where}); fix the path, or set "
                          "plant.external.cwd to the folder it is relative to")
    return argv


def program_player(cfg: ExternalCfg, out_dir: Path) -> Player:
    """The player of `program: [...]`: one run per trial, measured file in out_dir/robot/.

    Nothing is reached through a link: out_dir/robot must be a real folder, a file or link
    left at the measured file's name by an earlier, failed attempt is removed itself (a link,
    never what it points to), and a measured file the program leaves as a link is refused.
    The output log of an earlier attempt is kept as trial_<i>.attempt_<k>.log."""
    argv0 = program_argv(cfg)
    out_dir = Path(os.path.abspath(out_dir))  # absolute for the program; links not resolved
    robot_dir = out_dir / ROBOT_DIR

    def play(command: Command) -> Any:
        i = command.iteration
        safe_fs.folders(out_dir, robot_dir)
        measured = robot_dir / f"trial_{i:04d}{SUFFIX[cfg.measured_format]}"
        safe_fs.remove(measured, out_dir)  # an earlier, failed attempt's file is not this trial's
        fields = {"command": os.path.abspath(command.path), "measured": str(measured),
                  "iteration": str(i), "session": str(out_dir)}
        argv = [a.format(**fields) if "{" in a else a for a in argv0]
        if not any("{command}" in a or "{measured}" in a for a in argv0):
            argv += [fields["command"], fields["measured"]]
        env = os.environ | {"ILC_PIN_COMMAND": fields["command"],
                            "ILC_PIN_MEASURED": fields["measured"],
                            "ILC_PIN_ITERATION": fields["iteration"]}
        output = robot_dir / f"trial_{i:04d}.log"
        _keep_attempt(output, out_dir)
        _run(argv, env, cfg, output, i, out_dir)
        link = safe_fs.links_below(out_dir, measured)
        if link is not None:
            raise RobotFailed(f"the robot program left {link} as a symbolic link in trial {i}; "
                              "ilc-pin reads measured files in its result folder only as real "
                              f"files: the program must write the {cfg.measured_format} log "
                              f"itself at {measured} (output in {output})")
        if not measured.exists():
            raise RobotFailed(f"the robot program finished trial {i} but wrote no measured "
                              f"file {measured}; it must write the {cfg.measured_format} log "
                              f"there (output in {output})")
        return measured
    return play


def _keep_attempt(output: Path, root: Path) -> None:
    """Move the output log of an earlier attempt at this trial to <name>.attempt_<k>.log
    (k = 1, 2, ...), so a retried trial keeps the log that says why it failed."""
    if not os.path.lexists(output):
        return
    safe_fs.folders(root, output.parent, create=False)
    k = 1
    while os.path.lexists(kept := output.with_name(f"{output.stem}.attempt_{k}.log")):
        k += 1
    os.rename(output, kept)  # renames a link itself, never what it points to


def _run(argv: list[str], env: Mapping[str, str], cfg: ExternalCfg, output: Path,
         i: int, root: Path) -> None:
    """Run the program once; the last LOG_TAIL bytes of its stdout and stderr go to `output`.
    RobotFailed on a non-zero exit or past the timeout (then its whole process group is
    killed)."""
    try:
        proc = subprocess.Popen(argv, cwd=cfg.cwd, env=dict(env), stdin=subprocess.DEVNULL,
                                stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                start_new_session=True)
    except OSError as exc:
        raise RobotFailed(f"cannot start the robot program {safe_fs.shown(argv[0])}: "
                          f"{exc.strerror or exc}") from None
    tail = _Tail(proc)
    try:
        code = proc.wait(timeout=cfg.timeout)
    except subprocess.TimeoutExpired:
        _kill(proc)
        tail.save(output, root)
        raise RobotFailed(f"the robot program did not finish trial {i} within "
                          f"plant.external.timeout = {cfg.timeout:g} s and was stopped "
                          f"(output in {output})") from None
    except BaseException:  # Ctrl-C: do not leave the robot program running
        _kill(proc)
        tail.save(output, root)
        raise
    tail.save(output, root)
    if code != 0:
        last = tail.last_lines()
        raise RobotFailed(f"the robot program exited with code {code} in trial {i}"
                          + (f": {last}" if last else "") + f" (output in {output})")


class _Tail:
    """The last LOG_TAIL bytes a program writes to its stdout/stderr pipe, read by a
    thread (memory bounded whatever it writes)."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.chunks: collections.deque[bytes] = collections.deque()
        self.text = b""
        self.kept = self.total = 0
        self.stream = proc.stdout
        self.lock = threading.Lock()  # the reader may still append while data() copies
        self.thread = threading.Thread(target=self._read, daemon=True,
                                       name="ilc_pin-robot-output")
        self.thread.start()

    def _read(self) -> None:
        assert self.stream is not None
        while chunk := self.stream.read1(1 << 16):
            with self.lock:
                self.chunks.append(chunk)
                self.kept += len(chunk)
                self.total += len(chunk)
                while self.kept - len(self.chunks[0]) >= LOG_TAIL:
                    self.kept -= len(self.chunks.popleft())

    def data(self) -> bytes:
        # a grandchild that escaped the process group may hold the pipe: do not wait for it
        self.thread.join(timeout=5.0)
        with self.lock:
            data, total = b"".join(self.chunks)[-LOG_TAIL:], self.total
        if total > len(data):
            data = (f"[ilc-pin: the first {total - len(data)} bytes of {total} were cut; "
                    f"the last {len(data)} are kept]\n").encode() + data
        return data

    def save(self, output: Path, root: Path) -> None:
        """Write the kept tail to `output` (never through a link)."""
        self.text = self.data()
        try:
            safe_fs.write_bytes(output, self.text, root, fsync=False)
        except OSError as exc:
            log.warning("cannot write the robot program's output to %s: %s", output, exc)

    def last_lines(self, lines: int = 3) -> str:
        text = self.text.decode(errors="replace").strip().splitlines()
        return safe_fs.shown(" | ".join(text[-lines:]))


def _kill(proc: subprocess.Popen) -> None:
    try:
        os.killpg(proc.pid, signal.SIGKILL)  # the group this run started for the program
    except ProcessLookupError:
        pass
    proc.wait()


# ---- the loop -----------------------------------------------------------------------------

def run_external(cfg: Config, out_dir: Path, resume: bool = False,
                 on_trial: Callable[[Progress], None] | None = None,
                 player: Player | None = None) -> dict[str, Any]:
    """Learn with every trial played by the external robot of `cfg.plant.external` (or by
    `player`); returns the summary (also in out_dir/summary.json)."""
    from ilc_pin.store.lock import LOCK_NAME  # an empty lock file is no run
    from ilc_pin.session.session import MARK, SESSION_FILE, Session

    out_dir = Path(out_dir)
    if out_dir.exists() and any(p.name != LOCK_NAME for p in out_dir.iterdir()) and not resume:
        raise ResultsError(f"{out_dir} already holds a run; continue it with --resume or "
                           "choose another --out folder")
    session = Session(cfg, out_dir)
    names = tuple(session.names)
    if player is None:
        ext = cfg.plant.external
        assert ext is not None
        try:
            player = (object_player(ext, names) if ext.object is not None
                      else program_player(ext, out_dir))
        except RobotFailed as exc:  # the robot code ended itself on import
            return _stop(session, out_dir, "robot_failed", str(exc))
    start = time.perf_counter()
    first = session.step()
    if first.refused:
        return _stop(session, out_dir, "refused", first.verdict.line() if first.verdict else "")
    if not (out_dir / SESSION_FILE).is_file():
        raise ResultsError(f"{out_dir}: the session did not start")
    while (out_dir / "command.npz").is_file():
        command = Command.load(out_dir / "command.npz")
        try:
            measured = _as_file(player(command), out_dir, command.iteration)
            step = session.step(measured)
        except RobotFailed as exc:
            return _stop(session, out_dir, "robot_failed", str(exc))
        except MeasuredDataError as exc:  # the measured file cannot be read or does not fit
            return _stop(session, out_dir, "robot_failed",
                         f"the measured trial {command.iteration} is unusable: {exc}")
        if step.trial is not None and on_trial is not None:
            on_trial(Progress(step.trial, float("nan") if step.best_J is None else step.best_J,
                              time.perf_counter() - start, step.trial.phase,
                              MARK.strip() if step.from_motion else ""))
        if step.hint is not None:
            log.warning("%s", step.hint)
        if step.refused:
            why = step.verdict.line() if step.verdict else "; ".join(step.lines())
            return _stop(session, out_dir, "refused", (
                f"{why}. Trial {command.iteration} was played but not recorded (a refused step "
                f"writes nothing); its log is {measured}. Record it with a clipped next command "
                f"(`ilc-pin step CONFIG --session {out_dir} --measured {measured} --clip`), "
                "then continue with --resume"))
    return _read_summary(out_dir)


def _as_file(measured: Any, out_dir: Path, i: int) -> Path:
    """A log the robot object returned, written to out_dir/robot/trial_<i>.npz (as a
    program would), so the session keeps its file and hash; a path stays as it is."""
    if isinstance(measured, Path):
        return measured
    from ilc_pin.io.logwriters import write_npz

    path = safe_fs.check_path(out_dir / ROBOT_DIR / f"trial_{i:04d}.npz", out_dir)
    return write_npz(path, measured)


def _read_summary(out_dir: Path) -> dict[str, Any]:
    return dict(json.loads((out_dir / "summary.json").read_text()))


def _stop(session: Any, out_dir: Path, reason: str, detail: str) -> dict[str, Any]:
    """Write the summary of a run stopped by the robot side or the safety gate; the
    session itself (its trials and pending command) is unchanged, so --resume continues."""
    from ilc_pin.session.session import SESSION_FILE, relative_to

    trials = [results.read_trial(p) for p in results.list_trials(out_dir)]
    if trials:
        try:
            state = json.loads((out_dir / SESSION_FILE).read_text())
        except (OSError, ValueError):
            state = None
        summary = session.loop.summary(trials, reason, detail) | {
            "session": True, "J_relative_to": relative_to(state)}
    else:
        summary = {"iterations": 0, "J": [], "stop_reason": reason, "converged": False,
                   "best_J": None, "best_trial": None, "phases": [], "stop_detail": detail,
                   "session": True}
    results.write_json(out_dir / "summary.json", summary)
    log.warning("run stopped (%s): %s", reason, detail)
    return summary
