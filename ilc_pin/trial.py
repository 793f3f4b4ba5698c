"""The record of one trial, whatever played it (the simulated plant, MuJoCo, a robot).

Time grid t_k = k dT, k = 0..N. States and outputs have N + 1 samples, inputs N (u_k is held
over [t_k, t_{k+1})). Tracking error e = r - y, shape (N + 1, 2 m); its position part is e1.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from typing import Any


#: Values of `Trial.J_relative_to` (None: a simulated trial, nothing to say).
J_RELATIVE_TO = ("motion", "stamps")
#: What is said of every J relative to a start found from the motion (plots, `compare`).
MOTION_MARK = "relative to a start found from the motion"


@dataclass(frozen=True)
class Trial:
    """The record of one trial (time-major arrays).

    t: (N+1,) [s]; q: (N+1, nq) [rad]; v: (N+1, nv) [rad/s], as measured (with non-ideal
    `conditions` the true state is in extra["q_true"], extra["v_true"]); u_ff, u_fb, u:
    (N, nv) [N m] (u is the applied input after saturation); y, r, e: (N+1, 2m), e = r - y;
    J = (1/T) integral of ||e1||^2 dt (trapezoid rule); diverged: the state left its bounds
    or became non-finite, and samples after that are NaN. `extra` holds named per-sample
    series added by outputs (e.g. manipulability, shape (N+1,)). J_relative_to, for a
    measured trial: "motion" when the time at which its log was read was found by matching
    the motion (its J is relative to a start found from the motion, `MOTION_MARK`),
    "stamps" when it was read at the command's start; None for a simulated trial.
    purpose: "learning" (a trial of the learned feedforward) or "probe" (a trial played only
    to measure the plant's response for a model-free update, `learning/model_free.py`; not
    a learning iteration).
    """

    index: int
    t: np.ndarray
    q: np.ndarray
    v: np.ndarray
    u_ff: np.ndarray
    u_fb: np.ndarray
    u: np.ndarray
    y: np.ndarray
    r: np.ndarray
    e: np.ndarray
    J: float
    diverged: bool = False
    extra: dict[str, np.ndarray] = field(default_factory=dict)
    phase: str = "tracking"
    J_relative_to: str | None = None
    purpose: str = "learning"

    @property
    def N(self) -> int:
        return len(self.u_ff)

    @property
    def m(self) -> int:
        return self.e.shape[1] // 2


#: The purposes a trial may have (`Trial.purpose`).
PURPOSES = ("learning", "probe")


def tracking_cost(t: np.ndarray, e: np.ndarray) -> float:
    """J = (1/T) * integral_0^T ||e1(t)||^2 dt by the trapezoid rule; e shape (N+1, 2m)."""
    m = e.shape[1] // 2
    sq = np.sum(e[:, :m] ** 2, axis=1)
    T = t[-1] - t[0]
    return float(np.sum(0.5 * (sq[1:] + sq[:-1]) * np.diff(t)) / T)


def make_trial(index: int, t: np.ndarray, q: np.ndarray, v: np.ndarray, u_ff: np.ndarray,
               u_fb: np.ndarray, u: np.ndarray, r: np.ndarray, output: Any,
               phase: str = "tracking", diverged: bool = False,
               extra: dict[str, np.ndarray] | None = None) -> Trial:
    """The `Trial` record from measured states q, v (N+1 rows; NaN rows after a
    divergence) and the inputs: y, e = r - y, J and the output's extras. output: the
    output map (`model.outputs.OutputMap`: measure_all(q, v), optional extras(q, v)). Every trial
    source (the simulated plant, a recorded log) builds its record here."""
    with np.errstate(all="ignore"):
        y = output.measure_all(np.nan_to_num(q), np.nan_to_num(v))
        y[np.isnan(q).any(axis=1) | np.isnan(v).any(axis=1)] = np.nan
        e = r - y
        J = tracking_cost(t, e) if not diverged else float("nan")
    if not diverged and not np.isfinite(J):
        diverged = True
    extra = dict(extra or {})
    if hasattr(output, "extras"):
        extra = output.extras(q, v) | extra
    return Trial(index, t, q, v, u_ff, u_fb, u, y, r, e, J, diverged, extra, phase)
