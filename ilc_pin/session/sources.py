"""Trial sources: where the trials a learner learns from come from.

A trial source plays one command (the learned signal u_ff of a trial) and returns the
`Trial` record; the learner, the stop rules, the safety gate and the result folder never
ask which source it was:

    class TrialSource(Protocol):
        def run(self, index: int, u_ff: np.ndarray, phase: str = "tracking") -> Trial

- `TrialRunner` (trial.py): the simulated plant of `ilc-pin run`.
- `LogSource`: any player that returns a `MeasuredLog` for a command (an external robot
  process, another simulator); the log is aligned onto the trial grid by `MeasuredTrials`.
- `MeasuredTrials.trial`: a recorded log of a trial played on a real robot, as used by the
  learning session of `ilc-pin step` (`session.py`).

A measured trial becomes the same record as a simulated one (`make_trial`): q, v as
measured (aligned to the grid), u_ff the command the session wrote for it, u_fb the
configured feedback law (or the servo model) evaluated on the measured states, or taken
from the log's u when the log has it (torque channel: u_fb = u - u_ff), u the plant input
P u_ff + u_fb, and y, r, e, J as usual.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from ilc_pin.trial import Trial, make_trial

if TYPE_CHECKING:
    from ilc_pin.config.sections import MeasurementCfg
    from ilc_pin.experiment import Experiment
    from ilc_pin.io.measured import MeasuredLog


@dataclass
class MeasuredTrials:
    """Turns measured logs into `Trial` records on the learner's grid.

    t: the grid (N+1,); r: the reference (N+1, 2m); q_ref: its joint part (N+1, nv);
    feedback: the learner's feedback law (or servo model); input_gain: the learner's P;
    u_limit: the input limit (None: none); channel: "torque" or "position";
    measurement: the config's `measurement` section.
    """

    t: np.ndarray
    r: np.ndarray
    q_ref: np.ndarray
    output: Any
    feedback: Any
    input_gain: np.ndarray | None
    u_limit: np.ndarray | None
    channel: str
    measurement: "MeasurementCfg"

    @classmethod
    def from_experiment(cls, experiment: "Experiment") -> "MeasuredTrials":
        runner, learner = experiment.runner, experiment.learner
        assert learner is not None
        nv = learner.nv
        return cls(runner.t, runner.r, runner.r[:, :nv], experiment.output, learner.feedback,
                   learner.input_gain, learner.u_limit, experiment.channel.type,
                   experiment.config.measurement)

    def trial(self, index: int, u_ff: np.ndarray, log: "MeasuredLog", phase: str = "tracking",
              command_t0: float | None = None, q_pred: np.ndarray | None = None
              ) -> tuple[Trial, Any]:
        """(Trial, Alignment) of a log of the trial that played u_ff; q_pred: the learner's
        prediction of its motion (N+1, nv), against which the log's delay is estimated.
        The trial's J_relative_to says whether the log was read at a time found from the
        motion ("motion") or at the command's start ("stamps")."""
        from ilc_pin.io.alignment import align

        q, v, u_log, alignment = align(log, self.t, self.q_ref, self.measurement,
                                       command_t0=command_t0, q_pred=q_pred)
        trial = self.from_states(index, u_ff, q, v, u_log, phase)
        mark = "motion" if alignment.start_from_motion else "stamps"
        return replace(trial, J_relative_to=mark), alignment

    def from_states(self, index: int, u_ff: np.ndarray, q: np.ndarray, v: np.ndarray,
                    u_log: np.ndarray | None = None, phase: str = "tracking") -> Trial:
        """The record of a trial whose states on the grid were q, v (N+1, nv)."""
        N = len(self.t) - 1
        P = self.input_gain
        drive = u_ff if P is None else u_ff @ P.T
        if u_log is not None and self.channel == "torque":
            u = np.asarray(u_log[:N], float)
            u_fb = u - u_ff
        else:
            e = self.r - self.output.measure_all(q, v)
            law = self.feedback.linear()
            if law is not None:
                K, on = law
                u_fb = (e[:N] if on == "e" else v[:N]) @ K.T
            else:
                u_fb = np.array([self.feedback(e[k], v[k]) for k in range(N)]).reshape(N, -1)
            u = drive + u_fb
            if self.u_limit is not None:
                u = np.clip(u, -self.u_limit, self.u_limit)
        return make_trial(index, self.t, np.asarray(q, float), np.asarray(v, float),
                          np.array(u_ff, float), u_fb, u, self.r, self.output, phase)


@dataclass
class LogSource:
    """A trial source that plays each command with `play(index, command, u_ff)` (command:
    what the robot plays, see `Channel.command`) and learns from the returned
    `MeasuredLog`; the alignment of every trial is kept in `alignments`."""

    measured: MeasuredTrials
    play: Callable[[int, np.ndarray, np.ndarray], "MeasuredLog"]
    command: Callable[[np.ndarray], np.ndarray] = field(default=lambda u: u)
    alignments: list[Any] = field(default_factory=list)

    def run(self, index: int, u_ff: np.ndarray, phase: str = "tracking") -> Trial:
        log = self.play(index, self.command(u_ff), u_ff)
        trial, alignment = self.measured.trial(index, u_ff, log, phase,
                                               getattr(log, "command_t0", None))
        self.alignments.append(alignment)
        return trial
