"""Turn a simulated `Trial` into a log as a robot would record it: another rate, jittered
time stamps, a lead-in before the motion, a delay, measurement noise.

The robot holds the start pose during the lead-in, plays the trial, then comes to rest
smoothly (its velocity decays with time constant STOP_TIME). Log time t0 is the first
sample of the log; the command starts at log time t0 + lead_in (the log's `command_t0`),
and the motion appears in the log `delay_samples` trial samples later.
"""

from __future__ import annotations

import numpy as np
from ilc_pin.io.measured import MeasuredLog, validated
from ilc_pin.io.signals import CubicHermite
from ilc_pin.trial import Trial

#: Time constant [s] of the robot's stop after the trial (velocity ~ exp(-s / STOP_TIME)).
STOP_TIME = 0.02


def record(trial: Trial, joint_names: tuple[str, ...] | list[str], rate_hz: float = 500.0,
           jitter: float = 1e-4, lead_in: float = 0.3, delay_samples: int = 2,
           noise_std: float = 1e-4, seed: int = 0, tail: float = 0.1, velocity: bool = False,
           effort: bool = False, t0: float = 0.0) -> MeasuredLog:
    """A `MeasuredLog` of `trial` sampled at rate_hz [Hz] from log time t0 [s].

    jitter: std [s] of the time stamps around the nominal rate (clipped to 0.4 periods);
    lead_in [s]: the start pose held before the trial; tail [s]: logged after it;
    delay_samples: the log's lag behind the command, in samples of the trial's grid;
    noise_std [rad] on q (and noise_std / dT on v); velocity / effort: also log v and u (u as
    commanded, not delayed, the first / last input held outside the trial). q, v between
    the trial's samples: cubic Hermite interpolation on (q, v).
    """
    rng = np.random.default_rng(seed)
    t, q, v = trial.t, trial.q, trial.v
    dT, T = float(t[1] - t[0]), float(t[-1] - t[0])
    period = 1.0 / rate_hz
    n = int(np.floor((lead_in + T + tail) / period)) + 1
    stamps = np.arange(n) * period + np.clip(rng.normal(0.0, jitter, n), -0.4 * period,
                                             0.4 * period)
    stamps[0] = max(stamps[0], 0.0)
    shown = stamps - lead_in - delay_samples * dT  # the trial time the log shows
    tau = np.clip(shown, 0.0, T)
    spline = CubicHermite(t - t[0], q, v)
    after = np.maximum(shown - T, 0.0)[:, None]
    decay = np.exp(-after / STOP_TIME)
    q_true = spline(tau) + v[-1] * STOP_TIME * (1.0 - decay)
    v_true = np.where((shown > 0)[:, None], spline(tau, 1) * (shown <= T)[:, None]
                      + v[-1] * decay * (shown > T)[:, None], 0.0)
    q_log = q_true + rng.normal(0.0, noise_std, q_true.shape)
    v_log = v_true + rng.normal(0.0, noise_std / dT, v_true.shape) if velocity else None
    u_log = None
    if effort:
        k = np.clip(np.floor((stamps - lead_in) / dT).astype(int), 0, len(trial.u) - 1)
        u_log = trial.u[k]
    return validated(MeasuredLog(t0 + stamps, q_log, v_log, u_log, tuple(joint_names),
                                 "recording", t0 + lead_in))
