"""The safety gate: no command is written before the trial it would produce is predicted
and checked.

The next trial is predicted with the learner's model (its robot, its feedback or servo
model, its channel), corrected by the last measured trial when there is one:

    q_pred = q_measured(last) + (q_model(u_next) - q_model(u_last))     (same for q_dot)

so what the model gets wrong in both trials cancels and only the change is predicted.
Checked against the limits of config section `safety` (default: the URDF's):

- joint position q_min + margin <= q <= q_max - margin, |q_dot| <= v_max;
- joint effort |tau| <= effort_max, tau from the model's prediction: the plant input plus
  the terms the robot compensates itself (gravity), or inverse dynamics of the predicted
  motion for an ideal servo;
- the change of the learned signal per iteration |u_next - u_last| <= max_delta;
- optionally the command's rate |command_{k+1} - command_k| / dT <= rate_limit.

A violation names the joint, the sample (and time), the value and the limit. With
`clip`, the change is clipped to max_delta, the rate limited, and if the prediction still
violates a limit the update is scaled down (halved up to 6 times, then dropped); the
verdict says what was clipped. If even the last command is predicted unsafe it is refused.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from ilc_pin.experiment import Experiment
from ilc_pin.model.gains import vector
from ilc_pin.learning.base import robot_adds_gravity
from ilc_pin.learning.prediction import model_runner
from ilc_pin.trial import Trial

HARD = ("prediction", "position", "velocity", "effort")
UNITS = {"position": "rad", "velocity": "rad/s", "effort": "N m"}


@dataclass(frozen=True)
class Violation:
    """One limit exceeded: at `sample` (time `time` [s]) joint `joint` reaches `value`
    against `limit` (the peak over the trial for that joint and kind)."""

    kind: str
    joint: str
    sample: int
    time: float
    value: float
    limit: float
    unit: str

    def __str__(self) -> str:
        if self.kind == "prediction":
            return ("the learner's model diverges with this command (from sample "
                    f"{self.sample}, t = {self.time:.3f} s)")
        return (f"{self.kind} limit: joint {self.joint} at sample {self.sample} "
                f"(t = {self.time:.3f} s): {self.value:.6g} {self.unit}, limit "
                f"{self.limit:.6g} {self.unit}")


@dataclass
class Verdict:
    """ok: the command may be written; violations: what the unclipped command breaks;
    clipped: what `clip` changed (empty without clipping); scale: the update factor kept."""

    ok: bool
    violations: list[Violation] = field(default_factory=list)
    clipped: list[str] = field(default_factory=list)
    scale: float = 1.0

    def to_dict(self) -> dict[str, Any]:
        return {"ok": self.ok, "violations": [asdict(v) | {"text": str(v)}
                                              for v in self.violations],
                "clipped": list(self.clipped), "scale": self.scale}

    def line(self) -> str:
        if self.ok and not self.violations:
            return "safety: ok (predicted trial within every limit)"
        if self.ok:
            return "safety: clipped: " + "; ".join(self.clipped)
        return "safety: REFUSED, no command written: " + "; ".join(str(v) for v in self.violations)


def _per_joint(value: float | list[float] | None, default: np.ndarray, path: str) -> np.ndarray:
    if value is None:
        return np.asarray(default, float)
    if isinstance(value, list):
        return vector(value, len(default), path)
    return np.full(len(default), float(value))


class SafetyGate:
    """Predicts and checks the next trial of an experiment (see the module docstring)."""

    def __init__(self, experiment: Experiment) -> None:
        cfg, robot, learner = experiment.config, experiment.robot, experiment.learner
        assert learner is not None
        s, lim, nv = cfg.safety, robot.limits, robot.nv
        self.names = robot.joint_names
        self.unit = experiment.channel.unit
        self.channel = experiment.channel
        margin = s.position_margin
        self.q_min = _per_joint(s.q_min, lim.q_min, "safety.q_min") + margin
        self.q_max = _per_joint(s.q_max, lim.q_max, "safety.q_max") - margin
        self.v_max = _per_joint(s.v_max, lim.v_max, "safety.v_max")
        self.effort_max = _per_joint(s.effort_max, lim.tau_max, "safety.effort_max")
        default_delta = (np.full(nv, 0.1) if experiment.channel.type == "position"
                         else 0.5 * lim.tau_max)
        self.max_delta = _per_joint(s.max_delta, default_delta, "safety.max_delta")
        self.rate_limit = (None if s.rate_limit is None else
                           _per_joint(s.rate_limit, np.zeros(nv), "safety.rate_limit"))
        runner = experiment.runner
        self.t, self.r, self.dt = runner.t, runner.r, cfg.time.dt
        self.q_ref = runner.r[:, :nv]
        self.kinematic = learner.robot is None
        self.model = model_runner(learner, runner, cfg.stop.state_limit)
        self.full = robot  # with every term the real arm has (gravity), for efforts
        self._data = robot.model.createData()
        self.add_gravity = robot_adds_gravity(learner, robot)

    # ---- prediction --------------------------------------------------------------------
    def effort(self, trial: Trial) -> np.ndarray:
        """Joint torques [N m] of a model trial, shape (N, nv)."""
        model, data = self.full.model, self._data
        q, v = trial.q, trial.v
        if self.kinematic:
            a = np.diff(v, axis=0) / self.dt
            return np.array([pin.rnea(model, data, q[k], v[k], a[k]) + model.damping * v[k]
                             for k in range(len(a))])
        tau = np.array(trial.u, float)
        if self.add_gravity:
            tau += self.full.gravity(q[:len(tau)])
        return tau

    def predict(self, u_ff: np.ndarray, last: Trial | None = None,
                u_last: np.ndarray | None = None) -> tuple[Trial, np.ndarray, np.ndarray, np.ndarray]:
        """(model trial, q, v, effort) of the next trial with learned signal u_ff."""
        new = self.model.run(0, u_ff)
        q, v = new.q, new.v
        if last is not None and u_last is not None and not last.diverged:
            before = self.model.run(0, u_last)
            q, v = last.q + (new.q - before.q), last.v + (new.v - before.v)
        return new, q, v, self.effort(new)

    # ---- checks ------------------------------------------------------------------------
    def check(self, u_ff: np.ndarray, last: Trial | None = None,
              u_last: np.ndarray | None = None) -> list[Violation]:
        """Every limit the next trial with learned signal u_ff would break."""
        new, q, v, tau = self.predict(u_ff, last, u_last)
        out: list[Violation] = []
        bad = ~(np.isfinite(q).all(axis=1) & np.isfinite(v).all(axis=1))
        if new.diverged or bad.any():
            k = int(np.argmax(bad)) if bad.any() else len(q) - 1
            return [Violation("prediction", "all", k, float(self.t[k]), float("nan"),
                              float("nan"), "")]
        out += self._exceed("position", np.maximum(q - self.q_max, self.q_min - q), q,
                            np.where(q > self.q_max, self.q_max, self.q_min), self.t)
        out += self._exceed("velocity", np.abs(v) - self.v_max, v,
                            np.copysign(self.v_max, v), self.t)
        out += self._exceed("effort", np.abs(tau) - self.effort_max, tau,
                            np.copysign(self.effort_max, tau), self.t[:-1])
        if u_last is not None:
            d = u_ff - u_last
            out += self._exceed("change", np.abs(d) - self.max_delta, d,
                                np.copysign(self.max_delta, d), self.t[:-1], self.unit)
        if self.rate_limit is not None:
            rate = np.diff(self.channel.command(u_ff, self.q_ref), axis=0) / self.dt
            out += self._exceed("rate", np.abs(rate) - self.rate_limit, rate,
                                np.copysign(self.rate_limit, rate), self.t[1:-1],
                                f"{self.unit}/s")
        return out

    def _exceed(self, kind: str, excess: np.ndarray, value: np.ndarray, limit: np.ndarray,
                t: np.ndarray, unit: str | None = None) -> list[Violation]:
        """One Violation per joint whose excess is > 0 somewhere: at its largest excess.
        excess, value, limit: shape (samples, nv), limit the bound broken at each sample
        (signed like the value for a symmetric bound |value| <= limit)."""
        out = []
        for j in np.flatnonzero((excess > 0).any(axis=0)):
            k = int(np.argmax(excess[:, j]))
            out.append(Violation(kind, self.names[j], k, float(t[k]), float(value[k, j]),
                                 float(limit[k, j]), unit or UNITS[kind]))
        return out

    def gate(self, u_ff: np.ndarray, last: Trial | None = None,
             u_last: np.ndarray | None = None, clip: bool = False
             ) -> tuple[np.ndarray | None, Verdict]:
        """(the learned signal to write or None, verdict)."""
        found = self.check(u_ff, last, u_last)
        if not found:
            return u_ff, Verdict(True)
        if not clip:
            return None, Verdict(False, found)
        notes: list[str] = []
        base = np.zeros_like(u_ff) if u_last is None else u_last
        d = u_ff - base
        if u_last is not None:
            over = np.abs(d) > self.max_delta
            for j in np.flatnonzero(over.any(axis=0)):
                notes.append(f"change of joint {self.names[j]} clipped to "
                             f"+-{self.max_delta[j]:.4g} {self.unit} at "
                             f"{int(over[:, j].sum())} samples")
            d = np.clip(d, -self.max_delta, self.max_delta)
        u = base + d
        if self.rate_limit is not None:
            u, n = self._rate_limited(u)
            for j in np.flatnonzero(n):
                notes.append(f"rate of joint {self.names[j]} limited to "
                             f"{self.rate_limit[j]:.4g} {self.unit}/s at {int(n[j])} samples")
            d = u - base
        scale = 1.0
        left = [v for v in self.check(base + d, last, u_last) if v.kind in HARD]
        while left and scale > 1.0 / 64:
            scale /= 2.0
            left = [v for v in self.check(base + scale * d, last, u_last) if v.kind in HARD]
        if left:
            scale = 0.0
            left = [v for v in self.check(base, last, u_last) if v.kind in HARD]
        if left:
            return None, Verdict(False, left, notes, scale)
        if scale < 1.0:
            notes.append(f"update scaled by {scale:g} to keep the predicted trial within "
                         "the position, velocity and effort limits")
        return base + scale * d, Verdict(True, found, notes, scale)

    def _rate_limited(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The learned signal whose command changes by at most rate_limit dT per sample;
        and how many samples were limited per joint."""
        assert self.rate_limit is not None
        cmd = self.channel.command(u, self.q_ref)
        step = self.rate_limit * self.dt
        out = cmd.copy()
        n = np.zeros(cmd.shape[1], int)
        for k in range(1, len(cmd)):
            d = cmd[k] - out[k - 1]
            clipped = np.clip(d, -step, step)
            n += np.abs(d) > step
            out[k] = out[k - 1] + clipped
        return self.channel.learned(out, self.q_ref), n


def start_error(trial: Trial, q0: np.ndarray) -> tuple[float, int]:
    """(largest |q(0) - q0| [rad], its joint index) of a measured trial."""
    d = np.abs(np.asarray(trial.q[0], float) - q0)
    j = int(np.argmax(d))
    return float(d[j]), j


def start_check(trial: Trial, q0: np.ndarray, tolerance: float) -> tuple[float, int, bool]:
    """(start error [rad], its joint index, whether it is within `tolerance` [rad]) of a
    measured trial: ILC assumes every trial starts at q0 (config `safety.start_tolerance`)."""
    err, j = start_error(trial, q0)
    return err, j, err <= tolerance
