"""The learning loop: run a trial, measure J, stop or update the feedforward, repeat.

    u_ff^0 given (default 0);  trial i -> e^i -> u_ff^{i+1} = u_ff^i + sum_j delta_j(trial i)

A run is a sequence of phases (default: one "tracking" phase). A phase either runs until J
is below tolerance or for a fixed number of updates (e.g. the paper's redundancy
optimisation, Example 2B); then the next phase starts. Every finished trial is written to
disk before the next starts, so `resume` continues exactly where an interrupted run was.

A phase whose updates include a model-free one (`ProbingUpdate`) plays its probe trials
after each learning trial (purpose "probe"): they are written like any trial, but the stop
rules, `iterations` and the best J count learning trials only.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Callable, Protocol, Sequence, runtime_checkable

import numpy as np

from ilc_pin.sim import blas
from ilc_pin.store import results
from ilc_pin.errors import LinearizationError, ResultsError, SolverError
from ilc_pin.learning.base import ProbingUpdate, Update
from ilc_pin.store.lock import folder_lock
from ilc_pin.trial import Trial
from ilc_pin.sim.rollout import TrialRunner
from ilc_pin.store.writer import Writer

log = logging.getLogger(__name__)

@runtime_checkable
class TrialSource(Protocol):
    """Plays the command of trial `index` (learned signal u_ff, shape (N, nv)) and returns
    its record."""

    def run(self, index: int, u_ff: np.ndarray, phase: str = "tracking") -> Trial:
        ...



STOP_REASONS = ("converged", "max_iterations", "diverged", "no_improvement", "singular",
                "linearization_failed", "numerical_failure", "robot_failed", "refused",
                "solver_failed")


@dataclass(frozen=True)
class StopRule:
    """When to stop. tolerance on J; max_iterations counts learning updates applied;
    patience: stop after this many trials without relative improvement of the best J by
    more than min_improvement (None = off); J above J_factor * J(trial 0) is divergence."""

    tolerance: float = 1e-4
    max_iterations: int = 50
    patience: int | None = None
    min_improvement: float = 0.0
    J_factor: float = 1e6


@dataclass(frozen=True)
class Phase:
    """A stretch of the run with its own updates: until J < tolerance (iterations None) or
    for a fixed number of updates."""

    name: str
    updates: Sequence[Update]
    iterations: int | None = None


@dataclass
class Progress:
    """What the loop reports after each trial."""

    trial: Trial
    best_J: float
    elapsed: float
    phase: str
    note: str = ""  # e.g. a measured trial's J is relative to a start found from the motion


@dataclass(frozen=True)
class TrialRecord:
    """What the loop keeps of a finished trial once the next one exists: its scalars and
    per-trial summary values (`LearningLoop.trial_values`); the arrays stay on disk, so
    memory does not grow with the number of trials."""

    index: int
    J: float
    phase: str
    diverged: bool
    singular: bool
    values: dict[str, Any] = field(default_factory=dict)
    purpose: str = "learning"


@dataclass
class LearningLoop:
    """Everything needed to learn: the trial runner, the phases, the stop rule, and an
    optional Q-filter applied to each updated feedforward (`learning/qfilter.py`).

    source: where trials come from (`TrialSource` above; default the simulated
    `runner`). `run` is: repeat {source.run -> write -> decide -> next_trial}; a learning
    session (`session.py`) calls the same `decide`, `next_trial` and `summary` on trials
    recorded from measured logs, so every trial source shares one learner. `decide` and
    `summary` take Trials or TrialRecords.

    trial_values(trial) -> dict: per-trial scalars kept for the summary (e.g. the mean
    manipulability); summary_extras(records, loop) -> dict: what they add to summary.json.
    """

    runner: TrialRunner
    phases: Sequence[Phase]
    stop: StopRule = field(default_factory=StopRule)
    u_ff0: np.ndarray | None = None
    summary_extras: Callable[[list[TrialRecord], "LearningLoop"], dict[str, Any]] | None = None
    q_filter: Callable[[np.ndarray], np.ndarray] | None = None
    source: TrialSource | None = None
    trial_values: Callable[[Trial], dict[str, Any]] | None = None

    def run(self, out_dir: Path, config: dict[str, Any], resume: bool = False,
            on_trial: Callable[[Progress], None] | None = None,
            on_resume: Callable[[int, str | None], None] | None = None) -> dict[str, Any]:
        """Learn until a stop rule fires; write every trial and the summary to out_dir.

        The folder is locked while the run works (`lock.folder_lock`): a second writer
        gets a `ResultsError`. resume: continue from the finished trials in out_dir (each
        checked against this run: a damaged, stray or foreign trial, or a changed config,
        is a `ResultsError` and nothing is written); on_resume(k) is told the trial it
        goes on with and, when the run had already ended, its stop reason (k = 0 and None
        for a new run). Only the last trial is held in memory. Returns the summary dict
        (also in out_dir/summary.json). On KeyboardInterrupt (or any other exception)
        the summary says "interrupted" and the exception propagates.
        """
        out_dir = Path(out_dir)
        with folder_lock(out_dir, "run"):
            return self._run_locked(out_dir, config, resume, on_trial, on_resume)

    def _run_locked(self, out_dir: Path, config: dict[str, Any], resume: bool,
                    on_trial: Callable[[Progress], None] | None,
                    on_resume: Callable[[int, str | None], None] | None) -> dict[str, Any]:
        results.remove_leftovers(out_dir)
        writer = Writer()  # trials are fsynced in the background, all by the final summary
        try:
            records, window, stored = self._prepare(out_dir, config, resume, writer)
        except BaseException:
            _close(writer, out_dir)
            raise
        start = time.perf_counter()
        reason: str | None = None
        detail: str | None = None
        if records:
            reason = self.decide(records)[0]
        if on_resume is not None:  # the folder is checked: say what happens in it
            on_resume(len(records), reason)
        try:
            while reason is None:
                if window:
                    try:
                        phase, u_ff, purpose = self.next_trial(window, records)
                    except LinearizationError as exc:  # an outcome, like divergence
                        log.warning("stopping after trial %d: %s", len(records) - 1, exc)
                        reason, detail = "linearization_failed", str(exc)
                        break
                    except SolverError as exc:  # the constrained update's QP: an outcome
                        log.warning("stopping after trial %d: %s", len(records) - 1, exc)
                        reason, detail = "solver_failed", str(exc)
                        break
                    except np.linalg.LinAlgError as exc:  # e.g. Q = 1e308: also an outcome
                        log.warning("stopping after trial %d: the learning update failed "
                                    "numerically: %s", len(records) - 1, exc)
                        reason = "numerical_failure"
                        detail = (f"the learning update failed numerically ({exc}); use "
                                  "smaller weights or gains, or more damping")
                        break
                else:
                    phase, u_ff, purpose = self.phases[0].name, self.initial_u_ff(), "learning"
                if purpose == "learning":  # the previous trials may go before the next one
                    window = []
                with blas.around_trial(len(u_ff)):  # no idle BLAS thread spinning meanwhile
                    last = (self.source or self.runner).run(len(records), u_ff, phase)
                del u_ff
                if purpose != last.purpose:
                    last = replace(last, purpose=purpose)
                window.append(last)
                results.write_trial(out_dir, last, writer)
                records.append(self._record(last))
                reason = self.decide(records)[0]
                self.write_summary(out_dir, records, reason or "running", writer=writer)
                if on_trial is not None:
                    on_trial(Progress(last, _best(records), time.perf_counter() - start, phase))
            _close(writer, out_dir)
        except BaseException:  # Ctrl-C or any crash: the summary must not say "running"
            try:
                _close(writer, out_dir)
                self.write_summary(out_dir, records, "interrupted")
            except ResultsError as exc:  # e.g. the disk is full: report the first error
                log.warning("%s", exc)
            raise
        summary = self.summary(records, reason, detail)
        if summary != stored:  # a resume with nothing to do leaves summary.json alone
            results.write_json(out_dir / "summary.json", summary)
        return summary

    # ---- pieces ----------------------------------------------------------------------
    def initial_u_ff(self) -> np.ndarray:
        """The feedforward of trial 0: u_ff0 or zeros, shape (N, nv)."""
        N, nv = len(self.runner.t) - 1, len(self.runner.v0)
        return np.zeros((N, nv)) if self.u_ff0 is None else np.array(self.u_ff0, float)

    def _record(self, trial: Trial | TrialRecord) -> TrialRecord:
        if isinstance(trial, TrialRecord):
            return trial
        singular = trial.extra.get("singular")
        return TrialRecord(trial.index, trial.J, trial.phase, trial.diverged,
                           singular is not None and bool(np.any(singular)),
                           self.trial_values(trial) if self.trial_values else {},
                           trial.purpose)

    def _prepare(self, out_dir: Path, config: dict[str, Any], resume: bool,
                 writer: Writer | None = None
                 ) -> tuple[list[TrialRecord], list[Trial], dict[str, Any] | None]:
        """(records of the finished trials, the last learning trial and its probes,
        summary.json as stored)."""
        files = results.trial_files(out_dir)
        if files and not resume:
            raise ResultsError(
                f"{out_dir} already holds {len(files)} trial files; continue it with "
                "--resume, start over with --restart, or choose another --out folder")
        if not files:
            results.write_config(out_dir, config, writer)
            return [], [], None
        changes = results.config_changes(results.read_config(out_dir), config)
        if changes:
            raise ResultsError(
                f"cannot resume {out_dir}: this config differs from the one the run was "
                f"started with (its config.yaml) in {'; '.join(changes)}. Resume with the "
                "same config, start over with --restart, or choose another --out folder")
        stored = results.read_summary(out_dir)
        records, window = self._replay(out_dir)
        problem = results.summary_mismatch(stored, [r.J for r in records], allow_fewer=True)
        if problem is not None:
            raise ResultsError(f"cannot resume {out_dir}: {problem}; the folder mixes files "
                               "of different runs. Delete the files that do not belong, or "
                               "start over with --restart")
        log.info("resuming %s after %d finished trials", out_dir, len(records))
        return records, window, stored

    def _replay(self, out_dir: Path) -> tuple[list[TrialRecord], list[Trial]]:
        """Read the finished trials one at a time, each checked against this run; each
        learning trial with its probes is shown to its model-free update (`observe`)."""
        r = self.runner
        shape = results.TrialShape(len(r.t) - 1, len(r.q0), len(r.v0), r.r.shape[1], r.t, r.r)
        names = [p.name for p in self.phases]
        records: list[TrialRecord] = []
        window: list[Trial] = []
        for last in results.iter_trials(out_dir, shape, "this config"):
            if last.phase not in names:
                raise results.damaged(results.trial_path(out_dir, last.index),
                                      f"its phase '{last.phase}' is not one of this config's "
                                      f"({', '.join(names)})")
            if last.purpose == "probe" and not window:
                raise results.damaged(results.trial_path(out_dir, last.index),
                                      "it is a probe trial, but no learning trial precedes it")
            if last.purpose == "learning":
                self._observe(window)
                window = []
            window.append(last)
            records.append(self._record(last))
        self._observe(window)
        return records, window

    def _probing(self, phase: Phase) -> ProbingUpdate | None:
        found = [u for u in phase.updates if isinstance(u, ProbingUpdate)]
        return found[0] if found else None

    def _observe(self, window: Sequence[Trial]) -> None:
        """Show a learning trial and its probes (window[1:]) to the update they serve."""
        if len(window) < 2:
            return
        update = self._probing(self.phases[self._phase_index(window[1].phase)])
        if update is not None and len(window) - 1 == update.probes:
            update.observe(window[0], list(window[1:]))

    def _phase_index(self, name: str) -> int:
        return [p.name for p in self.phases].index(name)

    def decide(self, history: Sequence[Trial | TrialRecord]) -> tuple[str | None, int]:
        """After the last trial: (stop reason or None, index of the phase to continue in).
        Probe trials count only when they diverge; the rules read the learning trials."""
        trials = [self._record(t) for t in history]
        probe = trials[-1]
        if probe.purpose == "probe" and (probe.diverged or not np.isfinite(probe.J)):
            return "diverged", self._phase_index(probe.phase)
        trials = [t for t in trials if t.purpose == "learning"]
        last, rule = trials[-1], self.stop
        p = self._phase_index(last.phase)
        if last.diverged or not np.isfinite(last.J) or last.J > rule.J_factor * max(
                trials[0].J, rule.tolerance):
            return "diverged", p
        if last.singular:
            return "singular", p
        phase = self.phases[p]
        in_phase = sum(t.phase == phase.name for t in trials)
        done = last.J < rule.tolerance if phase.iterations is None else in_phase >= phase.iterations
        if done and p == len(self.phases) - 1:
            return "converged", p
        if done:
            p += 1
        if len(trials) - 1 >= rule.max_iterations:
            return "max_iterations", p
        if rule.patience is not None and len(trials) > rule.patience:
            best_before = min(t.J for t in trials[: -rule.patience])
            recent = min(t.J for t in trials[-rule.patience:])
            if recent >= best_before * (1.0 - rule.min_improvement):
                return "no_improvement", p
        return None, p

    def next_input(self, trials: Sequence[Trial],
                   records: Sequence[TrialRecord] | None = None) -> tuple[str, np.ndarray]:
        """The phase and feedforward of the next learning trial, from the last learning
        trial and its probes (the trials after it); records: the history of every trial so
        far, if `trials` holds only those (`next_trial` says when a probe is due)."""
        phase, u_ff, purpose = self.next_trial(trials, records)
        if purpose != "learning":
            raise ValueError(f"trial {len(records or trials)} is a probe, not a learning trial")
        return phase, u_ff

    def next_trial(self, trials: Sequence[Trial],
                   records: Sequence[TrialRecord] | None = None
                   ) -> tuple[str, np.ndarray, str]:
        """(phase, learned signal (N, nv), purpose) of the next trial: the next probe of the
        last learning trial while its phase's model-free update wants one, else the
        learning update. trials: at least the last learning trial and its probes (every
        trial so far, in a session: each finished learning trial and its probes is shown
        to its update first); records: the history of every trial, if `trials` does not
        hold it."""
        start = max(i for i, t in enumerate(trials) if t.purpose == "learning")
        last, probes = trials[start], list(trials[start + 1:])
        phase = self.phases[self.decide(trials if records is None else records)[1]]
        probing = self._probing(phase)
        if probing is not None and len(probes) < probing.probes:
            return phase.name, probing.probe_input(last, probes), "probe"
        window: list[Trial] = []
        for t in trials[:start]:  # a session's earlier trials, oldest first
            if t.purpose == "learning":
                self._observe(window)
                window = []
            window.append(t)
        self._observe(window)
        u_ff = last.u_ff.copy()
        for update in phase.updates:
            u_ff += (update.delta_probed(last, probes) if isinstance(update, ProbingUpdate)
                     else update.delta(last))
        if self.q_filter is not None:
            u_ff = self.q_filter(u_ff)
        return phase.name, u_ff, "learning"

    def summary(self, history: Sequence[Trial | TrialRecord], reason: str | None,
                detail: str | None = None) -> dict[str, Any]:
        """The summary.json content after these trials with stop reason `reason`."""
        trials = [self._record(t) for t in history]
        J = [results.finite_or_none(t.J) for t in trials]
        learning = [i for i, t in enumerate(trials) if t.purpose == "learning"]
        best = min((i for i in learning if J[i] is not None), key=J.__getitem__,
                   default=None)  # the first of the smallest finite J of a learning trial
        summary: dict[str, Any] = {
            "iterations": max(len(learning) - 1, 0),
            "J": J,
            "stop_reason": reason,
            "converged": reason == "converged",
            "best_J": None if best is None else J[best],
            "best_trial": best,
            "phases": [t.phase for t in trials],
        }
        if detail is not None:
            summary["stop_detail"] = detail
        if len(learning) < len(trials) or any(self._probing(p) for p in self.phases):
            summary |= {"learning_trials": len(learning),
                        "probe_trials": len(trials) - len(learning),
                        "purposes": [t.purpose for t in trials]}
        if self.summary_extras is not None and trials:
            summary |= self.summary_extras(trials, self)
        return summary

    def write_summary(self, out_dir: Path, trials: Sequence[Trial | TrialRecord],
                      reason: str, detail: str | None = None, writer: Writer | None = None
                      ) -> dict[str, Any]:
        summary = self.summary(trials, reason, detail)
        results.write_json(out_dir / "summary.json", summary, writer)
        return summary


def _close(writer: Writer, out_dir: Path) -> None:
    """Wait for the background writes; a failed one (disk full) is a `ResultsError`."""
    try:
        writer.close()
    except OSError as exc:
        path = Path(exc.filename) if exc.filename else out_dir
        raise ResultsError(results.write_failure(path, exc)) from exc


def _best(trials: Sequence[TrialRecord]) -> float:
    finite = [t.J for t in trials if math.isfinite(t.J) and t.purpose == "learning"]
    return min(finite) if finite else float("nan")
