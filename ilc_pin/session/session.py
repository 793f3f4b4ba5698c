"""A learning session on a real robot: recorded trial in, next command out (`ilc-pin step`).

    session = Session("configs/robot/ur5_position_circle.yaml", "sessions/ur5")
    session.step()                       # the first command: zero, initial_u_ff or --seed
    # ... the robot plays DIR/command.npz, the trial is recorded to trial0.csv ...
    result = session.step("trial0.csv")  # record it, learn, write the next command

A session folder has the format of a run folder (config.yaml, summary.json, trials/), so
`plot`, `compare`, `view` and `export-html` read it unchanged, and also:

    DIR/command.npz, command.csv   the command to play next (absent when none is due)
    DIR/command_<R>hz.npz, .csv    the same resampled to a controller rate (--rate R)
    DIR/commands/command_<i>.npz   every command written, i = the trial it is for (+ .csv)
    DIR/measured/trial_<i>.<ext>   a copy of each raw measured file
    DIR/session.json               per command its source and safety verdict; per trial
                                   the measured file (name, sha256), its alignment and
                                   start-state error; the pending command
    DIR/cache/norm_optimal_*.npz   the frozen linearization of `linearize: prediction`
                                   predicted from the first command, a --seed one too
                                   (`linearization_cache.py`; safe to delete)

Trials recorded from logs go through the same learner as simulated ones: the measured log
is aligned and turned into a `Trial` (`source.MeasuredTrials`), then the learning loop's
own `decide` (stop rules) and `next_trial` (every configured law on the measured error;
norm-optimal ILC on its frozen linearization, `linearize: prediction`, or linearised
along the measured trajectory, `last_trial`; or the next probe of model-free ILC, whose
command says `purpose: probe`) run on the session's trials, and the safety gate
(`safety.py`) checks the prediction of every command, probes too, before anything is
written.

Crash safety: a step computes everything first, then stages every file it writes under
DIR/.pending/, writes DIR/.pending/manifest.json (the commit point) and only then moves
the files into place. Opening a session finishes a committed step (roll forward) or
discards an uncommitted one, so a step interrupted at any point leaves the session as
before the step or as after it, never half-way. A refused step writes nothing.
"""

from __future__ import annotations

import dataclasses
import io
import json
import logging
import os
import re
import shutil
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Self

import numpy as np

from ilc_pin import safe_fs
from ilc_pin.config.safe_yaml import YamlError, dump_yaml, read_yaml
from ilc_pin.config.sections import Config, load_config, parse_config
from ilc_pin.errors import IlcError, LinearizationError, ResultsError, SolverError, cut
from ilc_pin.experiment import Experiment, build_experiment
from ilc_pin.session.safety import SafetyGate, Verdict, start_check
from ilc_pin.session.sources import MeasuredTrials
from ilc_pin.session.state import (
    FORMAT,
    LEGACY_FORMATS,
    SESSION_FILE,
    SessionError,
    check_commands,
    check_config_file,
    check_state,
    read_regular,
    read_state,
    sha256_bytes,
)
from ilc_pin.sim.channel import Channel, robot_gains
from ilc_pin.store import results
from ilc_pin.store.linearization_cache import LinearizationCache
from ilc_pin.store.lock import folder_lock
from ilc_pin.trial import MOTION_MARK, Trial

__all__ = ["FORMAT", "SESSION_FILE", "Session", "SessionError", "StepResult", "load_session",
           "recover"]

log = logging.getLogger(__name__)

PENDING = ".pending"


@dataclass
class StepResult:
    """What one step did. trial: the measured trial recorded (None for the first command);
    stop_reason: the stop rule's verdict after it (None: keep learning); verdict: the
    safety verdict of the next command (None when none was due); command: the file written
    (None: no command); iteration: the trial the command is for."""

    directory: Path
    trial: Trial | None = None
    measured: str | None = None
    best_J: float | None = None
    best_trial: int | None = None
    stop_reason: str | None = None
    verdict: Verdict | None = None
    command: Path | None = None
    iteration: int | None = None
    extra_files: list[Path] = field(default_factory=list)
    alignment: dict[str, Any] | None = None
    warnings: list[str] = field(default_factory=list)
    refused_start: str | None = None
    source: str | None = None
    unchanged: bool = False
    from_motion: bool = False
    best_from_motion: bool = False
    hint: str | None = None
    purpose: str = "learning"

    @property
    def refused(self) -> bool:
        """True when the step was refused by the safety gate (exit code 3); nothing written."""
        return self.refused_start is not None or (self.verdict is not None
                                                  and not self.verdict.ok)

    def lines(self) -> list[str]:
        out: list[str] = []
        if self.trial is not None:
            best = ("" if self.best_trial is None else
                    f"; best J = {_fmt(self.best_J)}{_mark(self.best_from_motion)} "
                    f"(trial {self.best_trial})")
            probe = " (probe)" if self.trial.purpose == "probe" else ""
            out.append(f"trial {self.trial.index}{probe} ({self.measured}): J = "
                       f"{_fmt(self.trial.J)} "
                       f"rad^2{_mark(self.from_motion)}{best}")
            if self.alignment:
                out.append("alignment: " + _alignment_text(self.alignment))
        out += [f"warning: {w}" for w in self.warnings]
        if self.hint is not None:
            out.append(f"note: {self.hint}")
        if self.refused_start is not None:
            out.append(f"safety: REFUSED, nothing recorded: {self.refused_start}")
            return out
        if self.trial is not None:
            reason = self.stop_reason
            if reason is not None and self.from_motion and reason != "diverged":
                reason += f" (on J{MARK})"
            if self.stop_reason is None:
                out.append("stop rule: keep learning")
            elif self.command is None and self.verdict is None:
                out.append(f"stop rule: {reason}: no new command written"
                           + (" (--force-next writes one)" if self.stop_reason != "diverged"
                              else ""))
            else:
                out.append(f"stop rule: {reason}; a next command was asked for")
        if self.verdict is not None:
            out.append(self.verdict.line())
        elif self.trial is not None:
            out.append("safety: no command due, nothing to check")
        if self.command is not None:
            also = ", ".join(p.name for p in self.extra_files)
            out.append(f"command for trial {self.iteration}"
                       + (" (a probe trial of model-free ILC: play it like any other)"
                          if self.purpose == "probe" else "")
                       + (f" ({self.source})" if self.source else "")
                       + f": {self.command}" + (f" (also {also})" if also else ""))
        elif self.unchanged and self.iteration is not None:
            out.append(f"the command for trial {self.iteration} is pending: "
                       f"{self.directory / 'command.npz'}; play it and record the trial")
        return out


#: The mark on every J relative to a start found from the motion (`Alignment.start_from_motion`).
MARK = " " + MOTION_MARK
#: Said once per session, at the first trial so marked.
START_HINT = (
    "J is relative to a start found from the motion: the log does not say when the command "
    "started, so the trial was read where its motion matches the learner's prediction best, "
    "which hides any lag of the arm or the logger (J can be optimistic; the arm's own J may "
    "be larger). To get the arm's J, give the command's start: command stamps in the log "
    "(CSV: a first line '# command_t0: <log time [s]>'; NPZ: an array command_t0; a bag: a "
    "/ilc_pin/command_start message), or measurement.start: <the command's start on the "
    "log's clock [s]> (0 when the log's stamps are the trial's own clock), and the logger's "
    "lag behind the arm from the robot's documentation as measurement.latency [s] (see "
    "docs/guide/measurement-timing.md)")
DELAY_HINT = (
    "J is relative to a start found from the motion: measurement.compensate_delay reads the "
    "log at the delay estimated from the motion, which hides any lag of the arm. If the "
    "delay is the logger's alone, give it as measurement.latency [s] (from the robot's "
    "documentation) instead (see docs/guide/measurement-timing.md)")

LATENCY_HINT = (
    "the log lags the command by {delay:.3g} ms in trial {index} (estimated against the "
    "learner's prediction of the trial, so it includes what the model gets wrong of the "
    "arm's own lag); J is read at the log's stamps, so a lag of the logger behind the arm "
    "stays in J and, once learned, hides there (the arm leads by it). Give the logger's lag "
    "from the robot's documentation as measurement.latency [s] (0 if it has none; either "
    "silences this note; see docs/guide/measurement-timing.md)")


def _mark(from_motion: bool) -> str:
    return f" ({MARK.strip()})" if from_motion else ""


def _sets(overrides: Any) -> str:
    return " ".join(overrides) if overrides else "(none)"


def _fmt(x: float | None) -> str:
    return "not finite" if x is None or not np.isfinite(x) else f"{x:.4e}"


def _short(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.6f}" if abs(v) >= 1e4 else f"{v:.6g}"
    return str(v)


def _alignment_text(a: dict[str, Any]) -> str:
    """One line: where the trial starts in the log, the delay, the log rate, velocity."""
    known = {"start", "method", "delay", "delay_compensated", "log_rate_hz", "velocity"}
    if not known <= set(a):
        return ", ".join(f"{k} = {_short(v)}" for k, v in a.items())
    delay = ("delay included in the start found" if a.get("delay_identified") is False else
             f"delay {1e3 * float(a['delay']):.2f} ms "
             f"({'compensated' if a['delay_compensated'] else 'not compensated'})")
    text = (f"trial starts at log time {_short(float(a['start']))} s ({a['method']}), "
            f"{delay}, log {float(a['log_rate_hz']):.1f} Hz, velocity {a['velocity']}")
    if a.get("latency"):
        text += f", latency {1e3 * float(a['latency']):.3g} ms taken out"
    if a.get("residual_rms") is not None:
        text += f", RMS from q_ref {1e3 * float(a['residual_rms']):.3g} mrad"
    return text


# ---- the staged, committed write of one step --------------------------------------------

class _Transaction:
    """Files staged under DIR/.pending/<relative path>; `commit` writes the manifest (the
    commit point) and moves them into place; `recover` finishes or discards one. Used as a
    context manager: an error (an Exception) before the commit discards the staged files."""

    def __init__(self, directory: Path) -> None:
        self.dir = directory
        self.stage = directory / PENDING
        safe_fs.remove(self.stage, directory)  # a link there goes itself, not its target
        safe_fs.folders(directory, self.stage)
        self.ops: list[list[str]] = []
        self.committed = False

    def __enter__(self) -> Self:
        return self

    def __exit__(self, kind: type[BaseException] | None, *_: object) -> None:
        # an error discards the staged files; an interruption (Ctrl-C) leaves them for
        # `recover`, as a kill would
        if kind is not None and issubclass(kind, Exception) and not self.committed and \
                not (self.stage / "manifest.json").exists():
            shutil.rmtree(self.stage, ignore_errors=True)

    def path(self, rel: str) -> Path:
        """Where to stage the file that will be DIR/rel (its folder exists, real folders
        only; its final place is checked for links before anything is staged)."""
        try:
            safe_fs.folders(self.dir, (self.dir / rel).parent, create=False,
                            action="write into")
            safe_fs.refuse_link(self.dir / rel)
        except ResultsError:  # nothing is committed: leave the folder as it was
            safe_fs.remove(self.stage, self.dir)
            raise
        self.ops.append(["move", rel])
        p = self.stage / rel
        safe_fs.folders(self.stage, p.parent)
        return p

    def write_bytes(self, rel: str, data: bytes) -> None:
        with safe_fs.open_write(self.path(rel), self.stage) as f:
            f.write(data)
            f.flush()
            os.fsync(f.fileno())

    def write_npz(self, rel: str, arrays: dict[str, Any]) -> None:
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        self.write_bytes(rel, buf.getvalue())

    def copy(self, rel: str, source: Path) -> None:
        """Stage a copy of a measured file (opened only as a regular file) or bag folder."""
        from ilc_pin.io.measured import open_regular

        dst = self.path(rel)
        if source.is_dir():
            shutil.copytree(source, dst)
            return
        with open_regular(source, str(source)) as f, open(dst, "xb") as out:
            shutil.copyfileobj(f, out)
            out.flush()
            os.fsync(out.fileno())

    def delete(self, rel: str) -> None:
        self.ops.append(["delete", rel])

    def commit(self) -> None:
        results.write_json(self.stage / "manifest.json", {"ops": self.ops})
        self.committed = True
        _apply(self.dir)


#: The files and folders a step may move into place or delete (relative to the session).
_STEP_FILES = re.compile(r"(config\.yaml|summary\.json|session\.json|command(_[\w.+-]+hz)?"
                         r"\.(npz|csv)|commands/command_\d{4,}\.(npz|csv)|trials/trial_\d{4,}\.npz"
                         r"|measured/trial_\d{4,}(\.\w+)?|cache/[\w.-]+\.npz)")


def _manifest_ops(directory: Path) -> list[tuple[str, str]]:
    """The operations of a committed step, checked: each a move or delete of a file a step
    writes, inside the session (a damaged or edited manifest is refused, not obeyed)."""
    path = directory / PENDING / "manifest.json"
    fix = (f"the unfinished step in {directory / PENDING} cannot be completed; move that "
           "folder away (the session is then as before that step) and record the trial "
           "again")
    try:
        ops = json.loads(read_regular(path, fix, 1 << 20).decode())["ops"]
    except (ValueError, UnicodeDecodeError, KeyError, TypeError):
        raise SessionError(f"{path} is damaged: {fix}") from None
    if not isinstance(ops, list) or not all(
            isinstance(op, list) and len(op) == 2 and op[0] in ("move", "delete")
            and isinstance(op[1], str) and _STEP_FILES.fullmatch(op[1]) for op in ops):
        raise SessionError(f"{path} lists operations a step does not make: {fix}")
    return [(op, rel) for op, rel in ops]


def _apply(directory: Path) -> None:
    stage = directory / PENDING
    ops = _manifest_ops(directory)
    for op, rel in ops:
        if Path(rel).is_absolute() or ".." in Path(rel).parts:
            raise ResultsError(f"{stage / 'manifest.json'} names {safe_fs.shown(rel)}, a "
                               "path outside the session folder; the session is damaged: "
                               f"remove {stage} to discard the unfinished step")
        src, dst = stage / rel, directory / rel
        if op == "delete":
            safe_fs.remove(dst, directory)  # a link itself, never what it points to
            continue
        if not os.path.lexists(src):  # moved before an interruption
            continue
        safe_fs.folders(directory, dst.parent)  # DIR/commands -> elsewhere is refused
        if os.path.isdir(dst) and not os.path.islink(dst):
            shutil.rmtree(dst)
        os.replace(src, dst)  # replaces the name: a link there is replaced, not followed
    (stage / "manifest.json").unlink()
    safe_fs.remove(stage, directory)


def recover(directory: Path) -> None:
    """Finish a committed step (its manifest exists) or discard an uncommitted one."""
    stage = Path(directory) / PENDING
    if os.path.islink(stage):  # never take (or move) files from where a link points
        log.warning("removing the link %s: a step stages its files in a real folder", stage)
        os.unlink(stage)
    if (stage / "manifest.json").is_file():
        log.warning("finishing the interrupted step in %s", directory)
        _apply(Path(directory))
    elif os.path.lexists(stage):
        log.warning("discarding the unfinished step in %s", directory)
        safe_fs.remove(stage, directory)


# ---- the session ----------------------------------------------------------------------

class Session:
    """A learning session in folder `directory` for one config (a path or a `Config`).

    overrides: `PATH=VALUE` strings set in a config file's values (`ilc-pin step --set`,
    as `run --set`), recorded in the session's config.yaml (`overrides`); every later step
    must give the same ones (a step with others is refused, as a changed config is)."""

    def __init__(self, config: str | Path | Config, directory: str | Path,
                 overrides: Sequence[str] = ()) -> None:
        if isinstance(config, Config) and overrides:
            raise SessionError("overrides apply to a config file; set the values in the "
                               "Config itself (or give its path)")
        self.config = config if isinstance(config, Config) else load_config(config, overrides)
        self.dir = Path(directory)
        if self.config.output.type != "joint":
            raise SessionError("'output.type': a learning session needs a joint-space output "
                               "(the command carries joint references); task-space outputs "
                               "are learned in simulation with `ilc-pin run`")
        self.cache = LinearizationCache(self.dir)
        self._build(self._seeded_u_ff())

    def _build(self, u_ff0: np.ndarray | None) -> None:
        """The experiment (its loop starting from, and its frozen linearizations predicted
        from, u_ff0: a seeded first command; None: the config's initial_u_ff or zero)."""
        self.experiment: Experiment = build_experiment(self.config, self.cache, u_ff0,
                                                       rehearse=self._first_update_next())
        ex = self.experiment
        self.loop = ex.loop
        self.gate = SafetyGate(ex)
        self.measured = MeasuredTrials.from_experiment(ex)
        self.resolved = self.config.resolved()
        self.nv = ex.robot.nv
        self.names = ex.robot.joint_names

    def _first_update_next(self) -> bool:
        """Whether this step takes the session's first update (a command is pending and no
        trial is recorded yet), the only one a constrained update's rehearsal serves (each
        step is its own process). A file that does not read as a session counts as no: the
        step's own checks report it."""
        path = self.dir / SESSION_FILE
        if not path.is_file() or path.is_symlink():
            return False
        try:
            state = json.loads(path.read_text())
        except (OSError, ValueError):
            return False
        return (isinstance(state, dict) and state.get("trials") == []
                and bool(state.get("commands")))

    def _seeded_u_ff(self) -> np.ndarray | None:
        """The learned signal of command 0 of a session started with --seed (what the robot
        played first), None for any other folder. Read as `_state` reads (regular files,
        no links, the hash recorded); a damaged folder gives None here and its error
        from `_state`."""
        if not os.path.lexists(self.dir / SESSION_FILE):
            return None
        try:
            first = read_state(self.dir)["commands"][0]
            if not str(first.get("source", "")).startswith("seeded from"):
                return None
            data = read_regular(self.dir / "commands" / "command_0000.npz", "")
            if first.get("sha256") not in (None, sha256_bytes(data)):
                return None
            with np.load(io.BytesIO(data)) as z:
                channel = Channel.from_config(self.config.channel)
                return channel.learned(np.array(z["command"], float), z["q_ref"])
        except (SessionError, OSError, ValueError, KeyError, IndexError, TypeError,
                AttributeError):
            return None

    # ---- state on disk -----------------------------------------------------------------
    def _state(self) -> dict[str, Any] | None:
        path = self.dir / SESSION_FILE
        if not os.path.lexists(path):
            if (self.dir / "config.yaml").is_file():
                raise SessionError(f"{self.dir} is a result folder of `ilc-pin run`, not a "
                                   "session; give a new folder to --session (a finished run "
                                   "can seed one with --seed)")
            return None
        state = check_state(self.dir, read_state(self.dir), self.config.channel.type)
        text = check_config_file(self.dir, state).decode()
        try:
            stored = read_yaml(text)  # bounded: no alias bombs, no deep nesting
        except YamlError:
            stored = None
        if not isinstance(stored, dict):
            raise SessionError(f"{self.dir / 'config.yaml'} is not a config (a YAML mapping): "
                               "restore the session's config.yaml, or start a new session in "
                               "another folder")
        if stored != self.resolved:
            stored = results.with_new_defaults(stored)  # keys added since it was written
        if stored != self.resolved:
            diff = sorted(k for k in set(stored) | set(self.resolved)
                          if stored.get(k) != self.resolved.get(k))
            sets = ""
            if stored.get("overrides") != self.resolved.get("overrides"):
                sets = (f" (it was started with --set {_sets(stored.get('overrides'))}, this "
                        f"step gives --set {_sets(self.resolved.get('overrides'))}: give the "
                        "same --set values at every step)")
            raise SessionError(
                f"{self.dir} is a session of another config (config.yaml differs in "
                f"{', '.join(diff)}){sets}; continue it with the config it was started "
                "with, or start a new session in another folder")
        check_commands(self.dir, state, (self.config.time.N, self.nv))
        return state

    def _trials(self, state: dict[str, Any]) -> list[Trial]:
        runner = self.experiment.runner
        shape = results.TrialShape(self.config.time.N, t=runner.t)
        trials = []
        for i in range(len(state["trials"])):
            path = results.trial_path(self.dir, i)
            try:
                trials.append(results.read_trial(path, i, shape, source="this session"))
            except ResultsError as exc:
                why = str(exc).split(". It is damaged")[0]
                raise SessionError(f"{cut(why, 400)}; the session in {cut(self.dir, 160)} is "
                                   "damaged: restore the folder from a backup, or start a "
                                   "new session in another folder") from None
        return trials

    def _u_of_command(self, i: int) -> np.ndarray:
        with np.load(self.dir / "commands" / f"command_{i:04d}.npz") as z:
            return self.experiment.channel.learned(z["command"], self.measured.q_ref)

    # ---- commands ----------------------------------------------------------------------
    def command_arrays(self, u_ff: np.ndarray, iteration: int,
                       purpose: str = "learning") -> dict[str, Any]:
        """The arrays of command.npz for learned signal u_ff (docs/guide/real-robots.md);
        purpose: "learning", or "probe" for a probe trial of model-free ILC."""
        ex, runner = self.experiment, self.experiment.runner
        nv, m = self.nv, ex.output.m
        Kp, Kv = robot_gains(self.config, nv, ex.feedback)
        return {"t": runner.t[:-1].copy(), "command": ex.channel.command(u_ff, runner.r[:, :nv]),
                "joint_names": np.array(self.names), "q0": runner.q0.copy(),
                "v0": runner.v0.copy(), "channel": np.str_(ex.channel.type),
                "iteration": np.int64(iteration), "q_ref": runner.r[:, :nv].copy(),
                "v_ref": runner.r[:, m:m + nv].copy(), "Kp": Kp, "Kv": Kv,
                "purpose": np.str_(purpose)}

    def resampled(self, arrays: dict[str, Any], rate_hz: float) -> dict[str, Any]:
        """The command at another rate: torque held over each sample (as the learner models
        it), positions interpolated linearly; q_ref, v_ref interpolated."""
        if not rate_hz > 0:
            raise SessionError(f"--rate must be a positive rate in Hz, got {rate_hz}")
        T, dt = self.config.time.T, self.config.time.dt
        t_new = np.arange(int(np.floor(T * rate_hz + 1e-9))) / rate_hz
        t_grid = np.arange(len(arrays["t"]) + 1) * dt
        cmd = arrays["command"]
        if self.experiment.channel.type == "torque":
            idx = np.minimum((t_new / dt + 1e-9).astype(int), len(cmd) - 1)
            new_cmd = cmd[idx]
        else:
            ext = np.vstack([cmd, cmd[-1:] + (arrays["q_ref"][-1] - arrays["q_ref"][-2])])
            new_cmd = np.column_stack([np.interp(t_new, t_grid, ext[:, j])
                                       for j in range(cmd.shape[1])])
        t_ref = np.append(t_new, T)
        ref = {k: np.column_stack([np.interp(t_ref, t_grid, arrays[k][:, j])
                                   for j in range(self.nv)]) for k in ("q_ref", "v_ref")}
        return arrays | {"t": t_new, "command": new_cmd} | ref

    def _csv(self, arrays: dict[str, Any]) -> bytes:
        buf = io.StringIO()
        buf.write("t," + ",".join(self.names) + "\n")
        np.savetxt(buf, np.column_stack([arrays["t"], arrays["command"]]), fmt="%.12g",
                   delimiter=",")
        return buf.getvalue().encode()

    def _stage_command(self, tx: _Transaction, u_ff: np.ndarray, iteration: int,
                       rate_hz: float | None, purpose: str = "learning"
                       ) -> tuple[list[Path], str]:
        """Stage the command for trial `iteration` (its archive, CSV, the copies to play);
        returns the extra files and the archive's sha256 (kept in session.json)."""
        arrays = self.command_arrays(u_ff, iteration, purpose)
        base = f"commands/command_{iteration:04d}"
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        data, csv = buf.getvalue(), self._csv(arrays)
        tx.write_bytes(base + ".npz", data)
        tx.write_bytes(base + ".csv", csv)
        tx.write_bytes("command.npz", data)  # the same bytes: the hash names both
        tx.write_bytes("command.csv", csv)
        extra = [self.dir / "command.csv"]
        if rate_hz is not None:
            res = self.resampled(arrays, rate_hz)
            name = f"command_{rate_hz:g}hz"
            tx.write_npz(name + ".npz", res)
            tx.write_bytes(name + ".csv", self._csv(res))
            extra += [self.dir / (name + ".npz"), self.dir / (name + ".csv")]
        return extra, sha256_bytes(data)

    def _summary(self, trials: list[Trial], reason: str,
                 state: dict[str, Any] | None = None) -> dict[str, Any]:
        """summary.json; J_relative_to: per trial "motion" (its J is relative to a start
        found from the motion) or "stamps"."""
        if not trials:
            return {"iterations": 0, "J": [], "stop_reason": reason, "converged": False,
                    "best_J": None, "best_trial": None, "phases": [], "session": True,
                    "J_relative_to": []}
        return self.loop.summary(trials, reason) | {
            "session": True, "J_relative_to": relative_to(state)}

    # ---- seeding -------------------------------------------------------------------------
    def seed_u_ff(self, run_dir: str | Path) -> np.ndarray:
        """The best feedforward of a finished run, in this session's channel."""
        run = results.load_run(run_dir)
        best = run.summary.get("best_trial")
        if best is None or best >= len(run.trials):
            raise SessionError(f"--seed {run_dir}: the run has no finite trial to start from")
        u = run.trials[best].u_ff
        if u.shape != (self.config.time.N, self.nv):
            raise SessionError(f"--seed {run_dir}: its feedforward has shape {u.shape}, this "
                               f"config needs ({self.config.time.N}, {self.nv}) (same robot "
                               "and time grid)")
        try:
            seed_cfg = parse_config(run.config)
        except IlcError as exc:
            raise SessionError(f"--seed {run_dir}: cannot read its config.yaml: {exc}") from exc
        if seed_cfg.channel.type != self.config.channel.type:
            raise SessionError(f"--seed {run_dir}: it learned a {seed_cfg.channel.type} "
                               f"signal, this session's channel is {self.config.channel.type}; "
                               "seed from a run of a config with the same channel")
        if self.config.channel.type == "torque":
            was = "gravity" in seed_cfg.channel.robot_compensates
            now = "gravity" in self.config.channel.robot_compensates
            if was != now:  # learned input minus the model terms the robot compensates
                g = self.experiment.robot.gravity(self.measured.q_ref[:-1])
                u = u + g * ((1.0 if was else 0.0) - (1.0 if now else 0.0))
        return np.array(u, float)

    # ---- the steps -----------------------------------------------------------------------
    def step(self, measured: str | Path | Any | None = None, *, seed: str | Path | None = None,
             clip: bool = False, force_next: bool = False, rate_hz: float | None = None,
             max_log_mb: float | None = None) -> StepResult:
        """Without `measured`: write the first command (zero, learning.initial_u_ff, or the
        best feedforward of the finished run `seed`); on a started session, report the
        pending command (with force_next after the stop rule fired: write the next one).
        With `measured` (a file or a `MeasuredLog`): record it as the trial of the pending
        command, learn, and write the next command unless the stop rule says stop
        (force_next writes one anyway). Refused by the safety gate: nothing is written.
        max_log_mb: the measured log's size budget [MB] (None: measured.MAX_LOG_MB)."""
        self.dir.mkdir(parents=True, exist_ok=True)
        with folder_lock(self.dir, "step"):
            recover(self.dir)
            if measured is None:
                return self._start(seed, clip, force_next, rate_hz)
            if seed is not None:
                raise SessionError("--seed starts a session; give it without --measured")
            return self._record(measured, clip, force_next, rate_hz, max_log_mb)

    def _start(self, seed: str | Path | None, clip: bool, force_next: bool,
               rate_hz: float | None) -> StepResult:
        state = self._state()
        if state is not None:
            if seed is not None:
                raise SessionError(f"{self.dir} is already a started session; --seed only "
                                   "starts a new one (give another --session folder)")
            pending = state["pending"]
            if pending is not None or not force_next:
                res = StepResult(self.dir, iteration=pending, unchanged=True,
                                 stop_reason=state.get("stop_reason"))
                if pending is None:
                    res.warnings.append(f"the session stopped ({state.get('stop_reason')}); "
                                        "no command is pending (--force-next writes one)")
                return res
            trials = self._trials(state)
            return self._next(state, trials, None, clip, rate_hz, forced=True)
        if any(p.name != ".lock" for p in self.dir.iterdir()):
            raise SessionError(f"{self.dir} is not empty and not a session; start a session in "
                               "a new or empty folder")
        if seed is not None:
            u0, source = self.seed_u_ff(seed), f"seeded from {seed}"
        elif self.config.learning.initial_u_ff is not None:
            u0, source = self.loop.initial_u_ff(), "learning.initial_u_ff"
        else:
            u0, source = self.loop.initial_u_ff(), "zero"
        u, verdict = self.gate.gate(u0, None, None, clip)
        res = StepResult(self.dir, verdict=verdict, iteration=0, source=source)
        if u is None:
            return res
        if seed is not None:  # the frozen model is predicted from the command played
            played = self.experiment.channel.learned(
                self.experiment.channel.command(u, self.measured.q_ref), self.measured.q_ref)
            self.cache.pending = {}
            self._build(played)
        config = dump_yaml(self.resolved).encode()
        with _Transaction(self.dir) as tx:
            tx.write_bytes("config.yaml", config)
            res.extra_files, sha = self._stage_command(tx, u, 0, rate_hz)
            state = {"format": FORMAT, "channel": self.config.channel.type, "pending": 0,
                     "stop_reason": None, "config_sha256": sha256_bytes(config), "trials": [],
                     "commands": [{"iteration": 0, "phase": self.loop.phases[0].name,
                                   "file": "commands/command_0000.npz", "source": source,
                                   "safety": verdict.to_dict(), "sha256": sha}]}
            results.write_json(tx.path("summary.json"), self._summary([], "running"))
            results.write_json(tx.path(SESSION_FILE), state)
            self._stage_cache(tx)
            tx.commit()
        res.command = self.dir / "command.npz"
        return res

    def _read_log(self, measured: str | Path | Any, max_log_mb: float | None
                  ) -> tuple[Any, str | None, str]:
        from ilc_pin.io.measured import MAX_LOG_MB, file_digest, read_measured

        if isinstance(measured, (str, Path)):
            path = Path(measured)
            link = safe_fs.links_below(self.dir, path)
            if link is not None:  # e.g. DIR/robot/trial_0003.csv left as a link
                from ilc_pin.errors import MeasuredDataError

                raise MeasuredDataError(
                    f"{safe_fs.shown(path)} is inside the session folder {safe_fs.shown(self.dir)}"
                    f" but {safe_fs.shown(link)} is a symbolic link; a measured file in a "
                    "session or result folder must be a real file there (ilc-pin never "
                    "follows links in its folders): copy the log itself there, or give its "
                    "real path outside the folder")
            log_ = read_measured(path, self.names, self.config.measurement.topic,
                                 MAX_LOG_MB if max_log_mb is None else max_log_mb)
            return log_, file_digest(path), path.name
        return measured, None, str(getattr(measured, "source", "log"))

    def _record(self, measured: str | Path | Any, clip: bool, force_next: bool,
                rate_hz: float | None, max_log_mb: float | None = None) -> StepResult:
        from ilc_pin.errors import MeasuredDataError

        state = self._state()
        if state is None:
            raise SessionError(f"{self.dir} holds no session yet: start it with `ilc-pin step "
                               "CONFIG --session DIR` (without --measured), play the command "
                               "it writes, then give the recorded trial")
        pending = state["pending"]
        if pending is None:
            raise SessionError(f"the session in {self.dir} stopped "
                               f"({state.get('stop_reason')}) and wrote no command, so there "
                               "is no trial to record; `ilc-pin step CONFIG --session DIR "
                               "--force-next` writes one")
        log_, digest, name = self._read_log(measured, max_log_mb)
        for entry in state["trials"]:
            if digest is not None and entry["measured"].get("sha256") == digest:
                raise MeasuredDataError(
                    f"{name} was already recorded as trial {entry['index']} (same sha256 as "
                    f"{entry['measured']['name']}); each trial is recorded once: give the log "
                    f"of the trial played with the pending command ({self.dir / 'command.npz'})")
        trials = self._trials(state)
        u_ff = self._u_of_command(pending)
        phase = state["commands"][pending]["phase"]
        purpose = state["commands"][pending].get("purpose", "learning")
        # the learner's own prediction of this trial, not one anchored on the last measured
        # trial (whose start or delay, found from the motion, would be found again)
        q_pred = self.gate.predict(u_ff)[1]
        trial, alignment = self.measured.trial(pending, u_ff, log_, phase,
                                               getattr(log_, "command_t0", None), q_pred)
        if purpose != "learning":
            trial = dataclasses.replace(trial, purpose=purpose)
        align_dict = alignment.to_dict() if hasattr(alignment, "to_dict") else dict(alignment)
        s = self.config.safety
        err, j, within = start_check(trial, self.experiment.runner.q0, s.start_tolerance)
        warnings = []
        start_text = (f"the measured trial starts {err:.4g} rad from q0 at joint "
                      f"{self.names[j]} (tolerance {s.start_tolerance:g} rad); ILC assumes "
                      "the same start every trial: home the robot to q0 (command.npz) first")
        if not within:
            if s.start_strict:
                return StepResult(self.dir, trial, name, alignment=align_dict,
                                  refused_start=start_text)
            warnings.append(start_text)
        trials.append(trial)
        entry = {"index": pending, "J": results.finite_or_none(trial.J),
                 "measured": {"name": name, "sha256": digest,
                              "file": str(measured) if isinstance(measured, (str, Path))
                              else None},
                 "alignment": align_dict,
                 "J_relative_to": trial.J_relative_to,
                 "start_error": {"rad": err, "joint": self.names[j]}}
        copy = None
        if isinstance(measured, (str, Path)):
            src = Path(measured)
            copy = f"measured/trial_{pending:04d}" + ("" if src.is_dir() else src.suffix.lower())
            entry["measured"]["copy"] = copy
        state = dict(state, trials=state["trials"] + [entry])
        return self._next(state, trials, (measured, copy, name, align_dict, warnings), clip,
                          rate_hz, forced=force_next)

    def _next(self, state: dict[str, Any], trials: list[Trial], recorded: tuple | None,
              clip: bool, rate_hz: float | None, forced: bool) -> StepResult:
        """Decide, learn, gate and commit after `trials` (the last one new if `recorded`)."""
        last = trials[-1]
        reason, _ = self.loop.decide(trials)
        finite = [t.J if np.isfinite(t.J) else np.inf for t in trials]
        best_i = int(np.argmin(finite))
        res = StepResult(self.dir, last if recorded else None,
                         recorded[2] if recorded else None,
                         results.finite_or_none(trials[best_i].J), best_i, reason)
        marks = relative_to(state)
        res.best_from_motion = marks[best_i] == "motion"
        if recorded:
            res.alignment, res.warnings = recorded[3], recorded[4]
            res.from_motion = marks[-1] == "motion"
            res.hint, state = self._hint(state, last, res.alignment or {}, res.from_motion)
        u_next = phase = None
        purpose = "learning"
        if reason is None or forced:
            if reason == "diverged" and not np.isfinite(last.J):
                raise SessionError("the last trial is not finite; no command can be learned "
                                   "from it")
            try:
                phase, u_next, purpose = self.loop.next_trial(trials)
            except LinearizationError as exc:
                reason, res.stop_reason = "linearization_failed", "linearization_failed"
                res.warnings.append(str(exc))
            except SolverError as exc:
                reason, res.stop_reason = "solver_failed", "solver_failed"
                res.warnings.append(str(exc))
        if u_next is not None:
            u_last = last.u_ff
            u_next, res.verdict = self.gate.gate(u_next, last, u_last, clip)
            if u_next is None:
                return res  # refused: nothing written
        iteration = len(trials)
        state = self._upgraded(state)
        with _Transaction(self.dir) as tx:
            if recorded:
                measured, copy, *_ = recorded
                results.write_trial(tx.stage, last)
                tx.ops.append(["move", f"trials/trial_{last.index:04d}.npz"])
                if copy is not None:
                    tx.copy(copy, Path(measured))
            commands = list(state["commands"])
            if u_next is not None:
                res.extra_files, sha = self._stage_command(tx, u_next, iteration, rate_hz,
                                                           purpose)
                res.purpose = purpose
                commands.append({"iteration": iteration, "phase": phase, "purpose": purpose,
                                 "file": f"commands/command_{iteration:04d}.npz",
                                 "source": "update" + (" (forced)" if reason else ""),
                                 "safety": res.verdict.to_dict() if res.verdict else None,
                                 "sha256": sha})
                res.command, res.iteration, res.source = (self.dir / "command.npz", iteration,
                                                          "forced" if reason else None)
            else:
                for rel in ("command.npz", "command.csv"):
                    tx.delete(rel)
            stop = None if u_next is not None else reason
            state = dict(state, commands=commands,
                         pending=iteration if u_next is not None else None, stop_reason=stop)
            results.write_json(tx.path("summary.json"),
                               self._summary(trials, stop or "running", state))
            results.write_json(tx.path(SESSION_FILE), state)
            self._stage_cache(tx)
            tx.commit()
        return res

    def _upgraded(self, state: dict[str, Any]) -> dict[str, Any]:
        """A legacy (format 1) state with the hashes of its config.yaml and command files as
        they are now (checked for structure by `_state`): the session's format 2."""
        if state["format"] not in LEGACY_FORMATS:
            return state
        log.warning("%s: a session of format %r; recording the hashes of its config.yaml and "
                    "command files as they are now (format %r)", self.dir, state["format"],
                    FORMAT)
        config = read_regular(self.dir / "config.yaml", "")
        commands = [dict(c, sha256=sha256_bytes(read_regular(self.dir / c["file"], "")))
                    for c in state["commands"]]
        return dict(state, format=FORMAT, config_sha256=sha256_bytes(config),
                    commands=commands)

    def _hint(self, state: dict[str, Any], trial: Trial, a: dict[str, Any],
              from_motion: bool) -> tuple[str | None, dict[str, Any]]:
        """(the note to print once per session for this trial or None, the state that
        remembers it was given)."""
        if from_motion:
            text = DELAY_HINT if a.get("method") != "cross_correlation" else START_HINT
        elif (self.config.measurement.latency is None and a.get("delay") is not None
              and abs(float(a["delay"])) > self.config.time.dt):
            text = LATENCY_HINT.format(delay=1e3 * float(a["delay"]), index=trial.index)
        else:
            return None, state
        key = "latency_hint_given" if text.startswith("the log lags") else "start_hint_given"
        if state.get(key):
            return None, state
        return text, dict(state, **{key: True})

    def _stage_cache(self, tx: _Transaction) -> None:
        """The frozen linearizations computed (not read) when this session was opened."""
        for rel, data in self.cache.pending.items():
            tx.write_bytes(rel, data)
        self.cache.pending = {}


def relative_to(state: dict[str, Any] | None) -> list[str]:
    """Per recorded trial of a session state: "motion" when its J is relative to a start
    found from the motion, else "stamps"."""
    return [entry.get("J_relative_to", "stamps") for entry in (state or {}).get("trials", [])]


def load_session(directory: str | Path) -> dict[str, Any]:
    """session.json of a session folder (ResultsError if there is none, SessionError if
    it is not a readable JSON object)."""
    path = Path(directory) / SESSION_FILE
    if not path.is_file():
        raise ResultsError(f"{directory} is not a learning session (no {SESSION_FILE})")
    state = read_state(Path(directory))
    if not isinstance(state, dict):
        raise SessionError(f"{cut(path, 160)} holds a JSON {type(state).__name__}, not a "
                           "session")
    return state
